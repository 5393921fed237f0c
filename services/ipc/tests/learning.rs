//! Training drives the inclusion loss down on a few samples; a saved model reloads to the same
//! outputs; corrupt or foreign model files are clear errors.

use burn::prelude::*;
use gmipc_ipc::dataset::Split;
use gmipc_ipc::model::{Architecture, GmIpc};
use gmipc_ipc::persist::{self, ModelInfo};
use gmipc_ipc::train::{TrainOptions, batch, evaluate, train};
use rand::SeedableRng;

const GRID: usize = 32;

/// A few synthetic samples: an obstacle of which the map shows only the front strip (as a
/// camera sees it) while V_t covers the whole footprint, 1.2 m further back; free cells
/// everywhere else. The untrained network covers what it sees, not the hidden part.
fn split(n: usize, shift: f32) -> Split {
    let mut s = Split::new(GRID, GRID);
    let cs = 10.0 / GRID as f32;
    for k in 0..n {
        let cx = -2.0 + k as f32 * 0.8 + shift;
        let mut map = vec![0u8; GRID * GRID];
        let mut free = vec![1u8; GRID * GRID];
        let mut truth = Vec::new();
        for j in 0..GRID {
            for i in 0..GRID {
                let (x, y) = (-5.0 + (i as f32 + 0.5) * cs, -5.0 + (j as f32 + 0.5) * cs);
                let inside = (x - cx).abs() < 0.6 && y > 0.6 && y < 2.2;
                if inside && y < 1.0 {
                    map[j * GRID + i] = 1;
                }
                if inside {
                    truth.push([x, y]);
                }
                if (x - cx).abs() < 0.6 + cs && y > 0.6 - cs && y < 2.2 + cs {
                    free[j * GRID + i] = 0;
                }
            }
        }
        let t = s.push_trial(k as u64, &free);
        s.push_step(t, &map, [cx, -3.0, 0.0, 0.3, cx, 4.0, 1.57], truth);
    }
    s
}

fn opts() -> TrainOptions {
    TrainOptions {
        components: 2,
        // No augmentation: the point is fitting these few samples.
        augment_shift: -1,
        epochs: 40,
        batch: 4,
        patience: 40,
        points: 64,
        free_cells: 64,
        seed: 3,
        ..TrainOptions::default()
    }
}

fn arch() -> Architecture {
    Architecture {
        components: 2,
        grid: GRID,
        fusion: 32,
        max_trace: gmipc_ipc::model::DEFAULT_MAX_TRACE,
        head: Default::default(),
        slot_shape: false,
        slot_heights: false,
        slot_above_floor: false,
        slot_seen: false,
    }
}

fn slot_arch() -> Architecture {
    Architecture { head: gmipc_ipc::model::Head::Slots, ..arch() }
}

#[test]
fn the_slot_head_learns_to_reach_behind_what_it_sees() {
    let data = split(6, 0.0);
    let device = Device::flex();
    device.seed(3);
    let o = TrainOptions { area: 0.05, keep: 0.2, learning_rate: 3e-3, ..opts() };
    let untrained = evaluate(&GmIpc::new(&slot_arch(), &device), &data, &o, &device);
    let (model, _) = train(&data, &data, &o, &slot_arch(), &device, |_| {}).unwrap();
    let trained = evaluate(&model, &data, &o, &device);
    assert!(untrained > 0.1, "the untrained head already covers the hidden part ({untrained})");
    assert!(trained < 0.5 * untrained, "inclusion loss {untrained} -> {trained}");
    // The footprint spans y 0.6..2.2 m, the map only 0.6..1.0: the served weight-averaged mean
    // moved back towards the footprint's middle (1.4 m).
    let out = outputs(&model, &device);
    let (means, weights) = (&out[..3 * 4], &out[3 * 4 + 3 * 6..]);
    let (mut wy, mut w) = (0.0, 0.0);
    for k in 0..2 {
        wy += weights[k] * means[2 * k + 1];
        w += weights[k];
    }
    assert!(wy / w > 1.05, "mean y {} (visible strip centre 0.8)", wy / w);
    // And it saves and reloads to the same outputs.
    let d = dir("slots");
    let path = d.join("m.safetensors");
    persist::save(&model, &ModelInfo { architecture: slot_arch(), ..info() }, &path).unwrap();
    let (back, _) = persist::load(&path, &device).unwrap();
    assert_eq!(outputs(&back, &device), out);
}

