//! Shapes the report files share.

use serde::{Deserialize, Serialize};

/// p50 / p90 / p99 / max of some samples: the one shape every latency and bench figure has in
/// the JSON reports (`{"p50": …, "p90": …, "p99": …, "max": …}`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quantiles {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub max: f64,
}

impl Quantiles {
    /// Nearest-rank quantiles of `samples` (NaN sorts last); None for no samples.
    pub fn of(samples: &[f64]) -> Option<Quantiles> {
        let mut v = samples.to_vec();
        v.sort_by(f64::total_cmp);
        let last = v.len().checked_sub(1)?;
        let at = |q: f64| v[(last as f64 * q).round() as usize];
        Some(Quantiles { p50: at(0.5), p90: at(0.9), p99: at(0.99), max: v[last] })
    }

    pub fn array(&self) -> [f64; 4] {
        [self.p50, self.p90, self.p99, self.max]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_nothing_are_none_and_of_something_read_back() {
        assert_eq!(Quantiles::of(&[]), None);
        let v: Vec<f64> = (1..=101).rev().map(f64::from).collect();
        let q = Quantiles::of(&v).unwrap();
        assert_eq!(q.array(), [51.0, 91.0, 100.0, 101.0]);
        let text = serde_json::to_string(&q).unwrap();
        assert_eq!(text, r#"{"p50":51.0,"p90":91.0,"p99":100.0,"max":101.0}"#);
        assert_eq!(serde_json::from_str::<Quantiles>(&text).unwrap(), q);
        assert_eq!(Quantiles::of(&[2.5]).unwrap().array(), [2.5; 4]);
    }
}
