//! Which command runs each stage: the pipeline file, then `--stage NAME=COMMAND` overrides. A
//! command is a string split on whitespace, or a TOML array of program and arguments (for a
//! path or an argument with spaces in it): `ipc = ["/opt/my stages/ipc", "--fast"]`, and on the
//! command line `--stage 'ipc=["/opt/my stages/ipc", "--fast"]'`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use shared_types::config::{ConfigError, bad_value, parse_toml, read_text};

pub const STAGES: [&str; 4] = ["sim", "perception", "ipc", "planner"];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PipelineFile {
    stages: BTreeMap<String, StageCommand>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum StageCommand {
    Line(String),
    Args(Vec<String>),
}

impl StageCommand {
    fn args(self) -> Vec<String> {
        match self {
            StageCommand::Line(s) => split(&s),
            StageCommand::Args(a) => a,
        }
    }
}

/// `--stage`'s COMMAND: a TOML array when it starts with `[`, else split on whitespace.
fn parse_override(name: &str, cmd: &str) -> Result<Vec<String>, ConfigError> {
    if !cmd.trim_start().starts_with('[') {
        return Ok(split(cmd));
    }
    #[derive(Deserialize)]
    struct One {
        c: Vec<String>,
    }
    parse_toml::<One>("pipeline", &format!("c = {cmd}")).map(|o| o.c).map_err(|e| {
        bad_value(
            "pipeline",
            "--stage",
            format!("{name}: {cmd} is not a TOML array of strings ({})", e.message),
        )
    })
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
        stages.insert(name, cmd.args());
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
        stages.insert(name.to_owned(), parse_override(name, cmd)?);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn file(text: &str) -> (tempdir::Dir, PathBuf) {
        let d = tempdir::Dir::new();
        let p = d.0.join("pipeline.toml");
        std::fs::write(&p, text).unwrap();
        (d, p)
    }

    mod tempdir {
        pub struct Dir(pub std::path::PathBuf);
        impl Dir {
            pub fn new() -> Self {
                static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
                let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let p = std::env::temp_dir().join(format!("gmipc-pipeline-{}-{n}", std::process::id()));
                std::fs::create_dir_all(&p).unwrap();
                Dir(p)
            }
        }
        impl Drop for Dir {
            fn drop(&mut self) {
                let _ = std::fs::remove_dir_all(&self.0);
            }
        }
    }

    #[test]
    fn a_path_with_spaces_survives_as_an_array_and_the_string_form_still_splits() {
        let (_d, p) = file(
            "[stages]\nsim = \"gmipc-sim\"\nperception = [\"/opt/my stages/perc\", \"--mode\", \"a b\"]\nipc = \"gmipc-ipc --fast\"\nplanner = \"gmipc-planner\"\n",
        );
        let s = load(Some(&p), &[]).unwrap();
        assert_eq!(s["perception"], ["/opt/my stages/perc", "--mode", "a b"]);
        assert_eq!(s["ipc"], ["gmipc-ipc", "--fast"]);
        let s = load(None, &[r#"planner=["/x y/planner", "--z"]"#.into(), "ipc=my ipc".into()]).unwrap();
        assert_eq!(s["planner"], ["/x y/planner", "--z"]);
        assert_eq!(s["ipc"], ["my", "ipc"]);
    }

    #[test]
    fn a_bad_array_names_the_stage() {
        let e = load(None, &["ipc=[1, 2]".into()]).unwrap_err();
        assert!(e.to_string().contains("ipc"), "{e}");
        let (_d, p) = file("[stages]\nsim = []\nperception = \"p\"\nipc = \"i\"\nplanner = \"q\"\n");
        assert!(load(Some(&p), &[]).unwrap_err().to_string().contains("stages.sim"));
    }
}
