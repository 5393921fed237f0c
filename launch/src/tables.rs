//! Tables I-IV of the paper as Markdown and CSV from `gmipc reproduce`'s JSON files, our figures
//! next to the paper's, and bar charts of the headline columns.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use gmipc_eval::charts::{Scale, grouped_bars};
use gmipc_eval::report::{self, ConfidenceReport, NavReport, ValidityReport};
use gmipc_eval::write::atomic_write;

use crate::reproduce::SCENARIOS;

/// Paper Table I: (scenario, model) -> inclusion final/all, valid final/all %, compactness.
const PAPER_VALIDITY: [(&str, &str, [f64; 5]); 10] = [
    ("chair", "gm-ipc", [1.000, 0.999, 100.0, 99.8, 9.52]),
    ("chair", "ellip-1", [0.999, 0.989, 100.0, 96.6, 11.74]),
    ("sofa", "gm-ipc", [0.997, 0.993, 100.0, 97.8, 10.50]),
    ("sofa", "ellip-1", [0.994, 0.988, 96.7, 93.7, 9.48]),
    ("multi-sofa", "gm-ipc", [0.999, 0.998, 100.0, 99.0, 5.58]),
    ("multi-sofa", "ellip-1", [0.990, 0.989, 100.0, 97.9, 4.05]),
    ("multi-sofa", "ellip-2", [0.999, 0.997, 100.0, 99.4, 4.60]),
    ("mixed", "gm-ipc", [0.996, 0.995, 100.0, 98.3, 7.35]),
    ("mixed", "ellip-1", [0.983, 0.984, 90.0, 90.9, 4.87]),
    ("mixed", "ellip-2", [0.995, 0.992, 96.7, 97.3, 6.25]),
];
/// Paper Table II (sofa): loss -> the same five columns.
const PAPER_ABLATION: [(&str, [f64; 5]); 3] = [
    ("gm-ipc-sofa", [0.997, 0.993, 100.0, 97.8, 10.50]),
    ("gm-ipc-sofa-no-empty", [1.0, 1.0, 100.0, 100.0, 1.00]),
    ("gm-ipc-sofa-no-nll", [0.997, 0.993, 100.0, 97.0, 9.43]),
];
/// Paper Table III: (scenario, model) -> steps, length, efficiency, ctrl (s), success.
const PAPER_NAV: [(&str, &str, [f64; 5]); 6] = [
    ("mixed", "ellip-1", [434.2, 12.69, 0.90, 0.18, 0.76]),
    ("mixed", "ellip-2", [408.3, 11.95, 0.95, 0.12, 0.70]),
    ("mixed", "gm-ipc", [403.1, 11.62, 0.97, 0.12, 0.88]),
    ("multi-sofa", "ellip-1", [440.0, 12.79, 0.89, 0.22, 0.74]),
    ("multi-sofa", "ellip-2", [412.4, 12.08, 0.94, 0.13, 0.86]),
    ("multi-sofa", "gm-ipc", [397.2, 11.42, 0.99, 0.13, 0.90]),
];
/// Paper Table IV: scenario -> (Ellip-IPC, GM-IPC).
const PAPER_CONFIDENCE: [(&str, [f64; 2]); 4] = [
    ("mixed", [0.817, 0.982]),
    ("multi-sofa", [0.773, 0.935]),
    ("sofa", [0.953, 0.990]),
    ("chair", [0.894, 0.929]),
];

/// Reference rows measured in the same run: ellipses fitted to the true footprints (the area
/// the learned sets aim at; it uses ground truth) and plain EM over the perceived cells.
pub const REFERENCES: [&str; 2] = ["oracle", "em"];

struct Table {
    name: &'static str,
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn markdown(&self) -> String {
        let mut s = format!("| {} |\n|{}\n", self.header.join(" | "), " --- |".repeat(self.header.len()));
        for r in &self.rows {
            s.push_str(&format!("| {} |\n", r.join(" | ")));
        }
        s
    }

    fn csv(&self) -> String {
        let mut s = self.header.join(",") + "\n";
        for r in &self.rows {
            s.push_str(&(r.join(",") + "\n"));
        }
        s
    }
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}")).unwrap_or_else(|| "-".into())
}

/// The evaluation files of `gmipc reproduce` (DIR/NAME/validity.json, nav.json,
/// confidence.json, NAME as "gm-ipc-mixed"), each read into its report type once (the tables
/// and the figures ask for the same files). A missing file is a job that did not run (its cells
/// print "-"); a file that does not parse is reported, once.
pub struct Evaluations {
    dir: PathBuf,
    validity: Cache<ValidityReport>,
    nav: Cache<NavReport>,
    confidence: Cache<ConfidenceReport>,
}

