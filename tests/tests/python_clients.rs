//! The Python clients (clients/python) against real runs: the Python ipc stage swapped into a
//! lockstep trial serves every map with a stamped trace, and the viewer, written from run.json
//! and gmipc_types.py alone, reads the mixtures of a running real-time run. The interpreter is
//! launch/test.sh's virtual environment (GMIPC_PYTHON: iceoryx2 0.10.0, numpy, mcap).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use gmipc_sim::record::read_steps_csv;
use shared_types::Stamp;

mod common;
use common::gmipc;

fn python() -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let py = std::env::var("GMIPC_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|_| root.join("target/pyenv/bin/python"));
    assert!(
        py.is_file(),
        "{} is missing: launch/test.sh installs the Python clients' environment (or set GMIPC_PYTHON)",
        py.display()
    );
    py.display().to_string()
}

fn client(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../clients/python").join(name).display().to_string()
}

/// Removed when it goes out of scope, pass or fail.
fn scratch(tag: &str) -> shared_types::files::ScratchDir {
    shared_types::files::ScratchDir::new(&format!("gmipc-py-{tag}")).unwrap()
}

#[test]
fn the_python_ipc_stage_serves_a_lockstep_trial() {
    let out = scratch("stage");
    let stage = format!("ipc=[\"{}\", \"{}\"]", python(), client("ipc_stage.py"));
    let o = Command::new(gmipc())
        .args([
            "run",
            "--scenario",
            "mixed",
            "--seed",
            "9000000",
            "--steps",
            "30",
            "--stage",
            &stage,
            "--out",
        ])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let log = std::fs::read_to_string(out.join("logs/ipc.log")).unwrap();
    assert!(log.contains("[ipc-python] served 30 mixtures"), "the Python stage did not serve the run: {log}");
    let steps = read_steps_csv(&std::fs::read_to_string(out.join("steps.csv")).unwrap()).unwrap();
    assert_eq!(steps.len(), 30);
    for s in &steps {
        let (rx, tx) = (s.stamps_ns[Stamp::IpcReceive as usize], s.stamps_ns[Stamp::IpcPublish as usize]);
        let before = s.stamps_ns[Stamp::PerceptionPublish as usize];
        assert!(
            before > 0 && rx >= before && tx >= rx,
            "step {}: ipc stamps {rx} {tx} after {before}",
            s.seq
        );
    }
    // The fit serves the furniture in view: the planner got barriers.
    assert!(steps.iter().filter(|s| s.components > 0).count() > 20, "{steps:?}");
}

#[test]
fn the_python_viewer_reads_the_mixtures_of_a_running_realtime_run() {
    let out = scratch("viewer");
    let mut run = Command::new(gmipc())
        .args(["run", "--realtime", "--scenario", "mixed", "--seed", "9000000", "--steps", "40", "--out"])
        .arg(out.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The viewer waits for run.json, which appears before the first step.
    let o = Command::new(python())
        .arg(client("viewer.py"))
        .arg("--out")
        .arg(out.path())
        .args(["--count", "10"])
        .output()
        .unwrap();
    let status = run.wait().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}{}", String::from_utf8_lossy(&o.stderr));
    assert!(status.success(), "the run failed");
    let seqs: Vec<u64> =
        text.lines().filter_map(|l| l.strip_prefix("mixture ")?.split(':').next()?.parse().ok()).collect();
    assert_eq!(seqs.len(), 10, "{text}");
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "mixtures in step order, none lost: {seqs:?}");
    assert!(text.lines().last().unwrap().contains("10 mixtures"), "{text}");
}
