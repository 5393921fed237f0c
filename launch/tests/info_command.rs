//! `gmipc info` as a user runs it: adapter selection by GMIPC_COMPUTE, and config errors that
//! fit on one line and exit non-zero without a panic.

use std::path::PathBuf;
use std::process::{Command, Output};

use gpu_kernels::{AdapterKind, Compute};
use shared_types::config::ComputePolicy;

fn gmipc(compute: &str, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gmipc")).args(args).env("GMIPC_COMPUTE", compute).output().unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn software_policy_names_the_mesa_adapter() {
    let out = gmipc("software", &["info"]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(stdout.contains("llvmpipe") && stdout.contains("Mesa"), "{stdout}");
    assert!(stdout.contains("kind:          software"), "{stdout}");
}

#[test]
fn cpu_policy_names_the_cpu_reference() {
    let out = gmipc("cpu", &["info"]);
    let stdout = text(&out.stdout);
    assert!(out.status.success());
    assert!(stdout.contains("compute adapter: CPU reference"), "{stdout}");
}

#[test]
fn gpu_policy_without_a_gpu_fails_clearly() {
    let has_gpu = Compute::new(ComputePolicy::Auto).unwrap().kind() == AdapterKind::HardwareGpu;
    let out = gmipc("gpu", &["info"]);
    if has_gpu {
        assert!(out.status.success());
        return;
    }
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("no hardware GPU adapter found"), "{stderr}");
}

#[test]
fn unknown_compute_policy_is_an_input_error() {
    let out = gmipc("tpu", &["info"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("\"tpu\""));
}

/// `body` in a file named `name`, in a directory removed when the test ends (pass or fail).
fn config_file(name: &str, body: &[u8]) -> (shared_types::files::ScratchDir, PathBuf) {
    let dir = shared_types::files::ScratchDir::new("gmipc-info-test").unwrap();
    let path = dir.join(name);
    std::fs::write(&path, body).unwrap();
    (dir, path)
}

/// Runs `gmipc info --config` on `body`; returns the single stderr line.
fn config_error(name: &str, body: &[u8]) -> String {
    let (_dir, path) = config_file(name, body);
    let out = gmipc("cpu", &["info", "--config", path.to_str().unwrap()]);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
    assert_eq!(stderr.lines().count(), 1, "{name}: {stderr}");
    assert!(!stderr.contains("panicked"), "{name}: {stderr}");
    assert!(stderr.contains(path.to_str().unwrap()), "{name}: {stderr}");
    stderr
}

#[test]
fn malformed_configs_give_one_line_naming_the_fault() {
    let e = config_error("syntax.toml", b"[camera]\nwidth = 160\nheight = = 120\n");
    assert!(e.contains("line 3"), "{e}");
    let e = config_error("unknown.toml", b"[robot]\nradius = 0.2\nspeeed = 1.0\n");
    assert!(e.contains("line 3") && e.contains("speeed"), "{e}");
    let e = config_error("type.toml", b"[grid]\ncells = \"many\"\n");
    assert!(e.contains("line 2"), "{e}");
    let e = config_error("range.toml", b"[camera]\ndropout = 1.5\n");
    assert!(e.contains("camera.dropout") && e.contains("1.5"), "{e}");
    let e = config_error("binary.toml", &[0xff, 0xfe, 0x00, 0x41]);
    assert!(e.contains("cannot read"), "{e}");
}

#[test]
fn missing_config_file_is_reported() {
    let out = gmipc("cpu", &["info", "--config", "/nonexistent/gmipc.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("/nonexistent/gmipc.toml"));
}

#[test]
fn a_valid_config_is_shown_after_validation() {
    let (_dir, path) = config_file("valid.toml", b"[grid]\ncells = 96\n[compute]\nadapter = \"cpu\"\n");
    let out = Command::new(env!("CARGO_BIN_EXE_gmipc"))
        .args(["info", "--config", path.to_str().unwrap()])
        .env_remove("GMIPC_COMPUTE")
        .output()
        .unwrap();
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(stdout.contains("(valid)") && stdout.contains("cells = 96"), "{stdout}");
    assert!(stdout.contains("compute policy:  cpu (from config compute.adapter)"), "{stdout}");
}
