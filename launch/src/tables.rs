//! Tables I-IV of the paper as Markdown and CSV from `gmipc reproduce`'s JSON files, our figures
//! next to the paper's, and bar charts of the headline columns.

use std::path::{Path, PathBuf};

use gmipc_eval::charts::{Scale, grouped_bars};
use gmipc_eval::write::atomic_write;
use serde_json::Value;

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

fn num(v: &Value, key: &str) -> Option<f64> {
    key.split('.').try_fold(v, |v, k| v.get(k)).and_then(Value::as_f64)
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}")).unwrap_or_else(|| "-".into())
}

fn validity_row(label: [&str; 2], v: Option<&Value>, paper: Option<[f64; 5]>) -> Vec<String> {
    let get = |k: &str, d: usize| cell(v.and_then(|v| num(v, k)), d);
    let p = |i: usize, d: usize| cell(paper.map(|p| p[i]), d);
    vec![
        label[0].into(),
        label[1].into(),
        get("inclusion_final", 3),
        p(0, 3),
        get("inclusion_all", 3),
        p(1, 3),
        get("valid_steps_final_pct", 1),
        p(2, 1),
        get("valid_steps_all_pct", 1),
        p(3, 1),
        format!("{} ± {}", get("compactness_final_mean", 3), get("compactness_final_std", 3)),
        p(4, 2),
        get("area_ratio_final_mean", 2),
        get("area_ratio_all_median", 2),
        get("area_ratio_all_p90", 2),
        get("spurious_area_fraction_all_mean", 3),
        get("precision_final_mean", 3),
        get("lemma1.bound", 3),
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

/// Writes tables/ and figures/ under `out`; `read(model, file)` gives an evaluation's JSON.
pub fn write_all(out: &Path, read: &dyn Fn(&str, &str) -> Option<Value>) -> Result<Vec<PathBuf>, String> {
    let mut tables = Vec::new();
    let header = |h: &[&str]| h.iter().map(|s| s.to_string()).collect::<Vec<_>>();

    let mut rows = Vec::new();
    for s in SCENARIOS {
        for (_, m, p) in PAPER_VALIDITY.iter().filter(|r| r.0 == s) {
            let name = format!("{m}-{s}");
            rows.push(validity_row([s, m], read(&name, "validity.json").as_ref(), Some(*p)));
        }
        for m in REFERENCES {
            rows.push(validity_row([s, m], read(&format!("{m}-{s}"), "validity.json").as_ref(), None));
        }
    }
    tables.push(Table { name: "table1_validity", header: header(&VALIDITY_HEADER), rows });

    let mut rows = Vec::new();
    for (name, p) in PAPER_ABLATION {
        let label = name.strip_prefix("gm-ipc-sofa").unwrap_or(name);
        let label = if label.is_empty() { "full" } else { label.trim_start_matches('-') };
        rows.push(validity_row(["sofa", label], read(name, "validity.json").as_ref(), Some(p)));
    }
    tables.push(Table { name: "table2_ablation", header: header(&VALIDITY_HEADER), rows });

    let mut rows = Vec::new();
    let nav_rows = PAPER_NAV.iter().flat_map(|&(s, m, p)| {
        let refs = REFERENCES.iter().map(move |&r| (s, r, None));
        std::iter::once((s, m, Some(p)))
            .chain(if m == "gm-ipc" { Some(refs) } else { None }.into_iter().flatten())
    });
    for (s, m, p) in nav_rows {
        let v = read(&format!("{m}-{s}"), "nav.json");
        let get = |k: &str, d: usize| cell(v.as_ref().and_then(|v| num(v, k)), d);
        let p = |i: usize, d: usize, f: f64| cell(p.map(|p| p[i] * f), d);
        rows.push(vec![
            s.into(),
            m.into(),
            get("steps_mean", 1),
            p(0, 1, 1.0),
            get("path_length_mean_m", 2),
            p(1, 2, 1.0),
            get("efficiency_mean", 3),
            p(2, 2, 1.0),
            get("ctrl_ms_mean", 2),
            p(3, 0, 1e3),
            get("success_rate", 2),
            p(4, 2, 1.0),
            get("collisions", 0),
            get("timeouts", 0),
        ]);
    }
    tables.push(Table {
        name: "table3_nav",
        header: header(&[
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
        ]),
        rows,
    });

    let mut rows = Vec::new();
    for (s, p) in PAPER_CONFIDENCE {
        let get = |m: &str| {
            read(&format!("{m}-{s}"), "confidence.json").and_then(|v| num(&v, "solved_confidence_mean"))
        };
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
    tables.push(Table {
        name: "table4_confidence",
        header: header(&["scenario", "Ellip-1", "paper Ellip", "GM-IPC", "paper GM-IPC", "oracle", "em"]),
        rows,
    });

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

    let figs = out.join("figures");
    std::fs::create_dir_all(&figs).map_err(|e| format!("cannot create {}: {e}", figs.display()))?;
    let bars = |key: &str, file: &str, models: &[&str], title: &str| -> Result<PathBuf, String> {
        let groups: Vec<(String, Vec<Option<f64>>)> = SCENARIOS
            .iter()
            .map(|s| {
                (
                    s.to_string(),
                    models
                        .iter()
                        .map(|m| read(&format!("{m}-{s}"), file).and_then(|v| num(&v, key)))
                        .collect(),
                )
            })
            .collect();
        let c = grouped_bars(title, models, &groups, Scale::Shared);
        let p = figs.join(format!("{}.png", key.replace('.', "_")));
        c.save(&p)?;
        Ok(p)
    };
    let models = ["gm-ipc", "ellip-1", "ellip-2"];
    written.push(bars("inclusion_all", "validity.json", &models, "INCLUSION (ALL STEPS)")?);
    written.push(bars("compactness_final_mean", "validity.json", &models, "COMPACTNESS 1/M2 (FINAL)")?);
    written.push(bars(
        "solved_confidence_mean",
        "confidence.json",
        &models,
        "SOLVED CONFIDENCE AT EQUAL AREA",
    )?);
    written.push(bars("success_rate", "nav.json", &models, "NAVIGATION SUCCESS")?);
    Ok(written)
}
