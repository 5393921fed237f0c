//! `gmipc train` calibrates for the config the model will be served with.

use std::process::Command;

fn gmipc(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gmipc")).args(args).env("GMIPC_COMPUTE", "cpu").output().unwrap()
}

#[test]
fn calibration_counts_the_components_the_configured_min_weight_serves() {
    let dir = shared_types::files::ScratchDir::new("gmipc-train-test").unwrap();
    let data = dir.join("data");
    let o = gmipc(&["datagen", "--scenario", "chair", "--trials", "2", "--out", data.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cfg = dir.join("serve.toml");
    std::fs::write(&cfg, "[ipc]\nmin_weight = 0.4\n").unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[ipc]\nmin_weight = 7\n").unwrap();
    for (config, want) in [(None, None), (Some(&cfg), Some(0.4)), (Some(&bad), None)] {
        let model = dir.join("m.safetensors");
        let mut args = vec!["train", "--data", data.to_str().unwrap(), "--components", "2", "--epochs", "1"];
        args.extend(["--out", model.to_str().unwrap()]);
        if let Some(c) = config {
            args.extend(["--config", c.to_str().unwrap()]);
        }
        let o = gmipc(&args);
        if config == Some(&bad) {
            // Refused before training, naming the key; nothing written.
            assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
            assert!(String::from_utf8_lossy(&o.stderr).contains("ipc.min_weight"));
            continue;
        }
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let side: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("m.json")).unwrap()).unwrap();
        let used = side["calibration"]["min_weight"].as_f64().unwrap();
        let default = shared_types::config::IpcConfig::default().min_weight;
        // The slot head serves from its own weight or the config's, whichever is larger.
        let serve = side["serve_weight"].as_f64().unwrap_or(0.0);
        assert_eq!(used, want.unwrap_or(default).max(serve), "{side}");
        std::fs::remove_file(&model).unwrap();
    }
}

#[test]
fn a_slot_shape_and_heights_model_says_so_in_its_sidecar_and_serves() {
    let dir = shared_types::files::ScratchDir::new("gmipc-train-shape").unwrap();
    let data = dir.join("data");
    let o = gmipc(&["datagen", "--scenario", "sofa", "--trials", "2", "--out", data.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let model = dir.join("m.safetensors");
    let train = |extra: &[&str]| {
        let mut args = vec!["train", "--data", data.to_str().unwrap(), "--components", "4", "--epochs", "1"];
        args.extend(["--out", model.to_str().unwrap()]);
        args.extend(extra);
        gmipc(&args)
    };
    // The attention head has no clusters to read a shape from: refused before any training.
    let o = train(&["--head", "attention", "--slot-shape"]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--slot-shape"));
    assert!(!model.exists());
    let o = train(&["--head", "attention", "--slot-heights"]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--slot-heights"));
    assert!(!model.exists());
    let o = train(&["--slot-width", "2"]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--slot-width 2"));
    assert!(!model.exists());
    let o = train(&["--slot-shape", "--slot-heights", "--slot-above-floor", "--slot-width", "32"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let side: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("m.json")).unwrap()).unwrap();
    assert_eq!(side["architecture"]["slot_shape"], serde_json::Value::Bool(true), "{side}");
    assert_eq!(side["architecture"]["slot_heights"], serde_json::Value::Bool(true), "{side}");
    assert_eq!(side["architecture"]["slot_above_floor"], serde_json::Value::Bool(true), "{side}");
    assert_eq!(side["architecture"]["fusion"], 32, "{side}");
    // Fine-tuning from it: the same flags start from its weights; other flags are refused
    // before any training, naming the file.
    let tuned = dir.join("tuned.safetensors");
    let tune = |extra: &[&str]| {
        let mut args = vec!["train", "--data", data.to_str().unwrap(), "--components", "4", "--epochs", "1"];
        args.extend(["--init", model.to_str().unwrap(), "--out", tuned.to_str().unwrap()]);
        args.extend(extra);
        gmipc(&args)
    };
    let o = tune(&["--slot-shape"]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--init"), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!tuned.exists());
    let o = tune(&["--slot-shape", "--slot-heights", "--slot-above-floor", "--slot-width", "32"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let side: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("tuned.json")).unwrap()).unwrap();
    assert!(side["trained_on"].as_str().is_some_and(|t| t.contains("from")), "{side}");
    // The file loads with the wider input and drives a closed-loop trial.
    let out = dir.join("eval");
    let o = gmipc(&[
        "eval",
        "validity",
        "--model",
        model.to_str().unwrap(),
        "--scenario",
        "sofa",
        "--trials",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("validity.json")).unwrap()).unwrap();
    assert!(v["inclusion_all"].as_f64().is_some_and(|x| (0.0..=1.0).contains(&x)), "{v}");
}