#[test]
fn training_with_the_calibrated_area_still_learns_to_cover() {
    let data = split(6, 0.0);
    let device = Device::flex();
    device.seed(3);
    let o = TrainOptions { area: 0.05, keep: 0.2, learning_rate: 3e-3, ..opts() };
    let with = TrainOptions { calibrated_area: 0.5, ..o };
    let untrained = evaluate(&GmIpc::new(&slot_arch(), &device), &data, &with, &device);
    let (model, logs) = train(&data, &data, &with, &slot_arch(), &device, |_| {}).unwrap();
    assert!(logs.iter().all(|l| l.train_loss.is_finite()), "{logs:?}");
    let trained = evaluate(&model, &data, &with, &device);
    assert!(trained < 0.5 * untrained, "inclusion loss {untrained} -> {trained}");
}

#[test]
fn a_tiny_training_run_drives_the_inclusion_loss_down() {
    let data = split(6, 0.0);
    let device = Device::flex();
    device.seed(3);
    let untrained = evaluate(&GmIpc::new(&arch(), &device), &data, &opts(), &device);
    let (model, logs) = train(&data, &data, &opts(), &arch(), &device, |_| {}).unwrap();
    let trained = evaluate(&model, &data, &opts(), &device);
    assert!(logs.len() >= 2);
    assert!(untrained > 0.1, "the untrained network already covers the hidden part ({untrained})");
    assert!(trained < 0.5 * untrained, "inclusion loss {untrained} -> {trained}");
}

fn outputs(model: &GmIpc, device: &Device) -> Vec<f32> {
    let data = split(3, 0.3);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let b = batch(&data, &[0, 1, 2], &opts(), &mut rng, device);
    let m = model.forward(b.maps, b.states);
    [m.means, m.covs]
        .into_iter()
        .flat_map(|t| t.into_data().try_into_vec_as::<f32>().unwrap())
        .chain(m.weights.into_data().try_into_vec_as::<f32>().unwrap())
        .collect()
}

fn info() -> ModelInfo {
    ModelInfo {
        format: persist::FORMAT.into(),
        architecture: arch(),
        rho: 0.95,
        smoothing: 1.0,
        name: "test".into(),
        trained_on: "synthetic".into(),
        options: serde_json::Value::Null,
        val_inclusion: None,
        cov_scale: 1.0,
        calibration: None,
        serve_weight: None,
        maps: Default::default(),
    }
}

/// Removed when the test ends, pass or fail.
fn dir(tag: &str) -> shared_types::files::ScratchDir {
    shared_types::files::ScratchDir::new(&format!("gmipc-model-{tag}")).unwrap()
}

#[test]
fn a_saved_model_reloads_to_identical_outputs() {
    let device = Device::flex();
    device.seed(5);
    let model = GmIpc::new(&arch(), &device);
    let before = outputs(&model, &device);
    let d = dir("roundtrip");
    let path = d.join("m.safetensors");
    persist::save(&model, &info(), &path).unwrap();
    let (loaded, read) = persist::load(&path, &device).unwrap();
    assert_eq!(read, info());
    assert_eq!(outputs(&loaded, &device), before);
}

#[test]
fn attention_models_of_earlier_sessions_load_without_the_head_in_their_tensor_names() {
    use burn::store::{ModuleSnapshot, SafetensorsStore};
    let device = Device::flex();
    device.seed(6);
    let model = GmIpc::new(&arch(), &device);
    let before = outputs(&model, &device);
    // Sessions 1-4 wrote `conv1.weight`, not `Attention.conv1.weight`.
    let mut store = SafetensorsStore::from_bytes(None).skip_enum_variants(true);
    model.save_into(&mut store).unwrap();
    let bytes = store.get_bytes().unwrap();
    let d = dir("plain-names");
    let path = d.join("old.safetensors");
    std::fs::write(&path, &bytes).unwrap();
    persist::save_info(&info(), &path).unwrap();
    let (loaded, _) = persist::load(&path, &device).unwrap();
    assert_eq!(outputs(&loaded, &device), before);
    // A slot head never takes an attention file for its own.
    let slot = ModelInfo { architecture: slot_arch(), ..info() };
    persist::save_info(&slot, &path).unwrap();
    assert!(persist::load(&path, &device).is_err());
}

