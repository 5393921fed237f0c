//! `gmipc run --ipc MODEL_FILE` serves a GM-IPC network in the ipc stage; a bad model file is a
//! one-line input error before any stage starts.

use std::path::PathBuf;
use std::process::Command;

use gmipc_ipc::model::{Architecture, GmIpc};
use gmipc_ipc::persist::{self, ModelInfo};
use shared_types::files::ScratchDir;

mod common;
use common::gmipc;

/// An untrained model file, in a directory removed when the test ends (pass or fail).
fn model_file(tag: &str) -> (ScratchDir, PathBuf) {
    model_file_with(tag, |_| {})
}

fn model_file_with(tag: &str, edit: impl Fn(&mut Architecture)) -> (ScratchDir, PathBuf) {
    let dir = ScratchDir::new(&format!("gmipc-serve-{tag}")).unwrap();
    let path = dir.join("untrained.safetensors");
    let device = burn::prelude::Device::flex();
    device.seed(1);
    let mut arch = Architecture {
        components: 3,
        grid: 128,
        fusion: 64,
        max_trace: gmipc_ipc::model::DEFAULT_MAX_TRACE,
        head: Default::default(),
        slot_shape: false,
        slot_heights: false,
        slot_above_floor: false,
        slot_seen: false,
    };
    edit(&mut arch);
    let info = ModelInfo {
        format: persist::FORMAT.into(),
        architecture: arch,
        rho: 0.95,
        smoothing: 1.0,
        name: "untrained".into(),
        trained_on: "nothing".into(),
        options: serde_json::Value::Null,
        val_inclusion: None,
        cov_scale: 1.0,
        calibration: None,
        serve_weight: None,
        maps: Default::default(),
    };
    persist::save(&GmIpc::new(&arch, &device), &info, &path).unwrap();
    (dir, path)
}

#[test]
fn a_model_file_is_served_by_the_ipc_stage() {
    let (_dir, model) = model_file("ok");
    let out = model.with_file_name("run");
    let o = Command::new(gmipc())
        .args([
            "run",
            "--scenario",
            "chair",
            "--seed",
            "3",
            "--steps",
            "90",
            "--ipc",
            model.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: gmipc_eval::report::RunSummary =
        gmipc_eval::report::read(&out.join("summary.json")).unwrap();
    assert!(summary.ipc.ends_with("untrained.safetensors"), "{summary:?}");
    assert!(summary.steps > 20, "{summary:?}");
    let csv = std::fs::read_to_string(out.join("steps.csv")).unwrap();
    let steps = gmipc_sim::record::read_steps_csv(&csv).unwrap();
    let with_barriers = steps.iter().filter(|s| s.components > 0).count();
    assert!(with_barriers > 0, "the network's components reached the planner");
}

#[test]
fn a_model_that_reads_heights_says_once_when_its_maps_carry_none() {
    use gmipc_ipc::{Provider, ProviderKind};
    use shared_types::stage::IpcRole;
    let (_dir, model) = model_file_with("heights", |a| {
        a.head = gmipc_ipc::model::Head::Slots;
        a.slot_above_floor = true;
    });
    let config = shared_types::config::Config::default();
    let header = shared_types::OccupancyHeader { grid: config.grid.spec(), ..Default::default() };
    // A 6 x 6 cell block ahead of the robot, as occupancy only (1) and with height codes.
    let map = |code: u8| {
        let mut cells = vec![0u8; 128 * 128];
        for (i, j) in (60..66).flat_map(|i| (80..86).map(move |j| (i, j))) {
            cells[j * 128 + i] = code;
        }
        cells
    };
    let (flat, tall) = (map(1), map(shared_types::heights::height_code(0.6)));
    let mut warned = Provider::new(ProviderKind::Model(model.clone()), &config).unwrap();
    let said: Vec<Option<String>> = (0..6)
        .map(|_| {
            warned.provide(&header, &flat, None);
            warned.warning()
        })
        .collect();
    let once: Vec<&String> = said.iter().flatten().collect();
    assert_eq!(once.len(), 1, "{said:?}");
    assert!(once[0].contains("heights") && once[0].contains("untrained.safetensors"), "{}", once[0]);
    let mut fine = Provider::new(ProviderKind::Model(model), &config).unwrap();
    for _ in 0..6 {
        fine.provide(&header, &tall, None);
        assert_eq!(fine.warning(), None);
    }
    // A model that reads occupancy only never warns.
    let (_plain_dir, plain_model) = model_file("plain");
    let mut plain = Provider::new(ProviderKind::Model(plain_model), &config).unwrap();
    for _ in 0..6 {
        plain.provide(&header, &flat, None);
        assert_eq!(plain.warning(), None);
    }
}

#[test]
fn a_truncated_model_file_is_a_clear_error() {
    let (_dir, model) = model_file("bad");
    let bytes = std::fs::read(&model).unwrap();
    std::fs::write(&model, &bytes[..bytes.len() / 3]).unwrap();
    let out = model.with_file_name("run");
    let o = Command::new(gmipc())
        .args([
            "run",
            "--scenario",
            "chair",
            "--ipc",
            model.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("untrained.safetensors") && !err.contains("panicked"), "{err}");
    assert!(!out.join("pids.json").exists(), "no stage started");
}
