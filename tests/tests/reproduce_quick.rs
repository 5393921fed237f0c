//! `gmipc reproduce --quick` runs the paper's whole chain (data, the twelve models, every
//! evaluation, Tables I-IV, figures) on a few trials, and a failing job stops it with a clear
//! message naming its log.

use std::process::Command;

use gmipc_eval::report::{ConfidenceReport, NavReport, ValidityReport, read};

mod common;
use common::gmipc;

/// Removed when the test ends, pass or fail.
fn scratch(tag: &str) -> shared_types::files::ScratchDir {
    shared_types::files::ScratchDir::new(&format!("gmipc-reproduce-{tag}")).unwrap()
}

#[test]
fn the_quick_reproduction_writes_every_table_and_figure() {
    let out = scratch("quick");
    let stdout = succeeded(&out, &["--quick", "--calibration-trials", "1"]);
    // The override reached every calibrate job.
    let log = std::fs::read_to_string(out.join("logs/calibrate-gm-ipc-mixed.log")).unwrap();
    assert!(log.contains("(1 trials per round"), "{log}");
    for m in
        ["gm-ipc-chair", "ellip-1-mixed", "ellip-2-multi-sofa", "gm-ipc-sofa-no-nll", "gm-ipc-sofa-no-empty"]
    {
        assert!(out.join("models").join(format!("{m}.safetensors")).is_file(), "model {m}");
        let v: ValidityReport = read(&out.join("eval").join(m).join("validity.json")).unwrap();
        assert!((0.0..=1.0).contains(&v.inclusion_all), "{m}: {v:?}");
        assert!(v.lemma1.bound >= v.lemma1.empirical_clipped_inclusion_loss, "{m}: {v:?}");
        assert_eq!(v.outcomes.len(), v.trials, "{m}: {v:?}");
    }
    // Each GM-IPC model was trained and calibrated with its shipped file's recipe.
    let side = |m: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(out.join("models").join(format!("{m}.json"))).unwrap()).unwrap()
    };
    let ms = side("gm-ipc-multi-sofa");
    assert_eq!(ms["architecture"]["slot_above_floor"], true, "{ms}");
    assert!(ms["trained_on"].as_str().unwrap().contains("/data/sofa-dagger"), "{ms}");
    assert_eq!(ms["options"]["own_obstacles"], true, "{ms}");
    assert_eq!(ms["serve_weight"], 0.05, "{ms}");
    let chair = side("gm-ipc-chair");
    assert_eq!((&chair["architecture"]["slot_shape"], &chair["serve_weight"]), (&true.into(), &0.25.into()));
    assert_eq!(side("gm-ipc-sofa-no-nll")["options"]["alpha"], 0.0);
    let nav: NavReport = read(&out.join("eval/gm-ipc-mixed/nav.json")).unwrap();
    assert_eq!(nav.trials, 1);
    // Its trial row: the evaluation seed, and an outcome that agrees with the summary.
    let rows = std::fs::read_to_string(out.join("eval/gm-ipc-mixed/nav_trials.csv")).unwrap();
    let lines: Vec<&str> = rows.lines().collect();
    assert_eq!(lines[0], "seed,outcome,steps,path_length_m,efficiency,fallback_steps", "{rows}");
    assert_eq!(lines.len(), 2, "{rows}");
    let cells: Vec<&str> = lines[1].split(',').collect();
    assert_eq!(cells[0], nav.seed.to_string(), "{rows}");
    assert_eq!(cells[1] == "reached", nav.success_rate == 1.0, "{rows}");
    let c: ConfidenceReport = read(&out.join("eval/gm-ipc-mixed/confidence.json")).unwrap();
    assert!((0.0..=1.0).contains(&c.solved_confidence_mean), "{c:?}");
    // (table, a column our run always fills: nav has no path figures without a success)
    for (t, col) in
        [("table1_validity", 2), ("table2_ablation", 2), ("table3_nav", 10), ("table4_confidence", 1)]
    {
        let md = std::fs::read_to_string(out.join("tables").join(format!("{t}.md"))).unwrap();
        let csv = std::fs::read_to_string(out.join("tables").join(format!("{t}.csv"))).unwrap();
        assert!(md.lines().count() >= 5 && csv.lines().count() >= 4, "{t}:\n{md}");
        // Every row has our figures, not only the paper's.
        assert!(csv.lines().skip(1).all(|l| l.split(',').nth(col).is_some_and(|c| c != "-")), "{t}:\n{csv}");
    }
    for f in ["inclusion_all", "compactness_final_mean", "solved_confidence_mean", "success_rate"] {
        let png = std::fs::read(out.join("figures").join(format!("{f}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
    assert!(stdout.contains("reproduce finished"), "{stdout}");
    // --resume runs only what did not finish: here nothing, and the tables are written again.
    let table = out.join("tables/table1_validity.md");
    std::fs::remove_file(&table).unwrap();
    let again = |extra: &[&str]| {
        let mut args = vec!["reproduce", "--quick", "--resume", "--out", out.to_str().unwrap()];
        args.extend(extra);
        Command::new(gmipc()).args(&args).output().unwrap()
    };
    let o = again(&["--calibration-trials", "1"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("finished before, 0 to run"), "{stdout}");
    assert!(table.is_file());
    // Other flags than the run's own are refused, naming both.
    let o = again(&[]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--calibration-trials 1") && err.contains("--resume"), "{err}");
}

/// `gmipc reproduce ARGS --out OUT`, which must succeed: its stdout.
fn succeeded(out: &std::path::Path, args: &[&str]) -> String {
    let o = Command::new(gmipc()).arg("reproduce").args(args).arg("--out").arg(out).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{args:?}: {stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    stdout
}

/// `gmipc reproduce ARGS --out OUT` refused as bad input before any job starts: its stderr.
fn refused(out: &std::path::Path, args: &[&str]) -> String {
    let o = Command::new(gmipc()).arg("reproduce").args(args).arg("--out").arg(out).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{args:?}");
    assert!(!out.join("logs").exists(), "{args:?}: nothing started");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn resume_without_an_earlier_run_is_refused() {
    let out = scratch("noresume");
    let err = refused(&out, &["--quick", "--resume"]);
    assert!(err.contains("done.txt") && err.contains("nothing to go on with"), "{err}");
}

#[test]
fn missing_models_are_named_before_any_job_starts() {
    let out = scratch("nomodels");
    let empty = out.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let err = refused(&out, &["--models", empty.to_str().unwrap()]);
    assert!(err.contains("--models") && err.contains("gm-ipc-chair"), "{err}");
}

#[test]
fn bad_calibration_flags_are_named_before_any_job_starts() {
    let out = scratch("badcal");
    for (flag, value) in [("--calibration-trials", "0"), ("--calibration-epsilon", "1.5")] {
        let err = refused(&out, &["--quick", flag, value]);
        assert!(err.contains(flag), "{err}");
    }
    // The shipped sizes train; they mean nothing with --models or --quick.
    for other in [&["--quick"][..], &["--models", "models"]] {
        let err = refused(&out, &[&["--shipped-sizes"][..], other].concat());
        assert!(err.contains("--shipped-sizes"), "{other:?}: {err}");
    }
}

#[test]
fn only_runs_the_named_models_and_what_they_need() {
    let out = scratch("only");
    let err = refused(&out, &["--quick", "--only", "gm-ipc-chair,gm-ipc-kitchen"]);
    assert!(err.contains("\"gm-ipc-kitchen\"") && err.contains("ellip-2-mixed"), "{err}");
    let stdout = succeeded(&out, &["--quick", "--only", "gm-ipc-chair"]);
    // Its data, DAgger round, training, calibration and validity, and the references beside it.
    assert!(stdout.contains("reproduce: 8 jobs"), "{stdout}");
    let v: ValidityReport = read(&out.join("eval/gm-ipc-chair/validity.json")).unwrap();
    assert_eq!(v.trials, 1);
    for r in ["oracle-chair", "em-chair"] {
        assert!(out.join("eval").join(r).join("validity.json").is_file(), "{r}");
    }
    let models: Vec<_> =
        std::fs::read_dir(out.join("models")).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(models.iter().all(|f| f.to_string_lossy().starts_with("gm-ipc-chair.")), "{models:?}");
    // The tables are written with the other rows empty.
    let csv = std::fs::read_to_string(out.join("tables/table1_validity.csv")).unwrap();
    assert!(csv.lines().any(|l| l.starts_with("chair,gm-ipc,") && !l.contains(",-,-,")), "{csv}");
    assert!(csv.lines().any(|l| l.starts_with("chair,ellip-1,-,")), "{csv}");
    // --resume goes on only with the same selection.
    let o = Command::new(gmipc())
        .args(["reproduce", "--quick", "--resume", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--only gm-ipc-chair"));
}
