//! Scenes described box by box in TOML, so users can bring their own furniture:
//!
//! ```toml
//! start = [-3.0, -4.3]
//! goal = [3.0, 4.3]
//!
//! [[obstacle]]
//! name = "table"
//! [[obstacle.box]]
//! center = [0.0, 0.0, 0.72]   # m, world frame; z is the box's middle
//! size = [1.2, 0.8, 0.04]     # full extents along the box's own axes
//! yaw_deg = 30.0              # rotation about z, optional
//! ```

use std::path::Path;

use serde::Deserialize;
use shared_types::config::{ConfigError, bad_value, parse_toml, read_text};

use crate::furniture::{FurnitureKind, Obstacle};
use crate::geometry::Box3;
use crate::scene::Scene;

const WHAT: &str = "scene";
use shared_types::ARENA_HALF;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    start: [f64; 2],
    goal: [f64; 2],
    #[serde(default)]
    obstacle: Vec<ObstacleFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObstacleFile {
    name: Option<String>,
    #[serde(rename = "box")]
    boxes: Vec<BoxFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BoxFile {
    center: [f64; 3],
    size: [f64; 3],
    #[serde(default)]
    yaw_deg: f64,
}

fn finite(key: &str, v: &[f64]) -> Result<(), ConfigError> {
    match v.iter().find(|x| !x.is_finite()) {
        Some(x) => Err(bad_value(WHAT, key, format!("contains {x}"))),
        None => Ok(()),
    }
}

fn in_arena(key: &str, p: [f64; 2]) -> Result<(), ConfigError> {
    finite(key, &p)?;
    if p.iter().any(|v| v.abs() > ARENA_HALF) {
        return Err(bad_value(WHAT, key, format!("= {p:?} is outside the arena [-5, 5]^2")));
    }
    Ok(())
}

impl Scene {
    /// Reads a scene file; every error names the file and the field or line at fault.
    pub fn load(path: &Path) -> Result<Scene, ConfigError> {
        let text = read_text(WHAT, path)?;
        Scene::parse(&text).map_err(|e| ConfigError { path: Some(path.to_owned()), ..e })
    }

    pub fn parse(text: &str) -> Result<Scene, ConfigError> {
        let file: SceneFile = parse_toml(WHAT, text)?;
        in_arena("start", file.start)?;
        in_arena("goal", file.goal)?;
        let mut obstacles = Vec::new();
        for (i, o) in file.obstacle.iter().enumerate() {
            if o.boxes.is_empty() {
                return Err(bad_value(
                    WHAT,
                    &format!("obstacle[{i}].box"),
                    "is empty: give at least one box".into(),
                ));
            }
            let mut boxes = Vec::new();
            for (j, b) in o.boxes.iter().enumerate() {
                let key = |f: &str| format!("obstacle[{i}].box[{j}].{f}");
                finite(&key("center"), &b.center)?;
                finite(&key("size"), &b.size)?;
                finite(&key("yaw_deg"), &[b.yaw_deg])?;
                if b.size.iter().any(|&s| s <= 0.0) {
                    return Err(bad_value(WHAT, &key("size"), format!("= {:?} must be positive", b.size)));
                }
                if b.center[2] - b.size[2] / 2.0 < -1e-9 {
                    return Err(bad_value(
                        WHAT,
                        &key("center"),
                        format!("= {:?} puts the box below the floor", b.center),
                    ));
                }
                let bx =
                    Box3 { center: b.center, half: b.size.map(|s| s / 2.0), yaw: b.yaw_deg.to_radians() };
                for (k, c) in bx.footprint().corners().into_iter().enumerate() {
                    in_arena(&format!("{} (corner {k})", key("center")), c)?;
                }
                boxes.push(bx);
            }
            let name = o.name.clone().unwrap_or_else(|| format!("obstacle-{}", i + 1));
            obstacles.push(Obstacle { name, kind: FurnitureKind::Custom, boxes });
        }
        let scene =
            Scene { scenario: "custom".into(), seed: 0, obstacles, start: file.start, goal: file.goal };
        for (key, p) in [("start", scene.start), ("goal", scene.goal)] {
            if scene.clearance(p) <= 0.0 {
                return Err(bad_value(WHAT, key, format!("= {p:?} lies inside an obstacle")));
            }
        }
        Ok(scene)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TABLE: &str = r#"
start = [-3.0, -4.0]
goal = [3.0, 4.0]
[[obstacle]]
name = "table"
[[obstacle.box]]
center = [0.0, 0.0, 0.72]
size = [1.2, 0.8, 0.04]
yaw_deg = 90.0
"#;

    #[test]
    fn a_scene_file_loads_box_by_box() {
        let s = Scene::parse(TABLE).unwrap();
        assert_eq!(s.obstacles.len(), 1);
        assert_eq!(s.obstacles[0].name, "table");
        let r = s.obstacles[0].footprint()[0];
        assert!(r.contains([0.0, 0.55]) && !r.contains([0.55, 0.0]), "yaw 90 swaps the extents");
    }

    #[test]
    fn bad_scene_files_name_the_field() {
        let key = |text: &str| Scene::parse(text).unwrap_err().key.unwrap_or_default();
        assert_eq!(key(&TABLE.replace("[1.2, 0.8, 0.04]", "[1.2, -0.8, 0.04]")), "obstacle[0].box[0].size");
        assert_eq!(key(&TABLE.replace("0.72", "0.0")), "obstacle[0].box[0].center");
        assert_eq!(key(&TABLE.replace("[-3.0, -4.0]", "[-3.0, -7.0]")), "start");
        assert_eq!(key(&TABLE.replace("[3.0, 4.0]", "[0.1, 0.1]")), "goal");
        let e = Scene::parse(&TABLE.replace("yaw_deg", "yaw")).unwrap_err();
        assert!(e.line.is_some() && e.message.contains("yaw"), "{e}");
        let e = Scene::parse("goal = [1.0, 1.0]\n").unwrap_err();
        assert!(e.message.contains("start"), "{e}");
    }
}