#[test]
fn corrupt_and_foreign_model_files_are_clear_errors() {
    let device = Device::flex();
    let model = GmIpc::new(&arch(), &device);
    let d = dir("corrupt");
    let path = d.join("m.safetensors");
    persist::save(&model, &info(), &path).unwrap();
    let bytes = std::fs::read(&path).unwrap();

    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let e = persist::load(&path, &device).unwrap_err();
    assert!(e.contains("m.safetensors"), "{e}");

    // A safetensors file of something else (a dataset split).
    std::fs::write(&path, split(1, 0.0).to_safetensors()).unwrap();
    assert!(persist::load(&path, &device).unwrap_err().contains("not a GM-IPC model"));

    // Weights of another architecture under a sidecar that claims this one.
    let other = GmIpc::new(&Architecture { components: 3, ..arch() }, &device);
    persist::save(&other, &info(), &path).unwrap();
    assert!(persist::load(&path, &device).is_err());

    std::fs::write(persist::sidecar_path(&path), b"{ nope").unwrap();
    assert!(persist::load(&path, &device).unwrap_err().contains("sidecar"));
    std::fs::remove_file(persist::sidecar_path(&path)).unwrap();
    assert!(persist::load(&path, &device).unwrap_err().contains("sidecar"));
}

#[test]
fn no_covariance_exceeds_the_architectures_trace_cap() {
    let device = Device::flex();
    device.seed(5);
    let data = split(3, 0.3);
    for cap in [0.05, 0.72] {
        let model = GmIpc::new(&Architecture { max_trace: cap, ..arch() }, &device);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let b = batch(&data, &[0, 1, 2], &opts(), &mut rng, &device);
        let covs = model.forward(b.maps, b.states).covs.into_data().try_into_vec_as::<f64>().unwrap();
        let traces: Vec<f64> = covs.chunks(3).map(|c| c[0] + c[2]).collect();
        assert!(traces.iter().all(|&t| t > 0.0 && t <= cap * (1.0 + 1e-5)), "cap {cap}: {traces:?}");
    }
}

#[test]
fn a_sidecar_without_max_trace_reads_as_the_default_cap() {
    let d = dir("old-sidecar");
    let path = d.join("m.safetensors");
    let device = Device::flex();
    persist::save(&GmIpc::new(&arch(), &device), &info(), &path).unwrap();
    let side = persist::sidecar_path(&path);
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&side).unwrap()).unwrap();
    v["architecture"].as_object_mut().unwrap().remove("max_trace");
    std::fs::write(&side, serde_json::to_vec(&v).unwrap()).unwrap();
    let (_, info) = persist::load(&path, &device).unwrap();
    assert_eq!(info.architecture.max_trace, gmipc_ipc::model::DEFAULT_MAX_TRACE);
}

/// `split(n, 0)` with each step's V_t labelled obstacle 0, plus `extra` samples of a second
/// obstacle (1) far from every perceived cell: one the camera saw but perception missed.
fn labelled(n: usize, extra: &[[f32; 2]]) -> Split {
    let plain = split(n, 0.0);
    let mut s = Split::new(GRID, GRID);
    let mut map = vec![0u8; GRID * GRID];
    let mut free = vec![0u8; GRID * GRID];
    for k in 0..n {
        plain.map(k, &mut map);
        plain.free_of(k, &mut free);
        let t = s.push_trial(k as u64, &free);
        let own = plain.truth(k).iter().map(|p| (*p, 0u8));
        s.push_labelled_step(t, &map, plain.states[k], own.chain(extra.iter().map(|p| (*p, 1u8))));
    }
    s
}

#[test]
fn with_own_obstacles_an_obstacle_no_cluster_touches_leaves_the_inclusion_loss_alone() {
    use gmipc_ipc::train::losses;
    let device = Device::flex();
    device.seed(5);
    let model = GmIpc::new(&slot_arch(), &device);
    // Few enough samples that every one is drawn, so the batches hold the same points.
    let o = TrainOptions { points: 4096, ..opts() };
    let own = TrainOptions { own_obstacles: true, ..o.clone() };
    let missed: Vec<[f32; 2]> = (0..40).map(|i| [3.5 + 0.02 * i as f32, -4.0]).collect();
    let incl = |data: &Split, opts: &TrainOptions| {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let b = batch(data, &[0, 1, 2], opts, &mut rng, &device);
        losses(&model, &b, opts).1.into_data().try_into_vec_as::<f64>().unwrap()[0]
    };
    let alone = incl(&labelled(3, &[]), &o);
    // Without the option the missed obstacle counts, and nothing near it covers it.
    assert!(incl(&labelled(3, &missed), &o) > alone + 0.1);
    // With it, the missed obstacle is a perception miss left out of training.
    let with = incl(&labelled(3, &missed), &own);
    assert!((with - alone).abs() < 1e-4, "{with} vs {alone}");
    assert!((incl(&labelled(3, &[]), &own) - alone).abs() < 1e-4);
}

