//! Expectation-maximisation for 2D Gaussian mixtures, deterministic (farthest-point
//! initialisation, fixed iteration cap), followed by a covering step that scales each
//! component until its tau-ellipse contains every point assigned to it.

/// A fitted component in f64.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gaussian {
    pub mean: [f64; 2],
    /// (xx, xy, yy)
    pub cov: [f64; 3],
    pub weight: f64,
    /// Points assigned to it (largest responsibility).
    pub support: usize,
}

fn inv_det(c: [f64; 3]) -> ([f64; 3], f64) {
    let det = c[0] * c[2] - c[1] * c[1];
    ([c[2] / det, -c[1] / det, c[0] / det], det)
}

/// Squared Mahalanobis distance of `p` to a component.
pub fn mahalanobis2(g: &Gaussian, p: [f64; 2]) -> f64 {
    let (inv, _) = inv_det(g.cov);
    let (dx, dy) = (p[0] - g.mean[0], p[1] - g.mean[1]);
    inv[0] * dx * dx + 2.0 * inv[1] * dx * dy + inv[2] * dy * dy
}

/// What a component's log weight plus log density needs, computed once per EM iteration
/// instead of once per point (the same arithmetic in the same order, so the same bits).
struct LogTerms {
    mean: [f64; 2],
    inv: [f64; 3],
    log_weight: f64,
    half_log_det: f64,
}

impl LogTerms {
    fn of(g: &Gaussian) -> Self {
        let (inv, det) = inv_det(g.cov);
        Self { mean: g.mean, inv, log_weight: g.weight.ln(), half_log_det: 0.5 * det.ln() }
    }

    /// ln(weight) + ln N(p; mean, cov).
    #[inline]
    fn log_weighted(&self, p: [f64; 2]) -> f64 {
        let (dx, dy) = (p[0] - self.mean[0], p[1] - self.mean[1]);
        let m = self.inv[0] * dx * dx + 2.0 * self.inv[1] * dx * dy + self.inv[2] * dy * dy;
        self.log_weight + (-0.5 * m - self.half_log_det - std::f64::consts::TAU.ln())
    }
}

/// Fits `k` components to `points` (k is reduced when there are too few points). `ridge` is
/// added to every covariance diagonal, keeping them positive definite.
pub fn fit(points: &[[f64; 2]], k: usize, ridge: f64, iterations: usize) -> Vec<Gaussian> {
    let n = points.len();
    let k = k.min(n).max(usize::from(n > 0));
    if k == 0 {
        return Vec::new();
    }
    // Farthest-point initialisation from the lowest-x point: deterministic and spread out.
    let first = (0..n)
        .min_by(|&a, &b| points[a][0].total_cmp(&points[b][0]).then(points[a][1].total_cmp(&points[b][1])))
        .unwrap();
    let mut centres = vec![points[first]];
    let mut nearest: Vec<f64> =
        points.iter().map(|p| (p[0] - centres[0][0]).powi(2) + (p[1] - centres[0][1]).powi(2)).collect();
    while centres.len() < k {
        let far = (0..n).max_by(|&a, &b| nearest[a].total_cmp(&nearest[b]).then(b.cmp(&a))).unwrap();
        centres.push(points[far]);
        for (i, p) in points.iter().enumerate() {
            nearest[i] = nearest[i].min((p[0] - points[far][0]).powi(2) + (p[1] - points[far][1]).powi(2));
        }
    }
    let spread = {
        let m = points.iter().fold([0.0, 0.0], |a, p| [a[0] + p[0] / n as f64, a[1] + p[1] / n as f64]);
        points.iter().map(|p| (p[0] - m[0]).powi(2) + (p[1] - m[1]).powi(2)).sum::<f64>()
            / n as f64
            / (2.0 * k as f64)
    };
    let v = spread.max(ridge) + ridge;
    let mut comps: Vec<Gaussian> = centres
        .iter()
        .map(|&c| Gaussian { mean: c, cov: [v, 0.0, v], weight: 1.0 / k as f64, support: 0 })
        .collect();
    let mut resp = vec![0.0; n * k];
    let mut last = f64::NEG_INFINITY;
    for _ in 0..iterations {
        // E step, in log space.
        let mut loglik = 0.0;
        let terms: Vec<LogTerms> = comps.iter().map(LogTerms::of).collect();
        for (i, &p) in points.iter().enumerate() {
            let r = &mut resp[i * k..(i + 1) * k];
            for (j, t) in terms.iter().enumerate() {
                r[j] = t.log_weighted(p);
            }
            let m = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            for v in r.iter_mut() {
                *v = (*v - m).exp();
            }
            let s: f64 = r.iter().sum();
            for v in r.iter_mut() {
                *v /= s;
            }
            loglik += m + s.ln();
        }
        // M step.
        for (j, g) in comps.iter_mut().enumerate() {
            let nk: f64 = (0..n).map(|i| resp[i * k + j]).sum::<f64>().max(1e-12);
            let mean = (0..n).fold([0.0, 0.0], |a, i| {
                let w = resp[i * k + j];
                [a[0] + w * points[i][0], a[1] + w * points[i][1]]
            });
            let mean = [mean[0] / nk, mean[1] / nk];
            let mut cov = [0.0; 3];
            for (i, p) in points.iter().enumerate() {
                let w = resp[i * k + j];
                let (dx, dy) = (p[0] - mean[0], p[1] - mean[1]);
                cov[0] += w * dx * dx;
                cov[1] += w * dx * dy;
                cov[2] += w * dy * dy;
            }
            *g = Gaussian {
                mean,
                cov: [cov[0] / nk + ridge, cov[1] / nk, cov[2] / nk + ridge],
                weight: (nk / n as f64).max(1e-6),
                support: 0,
            };
        }
        if (loglik - last).abs() <= 1e-7 * loglik.abs().max(1.0) {
            break;
        }
        last = loglik;
    }
    let terms: Vec<LogTerms> = comps.iter().map(LogTerms::of).collect();
    let mut logs = vec![0.0; k];
    for (i, p) in points.iter().enumerate() {
        for (l, t) in logs.iter_mut().zip(&terms) {
            *l = t.log_weighted(*p);
        }
        let j = (0..k).max_by(|&a, &b| logs[a].total_cmp(&logs[b]).then(b.cmp(&a))).unwrap();
        resp[i * k] = j as f64;
        comps[j].support += 1;
    }
    comps.retain(|g| g.support > 0);
    comps
}