type Cache<T> = RefCell<BTreeMap<String, Option<T>>>;

impl Evaluations {
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
            validity: Cache::default(),
            nav: Cache::default(),
            confidence: Cache::default(),
        }
    }

    fn read<T: serde::de::DeserializeOwned + Clone>(
        &self,
        cache: &Cache<T>,
        name: &str,
        file: &str,
    ) -> Option<T> {
        if let Some(hit) = cache.borrow().get(name) {
            return hit.clone();
        }
        let path = self.dir.join(name).join(file);
        let got = match path.exists() {
            false => None,
            true => report::read(&path).map_err(|e| eprintln!("warning: {e}; its cells print \"-\"")).ok(),
        };
        cache.borrow_mut().insert(name.to_owned(), got.clone());
        got
    }

    pub fn validity(&self, name: &str) -> Option<ValidityReport> {
        self.read(&self.validity, name, "validity.json")
    }

    pub fn nav(&self, name: &str) -> Option<NavReport> {
        self.read(&self.nav, name, "nav.json")
    }

    pub fn confidence(&self, name: &str) -> Option<ConfidenceReport> {
        self.read(&self.confidence, name, "confidence.json")
    }
}

fn validity_row(label: [&str; 2], v: Option<&ValidityReport>, paper: Option<[f64; 5]>) -> Vec<String> {
    let get = |f: fn(&ValidityReport) -> Option<f64>, d: usize| cell(v.and_then(f), d);
    let p = |i: usize, d: usize| cell(paper.map(|p| p[i]), d);
    vec![
        label[0].into(),
        label[1].into(),
        get(|v| Some(v.inclusion_final), 3),
        p(0, 3),
        get(|v| Some(v.inclusion_all), 3),
        p(1, 3),
        get(|v| Some(v.valid_steps_final_pct), 1),
        p(2, 1),
        get(|v| Some(v.valid_steps_all_pct), 1),
        p(3, 1),
        format!(
            "{} ± {}",
            get(|v| Some(v.compactness_final_mean), 3),
            get(|v| Some(v.compactness_final_std), 3)
        ),
        p(4, 2),
        get(|v| Some(v.area_ratio_final_mean), 2),
        get(|v| v.area_ratio_all_median, 2),
        get(|v| v.area_ratio_all_p90, 2),
        get(|v| v.spurious_area_fraction_all_mean, 3),
        get(|v| Some(v.precision_final_mean), 3),
        get(|v| Some(v.lemma1.bound), 3),
    ]
}

const VALIDITY_HEADER: [&str; 18] = [
    "scenario",
    "model",
    "incl. final",
    "paper",
    "incl. all",
    "paper",
    "valid final %",
    "paper",
    "valid all %",
    "paper",
    "compactness (1/m^2)",
    "paper",
    "area ratio (final)",
    "area ratio all (median)",
    "area ratio all (p90)",
    "spurious area",
    "precision",
    "Lemma 1 bound (delta 0.05)",
];

fn header(h: &[&str]) -> Vec<String> {
    h.iter().map(|s| s.to_string()).collect()
}

/// Table I: every paper row, then the reference rows, per scenario.
fn table1(e: &Evaluations) -> Table {
    let mut rows = Vec::new();
    for s in SCENARIOS {
        for (_, m, p) in PAPER_VALIDITY.iter().filter(|r| r.0 == s) {
            rows.push(validity_row([s, m], e.validity(&format!("{m}-{s}")).as_ref(), Some(*p)));
        }
        for m in REFERENCES {
            rows.push(validity_row([s, m], e.validity(&format!("{m}-{s}")).as_ref(), None));
        }
    }
    Table { name: "table1_validity", header: header(&VALIDITY_HEADER), rows }
}

/// Table II: the loss ablations on sofa.
fn table2(e: &Evaluations) -> Table {
    let mut rows = Vec::new();
    for (name, p) in PAPER_ABLATION {
        let label = name.strip_prefix("gm-ipc-sofa").unwrap_or(name);
        let label = if label.is_empty() { "full" } else { label.trim_start_matches('-') };
        rows.push(validity_row(["sofa", label], e.validity(name).as_ref(), Some(p)));
    }
    Table { name: "table2_ablation", header: header(&VALIDITY_HEADER), rows }
}

