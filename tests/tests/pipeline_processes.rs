//! `gmipc run` as four processes: bit-identical to the in-process runner in lockstep, stages
//! swappable through the pipeline config, and faults handled (a stage killed, a bad mixture).

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use gmipc_eval::report::{RunSummary, read};
use gmipc_eval::runner::run_trial;
use gmipc_ipc::{Provider, ProviderKind};
use gmipc_sim::record::{StepStatus, TRAJECTORY_COLUMNS, read_steps_csv, steps_csv};
use gmipc_sim::{Scenario, Scene};
use gpu_kernels::Compute;
use shared_types::config::{ComputePolicy, Config};
use shared_types::files::ScratchDir;

mod common;
use common::{bin, example, gmipc};

/// Removed when the test ends, pass or fail.
fn out_dir(tag: &str) -> ScratchDir {
    ScratchDir::new(&format!("gmipc-pipeline-{tag}")).unwrap()
}

/// `gmipc run` with the stage binaries of this build (they sit next to gmipc).
fn gmipc_run(args: &[&str]) -> Output {
    Command::new(gmipc()).arg("run").args(args).output().expect("gmipc runs")
}

fn trajectory_columns(csv: &str) -> Vec<String> {
    csv.lines().map(|l| l.split(',').take(TRAJECTORY_COLUMNS).collect::<Vec<_>>().join(",")).collect()
}

#[test]
fn four_processes_in_lockstep_match_the_in_process_runner_bit_for_bit() {
    let out = out_dir("lockstep");
    let o =
        gmipc_run(&["--scenario", "mixed", "--seed", "3", "--steps", "80", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("steps.csv")).unwrap();

    let mut config = Config::default();
    config.run.max_steps = 80;
    let trial = run_trial(
        Scene::generate(Scenario::Mixed, 3),
        &config,
        Provider::new(ProviderKind::Em, &config).unwrap(),
        Compute::new(ComputePolicy::Cpu).unwrap(),
        3,
    );
    let expected = steps_csv(&trial.rows);
    let (a, b) = (trajectory_columns(&csv), trajectory_columns(&expected));
    assert_eq!(a.len(), b.len(), "step counts differ");
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "row {i} differs");
    }
    assert!(a.len() > 50);

    let summary: RunSummary = read(&out.join("summary.json")).unwrap();
    assert_eq!((summary.scenario.as_str(), summary.mode.as_str()), ("mixed", "lockstep"), "{summary:?}");
    assert!(!summary.compute_adapter.is_empty());
    for (stage, q) in summary.latency_ms.rows().into_iter().chain(summary.hop_latency_ms.rows()) {
        let q = q.unwrap_or_else(|| panic!("{stage}: no latency in {summary:?}"));
        assert!(q.p50 > 0.0 && q.p99 >= q.p50, "{stage}: {q:?}");
    }
    let pids: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("pids.json")).unwrap()).unwrap();
    assert_eq!(pids.as_object().unwrap().len(), 4);
    assert_eq!(&std::fs::read(out.join("trajectory.png")).unwrap()[..4], b"\x89PNG");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("end_to_end"), "{stdout}");
}

