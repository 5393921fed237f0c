//! Which command runs each stage: the pipeline file, then `--stage NAME=COMMAND` overrides.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use shared_types::config::{ConfigError, bad_value, parse_toml, read_text};

pub const STAGES: [&str; 4] = ["sim", "perception", "ipc", "planner"];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PipelineFile {
    stages: BTreeMap<String, String>,
}

/// The built-in pipeline: the same as launch/pipeline.toml.
const DEFAULT: &str = include_str!("../../pipeline.toml");

/// Stage name to command line (program and arguments).
pub fn load(file: Option<&Path>, overrides: &[String]) -> Result<BTreeMap<String, Vec<String>>, ConfigError> {
    let text = match file {
        Some(p) => read_text("pipeline", p)?,
        None => DEFAULT.to_owned(),
    };
    let with_path = |e: ConfigError| ConfigError { path: file.map(Path::to_owned), ..e };
    let parsed: PipelineFile = parse_toml("pipeline", &text).map_err(with_path)?;
    let mut stages = BTreeMap::new();
    for (name, cmd) in parsed.stages {
        if !STAGES.contains(&name.as_str()) {
            return Err(with_path(bad_value(
                "pipeline",
                &format!("stages.{name}"),
                "is not a stage: sim, perception, ipc, planner".into(),
            )));
        }
        stages.insert(name, split(&cmd));
    }
    for o in overrides {
        let Some((name, cmd)) = o.split_once('=') else {
            return Err(bad_value("pipeline", "--stage", format!("{o:?} is not NAME=COMMAND")));
        };
        if !STAGES.contains(&name) {
            return Err(bad_value(
                "pipeline",
                "--stage",
                format!("{name:?} is not a stage: sim, perception, ipc, planner"),
            ));
        }
        stages.insert(name.to_owned(), split(cmd));
    }
    for s in STAGES {
        match stages.get(s) {
            Some(c) if !c.is_empty() => {}
            _ => {
                return Err(with_path(bad_value(
                    "pipeline",
                    &format!("stages.{s}"),
                    "is missing or empty".into(),
                )));
            }
        }
    }
    Ok(stages)
}

fn split(cmd: &str) -> Vec<String> {
    cmd.split_whitespace().map(str::to_owned).collect()
}

/// A bare program name resolves next to the running gmipc, then on PATH.
pub fn resolve(program: &str) -> PathBuf {
    let p = Path::new(program);
    if p.components().count() > 1 {
        return p.to_owned();
    }
    if let Some(dir) = std::env::current_exe().ok().and_then(|e| e.parent().map(Path::to_owned)) {
        let beside = dir.join(program);
        if beside.is_file() {
            return beside;
        }
    }
    p.to_owned()
}