/// Table III: navigation, with the reference rows after GM-IPC's.
fn table3(e: &Evaluations) -> Table {
    let mut rows = Vec::new();
    let nav_rows = PAPER_NAV.iter().flat_map(|&(s, m, p)| {
        let refs = REFERENCES.iter().map(move |&r| (s, r, None));
        std::iter::once((s, m, Some(p)))
            .chain(if m == "gm-ipc" { Some(refs) } else { None }.into_iter().flatten())
    });
    for (s, m, p) in nav_rows {
        let v = e.nav(&format!("{m}-{s}"));
        let get = |f: fn(&NavReport) -> Option<f64>, d: usize| cell(v.as_ref().and_then(f), d);
        let p = |i: usize, d: usize, f: f64| cell(p.map(|p| p[i] * f), d);
        rows.push(vec![
            s.into(),
            m.into(),
            get(|v| v.steps_mean, 1),
            p(0, 1, 1.0),
            get(|v| v.path_length_mean_m, 2),
            p(1, 2, 1.0),
            get(|v| v.efficiency_mean, 3),
            p(2, 2, 1.0),
            get(|v| Some(v.ctrl_ms_mean), 2),
            p(3, 0, 1e3),
            get(|v| Some(v.success_rate), 2),
            p(4, 2, 1.0),
            get(|v| Some(v.collisions as f64), 0),
            get(|v| Some(v.timeouts as f64), 0),
        ]);
    }
    let h = [
        "scenario",
        "model",
        "steps",
        "paper",
        "length (m)",
        "paper",
        "efficiency",
        "paper",
        "ctrl (ms)",
        "paper",
        "success",
        "paper",
        "collisions",
        "timeouts",
    ];
    Table { name: "table3_nav", header: header(&h), rows }
}

/// Table IV: solved confidence at equal area.
fn table4(e: &Evaluations) -> Table {
    let mut rows = Vec::new();
    for (s, p) in PAPER_CONFIDENCE {
        let get = |m: &str| e.confidence(&format!("{m}-{s}")).map(|c| c.solved_confidence_mean);
        rows.push(vec![
            s.into(),
            cell(get("ellip-1"), 3),
            cell(Some(p[0]), 3),
            cell(get("gm-ipc"), 3),
            cell(Some(p[1]), 3),
            cell(get("oracle"), 3),
            cell(get("em"), 3),
        ]);
    }
    let h = ["scenario", "Ellip-1", "paper Ellip", "GM-IPC", "paper GM-IPC", "oracle", "em"];
    Table { name: "table4_confidence", header: header(&h), rows }
}

/// Writes tables/ and figures/ under `out` from the evaluations in `e`.
pub fn write_all(out: &Path, e: &Evaluations) -> Result<Vec<PathBuf>, String> {
    let tables = [table1(e), table2(e), table3(e), table4(e)];
    let dir = out.join("tables");
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let mut written = Vec::new();
    let mut all = String::new();
    for t in &tables {
        for (ext, text) in [("md", t.markdown()), ("csv", t.csv())] {
            let p = dir.join(format!("{}.{ext}", t.name));
            atomic_write(&p, text.as_bytes()).map_err(|e| format!("cannot write {}: {e}", p.display()))?;
            written.push(p);
        }
        all.push_str(&format!("## {}\n\n{}\n", t.name, t.markdown()));
    }
    let p = dir.join("tables.md");
    atomic_write(&p, all.as_bytes()).map_err(|e| format!("cannot write {}: {e}", p.display()))?;
    written.push(p);
    written.extend(figures(out, e)?);
    Ok(written)
}