#[test]
fn a_stage_swapped_through_the_pipeline_config_runs() {
    let out = out_dir("swap");
    std::fs::create_dir_all(&out).unwrap();
    let pipeline = out.join("pipeline.toml");
    std::fs::write(
        &pipeline,
        format!(
            "[stages]\nsim = \"gmipc-sim\"\nperception = \"{}\"\nipc = \"gmipc-ipc\"\nplanner = \"gmipc-planner\"\n",
            example("perception_stage").display()
        ),
    )
    .unwrap();
    let o = gmipc_run(&[
        "--scenario",
        "chair",
        "--seed",
        "1",
        "--steps",
        "40",
        "--pipeline",
        pipeline.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: RunSummary = read(&out.join("summary.json")).unwrap();
    assert_eq!(summary.steps, 40, "{summary:?}");
    assert_eq!(summary.missed_commands, 0);
    // Only the replacement writes this line: the stock stage logs nothing here.
    let log = std::fs::read_to_string(out.join("logs/perception.log")).unwrap();
    let served: u64 = log
        .strip_prefix("[perception-example] served ")
        .and_then(|r| r.trim().strip_suffix(" maps"))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("the replacement's marker is missing: {log:?}"));
    assert!(served >= 40, "the replacement served every step's map: {log:?}");
}

#[test]
fn a_mixture_with_nan_is_rejected_and_the_robot_holds() {
    let out = out_dir("nan");
    let ipc = format!("ipc={}", bin("nan-ipc").display());
    let o = gmipc_run(&[
        "--scenario",
        "sofa",
        "--seed",
        "2",
        "--steps",
        "30",
        "--stage",
        &ipc,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("steps.csv")).unwrap();
    for s in read_steps_csv(&csv).unwrap() {
        if s.seq % 5 == 4 {
            assert_eq!(s.status, StepStatus::Hold, "{s:?}");
            assert_eq!(s.velocity, [0.0, 0.0], "step {} must not move", s.seq);
        } else {
            assert_ne!(s.status, StepStatus::Hold, "{s:?}");
        }
    }
    let log = std::fs::read_to_string(out.join("logs/planner.log")).unwrap();
    assert!(log.contains("mixture rejected") && log.contains("mean"), "{log}");
}

fn wait_for(path: &Path, timeout: Duration) {
    let t = Instant::now();
    while !path.exists() {
        assert!(t.elapsed() < timeout, "{} never appeared", path.display());
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_stage_killed_during_a_realtime_run_is_named_the_robot_holds_and_the_next_run_starts() {
    let out = out_dir("kill");
    let mut run = Command::new(gmipc())
        .args([
            "run",
            "--scenario",
            "multi-sofa",
            "--seed",
            "4",
            "--realtime",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(&out.join("pids.json"), Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(800));
    let pids: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("pids.json")).unwrap()).unwrap();
    let victim = pids["perception"].as_i64().unwrap() as i32;
    let killed_at = Instant::now();
    // SAFETY: kill(2) on the perception stage's pid from pids.json.
    unsafe { libc::kill(victim, libc::SIGKILL) };
    let status = loop {
        if let Some(s) = run.try_wait().unwrap() {
            break s;
        }
        assert!(killed_at.elapsed() < Duration::from_secs(10), "launcher still running");
        std::thread::sleep(Duration::from_millis(5));
    };
    let took = killed_at.elapsed();
    assert!(!status.success());
    assert!(took < Duration::from_secs(2), "launcher took {took:?} to exit");
    let mut err = String::new();
    std::io::Read::read_to_string(&mut run.stderr.take().unwrap(), &mut err).unwrap();
    assert!(err.contains("stage perception died"), "{err}");

    // The sim wrote what it had: the step in flight got no command and the robot held.
    let csv = std::fs::read_to_string(out.join("steps.csv")).expect("steps.csv written on shutdown");
    let last = read_steps_csv(&csv).unwrap().pop().unwrap();
    assert_eq!(last.status, StepStatus::Missed, "{last:?}");
    assert_eq!(last.velocity, [0.0, 0.0]);
    let sim: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("sim.json")).unwrap()).unwrap();
    assert_eq!(sim["status"], "interrupted");

    // The next run starts cleanly.
    let again = out_dir("after-kill");
    let o =
        gmipc_run(&["--scenario", "chair", "--seed", "2", "--steps", "20", "--out", again.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn the_launcher_names_a_dead_stage_and_shows_its_stderr() {
    let out = out_dir("dead");
    std::fs::create_dir_all(&out).unwrap();
    let script = out.join("broken-planner.sh");
    std::fs::write(&script, "#!/bin/sh\necho 'cannot open the solver: boom' >&2\nexit 3\n").unwrap();
    std::fs::set_permissions(&script, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let stage = format!("planner={}", script.display());
    let o =
        gmipc_run(&["--scenario", "chair", "--seed", "1", "--stage", &stage, "--out", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("stage planner exited") && err.contains("boom"), "{err}");
}