#[test]
fn a_model_is_served_only_on_the_maps_it_was_trained_on() {
    use gmipc_ipc::{Provider, ProviderKind};
    use shared_types::config::{Config, MapSettings, MapSource};
    let device = Device::flex();
    let d = dir("map-source");
    let path = d.join("m.safetensors");
    let maps = MapSettings { map: MapSource::Surfaces, memory_frames: 5, confirmed_frames: 100_000 };
    persist::save(&GmIpc::new(&arch(), &device), &ModelInfo { maps, ..info() }, &path).unwrap();
    let kind = ProviderKind::Model(path.clone());
    // On the default maps the provider refuses, naming both settings and the file.
    let mut config = Config::default();
    let e = Provider::new(kind.clone(), &config).err().expect("default maps are refused");
    assert!(e.contains("surfaces") && e.contains("boxes") && e.contains("m.safetensors"), "{e}");
    // configure_for makes the config's map settings the model's, and says so once.
    let note = persist::configure_for(&mut config, &path).unwrap().expect("the settings changed");
    assert!(note.contains("confirmed_frames = 100000"), "{note}");
    assert_eq!(MapSettings::of(&config.perception), maps);
    assert!(persist::configure_for(&mut config, &path).unwrap().is_none());
    assert!(Provider::new(kind, &config).is_ok());
    // Sidecars of earlier sessions have no map settings: the defaults.
    let mut old = serde_json::to_value(info()).unwrap();
    old.as_object_mut().unwrap().remove("maps");
    std::fs::write(persist::sidecar_path(&path), old.to_string()).unwrap();
    assert_eq!(persist::load_info(&path).unwrap().maps, MapSettings::default());
}

#[test]
fn calibration_scores_every_step_whose_map_has_cells_whatever_their_heights() {
    // The same steps with every occupied cell a seat's height code instead of 1: none of them is
    // "nothing perceived" (sessions 18-19 dropped such steps from the quantile).
    let plain = split(4, 0.0);
    let mut tall = Split::new(GRID, GRID);
    let mut map = vec![0u8; GRID * GRID];
    for n in 0..plain.steps() {
        plain.map(n, &mut map);
        map.iter_mut().filter(|c| **c != 0).for_each(|c| *c = shared_types::heights::height_code(0.45));
        let t = tall.push_trial(n as u64, &vec![1u8; GRID * GRID]);
        tall.push_step(t, &map, [0.0, -3.0, 0.0, 0.3, 0.0, 4.0, 1.57], plain.truth(n).to_vec());
    }
    assert!(tall.has_heights());
    let device = Device::flex();
    let model = GmIpc::new(&slot_arch(), &device);
    for s in [&plain, &tall] {
        let need = gmipc_ipc::calibrate::needed_scales(&model, s, 5.99, 0.0, &device);
        assert_eq!(need.len(), 4);
        assert!(need.iter().all(|row| !row.is_empty()), "a step with map cells was left unscored");
    }
}

#[test]
fn training_can_start_from_a_model_file_of_the_same_architecture() {
    let data = split(6, 0.0);
    let device = Device::flex();
    device.seed(3);
    let short = TrainOptions { epochs: 3, ..opts() };
    let (first, _) = train(&data, &data, &short, &arch(), &device, |_| {}).unwrap();
    let d = dir("init");
    let path = d.join("first.safetensors");
    persist::save(&first, &ModelInfo { architecture: arch(), ..info() }, &path).unwrap();
    let after_first = evaluate(&first, &data, &short, &device);
    // One more epoch from the saved weights ends near where the first run left off; one epoch
    // from fresh weights does not get there.
    let one = TrainOptions { epochs: 1, ..opts() };
    let (resumed, _) =
        gmipc_ipc::train::train_from(&data, &data, &one, &arch(), Some(&path), &device, |_| {}).unwrap();
    let (fresh, _) = train(&data, &data, &one, &arch(), &device, |_| {}).unwrap();
    let (r, f) = (evaluate(&resumed, &data, &one, &device), evaluate(&fresh, &data, &one, &device));
    assert!(r < 1.2 * after_first && r < f, "resumed {r}, fresh {f}, after the first run {after_first}");
    // Another architecture is refused, naming the file.
    let e = gmipc_ipc::train::train_from(&data, &data, &one, &slot_arch(), Some(&path), &device, |_| {})
        .err()
        .unwrap();
    assert!(e.contains("first.safetensors") && e.contains("architecture"), "{e}");
}