/// The headline columns as bar charts, one group per scenario.
fn figures(out: &Path, e: &Evaluations) -> Result<Vec<PathBuf>, String> {
    let figs = out.join("figures");
    std::fs::create_dir_all(&figs).map_err(|e| format!("cannot create {}: {e}", figs.display()))?;
    let models = ["gm-ipc", "ellip-1", "ellip-2"];
    let bars = |file: &str, title: &str, figure: &dyn Fn(&str) -> Option<f64>| -> Result<PathBuf, String> {
        let groups: Vec<(String, Vec<Option<f64>>)> = SCENARIOS
            .iter()
            .map(|s| (s.to_string(), models.iter().map(|m| figure(&format!("{m}-{s}"))).collect()))
            .collect();
        let p = figs.join(format!("{file}.png"));
        grouped_bars(title, &models, &groups, Scale::Shared).save(&p)?;
        Ok(p)
    };
    Ok(vec![
        bars("inclusion_all", "INCLUSION (ALL STEPS)", &|n| e.validity(n).map(|v| v.inclusion_all))?,
        bars("compactness_final_mean", "COMPACTNESS 1/M2 (FINAL)", &|n| {
            e.validity(n).map(|v| v.compactness_final_mean)
        })?,
        bars("solved_confidence_mean", "SOLVED CONFIDENCE AT EQUAL AREA", &|n| {
            e.confidence(n).map(|c| c.solved_confidence_mean)
        })?,
        bars("success_rate", "NAVIGATION SUCCESS", &|n| e.nav(n).map(|v| v.success_rate))?,
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use gmipc_eval::report::{InvalidSteps, Lemma1};
    use gmipc_eval::write::write_json;

    fn validity(model: &str, inclusion_all: f64, median: Option<f64>) -> ValidityReport {
        ValidityReport {
            model: model.into(),
            scenario: "mixed".into(),
            seed: 9_000_000,
            driver: "model".into(),
            inclusion_final: 1.0,
            inclusion_all,
            valid_steps_final_pct: 100.0,
            valid_steps_all_pct: 97.5,
            valid_steps_final_pct_wilson95: [90.0, 100.0],
            valid_steps_all_pct_wilson95: [96.0, 98.0],
            valid_steps_all_pct_trials95: [94.0, 99.0],
            invalid_steps_by_trial: vec![3, 0],
            invalid_steps: InvalidSteps { nothing_served: 1, none_covered: 0, partly_covered: 2 },
            inclusion_perceived: 0.99,
            valid_steps_perceived_pct: 98.0,
            steps_nothing_perceived: 1,
            area_ratio_all_median: median,
            area_ratio_all_mean: median,
            area_ratio_all_p90: median,
            spurious_area_fraction_all_mean: Some(0.5),
            area_all_steps: 10,
            area_all_stride: 4,
            area_all_samples: 1 << 18,
            compactness_final_mean: 0.2,
            compactness_final_std: 0.01,
            area_ratio_final_mean: 3.0,
            precision_final_mean: 0.4,
            union_area_relative_se_max: 0.01,
            area_samples: 1 << 22,
            lemma1: Lemma1 {
                delta: 0.05,
                trials: 2,
                empirical_clipped_inclusion_loss: 0.1,
                bound: 0.96,
                measured_miscoverage: 0.01,
            },
            trials: 2,
            steps: 40,
            outcomes: vec![gmipc_sim::record::Outcome::Reached, gmipc_sim::record::Outcome::TimedOut],
        }
    }

    #[test]
    fn tables_read_the_typed_reports_and_name_what_they_cannot_read() {
        let out = std::env::temp_dir().join(format!("gmipc-tables-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let eval = out.join("eval");
        let put = |name: &str, file: &str, doc: &dyn erased::Doc| {
            std::fs::create_dir_all(eval.join(name)).unwrap();
            doc.write(&eval.join(name).join(file));
        };
        put("gm-ipc-mixed", "validity.json", &validity("gm-ipc", 0.9912, Some(4.25)));
        put("oracle-mixed", "validity.json", &validity("oracle", 1.0, None));
        // A report cut short: its row prints "-", the others still fill.
        std::fs::create_dir_all(eval.join("ellip-1-mixed")).unwrap();
        std::fs::write(eval.join("ellip-1-mixed/validity.json"), "{\"model\": \"ellip-1\"").unwrap();
        let e = Evaluations::new(&eval);
        let back = e.validity("gm-ipc-mixed").unwrap();
        assert_eq!(back, validity("gm-ipc", 0.9912, Some(4.25)));
        assert!(e.validity("ellip-1-mixed").is_none());
        assert!(e.validity("ellip-2-mixed").is_none());
        write_all(&out, &e).unwrap();
        let md = std::fs::read_to_string(out.join("tables/table1_validity.md")).unwrap();
        let row =
            |m: &str| md.lines().find(|l| l.starts_with(&format!("| mixed | {m} |"))).unwrap().to_owned();
        let gm = row("gm-ipc");
        assert!(gm.contains("| 0.991 |") && gm.contains("| 4.25 |"), "{gm}");
        // The oracle has no area figures (null): "-", not 0.
        let oracle = row("oracle");
        assert!(oracle.contains("| 1.000 |") && oracle.matches("| - |").count() >= 2, "{oracle}");
        assert!(row("ellip-1").starts_with("| mixed | ellip-1 | - | 0.983 | - |"), "{}", row("ellip-1"));
        let _ = std::fs::remove_dir_all(&out);
    }

    /// Writes any report as JSON (the tests' files are written as `gmipc eval` writes them).
    mod erased {
        pub trait Doc {
            fn write(&self, path: &std::path::Path);
        }
        impl<T: serde::Serialize> Doc for T {
            fn write(&self, path: &std::path::Path) {
                super::write_json(path, self).unwrap();
            }
        }
    }
}