/// Scales each component so that its `tau`-ellipse contains every point for which it is the
/// nearest component in Mahalanobis terms: the union then covers all points.
pub fn cover(comps: &mut [Gaussian], points: &[[f64; 2]], tau: f64) {
    let mut worst = vec![0.0f64; comps.len()];
    for &p in points {
        let (j, d2) = comps
            .iter()
            .enumerate()
            .map(|(j, g)| (j, mahalanobis2(g, p)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        worst[j] = worst[j].max(d2);
    }
    for (g, w) in comps.iter_mut().zip(worst) {
        if w > tau {
            let s = w / tau * (1.0 + 1e-6);
            g.cov = g.cov.map(|c| c * s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_blobs_give_two_components_at_their_centres() {
        let mut pts = Vec::new();
        for i in 0..20 {
            for j in 0..10 {
                pts.push([-2.0 + i as f64 * 0.02, j as f64 * 0.02]);
                pts.push([2.0 + j as f64 * 0.02, i as f64 * 0.02]);
            }
        }
        let comps = fit(&pts, 2, 1e-4, 50);
        assert_eq!(comps.len(), 2);
        let mut xs: Vec<f64> = comps.iter().map(|g| g.mean[0]).collect();
        xs.sort_by(f64::total_cmp);
        assert!((xs[0] - (-2.0 + 0.19)).abs() < 0.02 && (xs[1] - 2.09).abs() < 0.02, "{xs:?}");
        assert!(comps.iter().all(|g| (g.weight - 0.5).abs() < 1e-6));
    }

    #[test]
    fn covering_puts_every_point_inside_an_ellipse() {
        let pts: Vec<[f64; 2]> =
            (0..200).map(|i| [((i * 37) % 100) as f64 / 30.0, ((i * 53) % 90) as f64 / 40.0]).collect();
        let tau = 5.991;
        let mut comps = fit(&pts, 3, 1e-4, 50);
        cover(&mut comps, &pts, tau);
        for p in &pts {
            assert!(comps.iter().any(|g| mahalanobis2(g, *p) <= tau), "{p:?} uncovered");
        }
    }

    #[test]
    fn degenerate_inputs() {
        assert!(fit(&[], 3, 1e-4, 10).is_empty());
        let one = fit(&[[1.0, 1.0]], 3, 1e-4, 10);
        assert_eq!(one.len(), 1);
        assert!(one[0].cov[0] > 0.0 && one[0].cov[2] > 0.0);
        let line = fit(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], 1, 1e-4, 10);
        assert!(line[0].cov[2] >= 1e-4);
    }
}
