//! `gmipc scene`: write a scene as JSON and as a picture, so a person can see what the
//! simulator made.

use std::path::PathBuf;

use gmipc_eval::plots::scene_plot;
use gmipc_eval::write::write_json;
use gmipc_sim::{Scenario, Scene, Simulator};
use serde_json::json;
use shared_types::{ARENA_HALF, Config};

use crate::Failure;

/// The `--scenario` help of every command that takes one.
pub(crate) const SCENARIO_HELP: &str = "chair, sofa, multi-sofa, mixed (the paper's four) or furnished (two or \
    three pieces from a wider catalogue: chairs, L-sofas, straight sofas, blocks up to 5 m, tables)";

/// Which scene: a generated scenario or a scene file.
#[derive(clap::Args)]
pub struct SceneArgs {
    #[arg(long, required_unless_present = "scene", conflicts_with = "scene", help = SCENARIO_HELP)]
    pub scenario: Option<Scenario>,
    /// Seed of the scenario's random layout and sizes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A scene file (TOML, obstacles box by box) instead of a generated scenario.
    #[arg(long, value_name = "FILE.toml")]
    pub scene: Option<PathBuf>,
}

impl SceneArgs {
    pub fn load(&self) -> Result<Scene, Failure> {
        match (&self.scene, self.scenario) {
            (Some(file), _) => Scene::load(file).map_err(|e| Failure::input(e.to_string())),
            (None, Some(s)) => Ok(Scene::generate(s, self.seed)),
            (None, None) => Err(Failure::input("give --scenario or --scene")),
        }
    }
}

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    scene: SceneArgs,
    /// Pipeline config (camera, robot, grid) to use instead of the defaults.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Directory for scene.json and scene.png (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

pub fn load_config(path: &Option<PathBuf>) -> Result<Config, Failure> {
    match path {
        Some(p) => Config::load(p).map_err(|e| Failure::input(e.to_string())),
        None => Ok(Config::default()),
    }
}

/// The config a model is served with: its perception map made the one it was trained on
/// (`persist::configure_for`), with a note on stderr when that changed the config.
pub fn serve_config(config: &mut Config, kind: &gmipc_ipc::ProviderKind) -> Result<(), Failure> {
    if let gmipc_ipc::ProviderKind::Model(p) = kind
        && let Some(note) = gmipc_ipc::persist::configure_for(config, p).map_err(Failure::input)?
    {
        eprintln!("note: {note}");
    }
    Ok(())
}

pub fn run(args: Args) -> Result<(), Failure> {
    let config = load_config(&args.config)?;
    let scene = args.scene.load()?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| Failure::runtime(format!("cannot create {}: {e}", args.out.display())))?;

    let mut sim = Simulator::new(scene.clone(), &config, 0);
    sim.observe();
    let frame = sim.frame();
    let obstacles: Vec<_> = scene
        .obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let area = sim.truth().area(&[i]);
            json!({
                "name": o.name,
                "kind": o.kind,
                "boxes": o.boxes,
                "footprint": o.footprint(),
                "footprint_area_m2": area,
                "camera_returns_at_start": frame.hits[i],
            })
        })
        .collect();
    let doc = json!({
        "scenario": scene.scenario,
        "seed": scene.seed,
        "start": scene.start,
        "goal": scene.goal,
        "arena": [[-ARENA_HALF, -ARENA_HALF], [ARENA_HALF, ARENA_HALF]],
        "obstacles": obstacles,
        "camera_frame_at_start": {
            "pose": { "position": frame.pose.position, "yaw": frame.pose.yaw },
            "points": frame.points.len(),
            "visible_obstacles": sim.visible(),
        },
    });
    let json_path = args.out.join("scene.json");
    write_json(&json_path, &doc)
        .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", json_path.display())))?;
    let png_path = args.out.join("scene.png");
    scene_plot(&scene, Some(frame), config.camera.hfov_deg, config.robot.radius)
        .save(&png_path)
        .map_err(Failure::runtime)?;
    println!(
        "{} seed {}: {} obstacles, start {:?}, goal {:?}; the camera sees {} of them at the start ({} returns)",
        scene.scenario,
        scene.seed,
        scene.obstacles.len(),
        scene.start.map(|v| (v * 100.0).round() / 100.0),
        scene.goal.map(|v| (v * 100.0).round() / 100.0),
        sim.visible().len(),
        frame.points.len()
    );
    println!("wrote {} and {}", json_path.display(), png_path.display());
    Ok(())
}
