//! `gmipc calibrate` re-chooses a model's covariance scale on trials the model drives itself
//! and rewrites only its sidecar (atomically, the previous calibration kept); `--dry-run`
//! writes nothing; bad arguments are input errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use shared_types::files::ScratchDir;

mod common;
use common::gmipc;

/// A copy of the shipped chair model in a scratch directory, removed when the test ends.
fn chair_copy(tag: &str) -> (ScratchDir, PathBuf) {
    let dir = ScratchDir::new(&format!("gmipc-calibrate-{tag}")).unwrap();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/gm-ipc-chair");
    for ext in ["safetensors", "json"] {
        std::fs::copy(shipped.with_extension(ext), dir.join(format!("m.{ext}"))).unwrap();
    }
    let model = dir.join("m.safetensors");
    (dir, model)
}

fn calibrate(model: &Path, extra: &[&str]) -> Output {
    Command::new(gmipc())
        .args(["calibrate", "--model", model.to_str().unwrap(), "--scenario", "chair", "--trials", "2"])
        // Two trials are too few for the default miss target (it needs 199 served steps).
        .args(["--rounds", "1", "--epsilon", "0.2", "--miss", "0"])
        .args(extra)
        .output()
        .unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn the_new_scale_goes_into_the_sidecar_and_nothing_else_changes() {
    let (_dir, model) = chair_copy("write");
    let side = model.with_extension("json");
    let (weights, before) = (std::fs::read(&model).unwrap(), json(&side));
    let dry = calibrate(&model, &["--dry-run"]);
    assert!(dry.status.success(), "{}", String::from_utf8_lossy(&dry.stderr));
    assert_eq!(json(&side), before, "--dry-run changed the sidecar");

    let o = calibrate(&model, &[]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
    let after = json(&side);
    let round = &after["calibration"]["rounds"][0];
    let (scale_in, factor) = (round["scale_in"].as_f64().unwrap(), round["factor"].as_f64().unwrap());
    assert_eq!(scale_in, before["cov_scale"].as_f64().unwrap());
    assert!((after["cov_scale"].as_f64().unwrap() - scale_in * factor).abs() < 1e-9, "{after}");
    assert!(factor >= 0.5, "a round never shrinks by more than half: {factor}");
    assert!(after["calibration"]["method"].as_str().unwrap().contains("closed-loop"));
    assert_eq!(after["calibration"]["before"]["cov_scale"], before["cov_scale"]);
    for key in ["components", "grid", "fusion"] {
        assert_eq!(after["architecture"][key], before["architecture"][key], "{key}");
    }
    assert_eq!(std::fs::read(&model).unwrap(), weights, "the weights were rewritten");
    assert!(stdout.contains("covariance scale"), "{stdout}");
}

#[test]
fn bad_arguments_are_input_errors_that_name_the_input() {
    let (_dir, model) = chair_copy("bad");
    let o = calibrate(&model, &["--rounds", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--rounds"));
    let missing = model.with_file_name("absent.safetensors");
    let o = calibrate(&missing, &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("absent"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_serve_weight_is_calibrated_on_a_copy_and_written_with_the_scale() {
    let (_dir, model) = chair_copy("serve");
    let side = model.with_extension("json");
    let (weights, before) = (std::fs::read(&model).unwrap(), json(&side));
    assert_ne!(before["serve_weight"].as_f64(), Some(0.1));
    let dry = calibrate(&model, &["--serve-weight", "0.1", "--dry-run"]);
    assert!(dry.status.success(), "{}", String::from_utf8_lossy(&dry.stderr));
    assert_eq!(json(&side), before, "--dry-run changed the sidecar");
    let o = calibrate(&model, &["--serve-weight", "0.1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let after = json(&side);
    assert_eq!(after["serve_weight"].as_f64(), Some(0.1), "{after}");
    assert_eq!(after["calibration"]["before"]["cov_scale"], before["cov_scale"]);
    assert_eq!(std::fs::read(&model).unwrap(), weights, "the weights were rewritten");
    let bad = calibrate(&model, &["--serve-weight", "1.5"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--serve-weight"));
}
