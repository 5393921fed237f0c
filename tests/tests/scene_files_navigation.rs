//! The shipped mixed model drives through the scene files of launch/scenes, whose furniture
//! shapes no scenario has (a U-shaped sectional, a desk with a return whose tops the camera
//! cannot see, three obstacles where scenarios have two, a bench on legs between two ottomans,
//! a tall bookshelf beside an armchair, a T-shaped table with two stools, a zig-zag modular
//! sofa, a 5 m bookshelf along the way, two such shelves 2 m apart and 1.3 m apart, which it
//! goes round, a kitchen island with three stools, a grand piano turned 35 degrees with its
//! bench, a dining table with three chairs beside a sideboard): it reaches the goal without touching any footprint, and its run writes the step
//! pictures. Lockstep runs are deterministic.

use std::path::Path;
use std::process::Command;

mod common;
use common::gmipc;

#[test]
fn the_shipped_mixed_model_reaches_the_goal_in_unseen_furniture() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let model = root.join("models/gm-ipc-mixed.safetensors");
    let scenes = [
        "u-sectional",
        "desk-return",
        "sofa-and-table",
        "bench-ottomans",
        "shelf-armchair",
        "t-table",
        "zigzag-sofa",
        "shelf-along",
        "shelf-corridor-wide",
        "shelf-corridor",
        "kitchen-island",
        "grand-piano",
        "dining-set",
    ];
    for scene in scenes {
        // Removed when it goes out of scope, pass or fail.
        let out = shared_types::files::ScratchDir::new(&format!("gmipc-scene-nav-{scene}")).unwrap();
        let file = root.join(format!("launch/scenes/{scene}.toml"));
        let o = Command::new(gmipc())
            .args(["run", "--scene", file.to_str().unwrap(), "--ipc", model.to_str().unwrap()])
            .args(["--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{scene}: {}", String::from_utf8_lossy(&o.stderr));
        let summary: gmipc_eval::report::RunSummary =
            gmipc_eval::report::read(&out.join("summary.json")).unwrap();
        assert_eq!(summary.status, gmipc_sim::record::Outcome::Reached, "{scene}: {summary:?}");
        assert!(!summary.collided, "{scene}: {summary:?}");
        let png = std::fs::read(out.join("snapshots.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{scene}");
    }
}
