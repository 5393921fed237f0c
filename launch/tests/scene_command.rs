//! `gmipc scene` writes a readable scene.json and a real PNG; bad input fails on one line.

use std::process::Command;

fn gmipc(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gmipc")).args(args).env("GMIPC_COMPUTE", "cpu").output().unwrap()
}

/// Removed when the test ends, pass or fail.
fn tmp(name: &str) -> shared_types::files::ScratchDir {
    shared_types::files::ScratchDir::new(&format!("gmipc-scene-test-{name}")).unwrap()
}

#[test]
fn writes_scene_json_and_png() {
    let out = tmp("mixed");
    let o = gmipc(&["scene", "--scenario", "mixed", "--seed", "4", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("scene.json")).unwrap()).unwrap();
    assert_eq!(doc["scenario"], "mixed");
    assert_eq!(doc["seed"], 4);
    let obstacles = doc["obstacles"].as_array().unwrap();
    assert_eq!(obstacles.len(), 2);
    for o in obstacles {
        assert!(o["footprint_area_m2"].as_f64().unwrap() > 0.1);
        assert!(!o["boxes"].as_array().unwrap().is_empty());
    }
    let png = std::fs::read(out.join("scene.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // No temporary files are left behind.
    let names: Vec<_> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn same_seed_same_json() {
    let (a, b) = (tmp("a"), tmp("b"));
    for d in [&a, &b] {
        assert!(
            gmipc(&["scene", "--scenario", "sofa", "--seed", "9", "--out", d.to_str().unwrap()])
                .status
                .success()
        );
    }
    assert_eq!(std::fs::read(a.join("scene.json")).unwrap(), std::fs::read(b.join("scene.json")).unwrap());
}

#[test]
fn a_bad_scene_file_is_one_line_naming_the_field() {
    let dir = tmp("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.toml");
    std::fs::write(&file, "start = [0, -4]\ngoal = [0, 4]\n[[obstacle]]\n[[obstacle.box]]\ncenter = [0, 0, 0.5]\nsize = [1, 0, 1]\n").unwrap();
    let o = gmipc(&["scene", "--scene", file.to_str().unwrap(), "--out", dir.join("o").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("obstacle[0].box[0].size"), "{err}");
    assert!(!dir.join("o").exists(), "nothing is written for a bad scene");
}
