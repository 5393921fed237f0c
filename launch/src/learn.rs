//! `gmipc datagen` and `gmipc train`.

use std::io::Write;
use std::path::{Path, PathBuf};

use gmipc_eval::datagen::{
    CALIBRATION_OFFSET, Collector, EVALUATION_BASE, EXPLORATION_STD, STRIDE, VALIDATION_OFFSET, generate,
};
use gmipc_ipc::calibrate::{calibrate, needed_scales};
use gmipc_ipc::dataset::{FORMAT, Manifest, Split, SplitInfo, write_atomic};
use gmipc_ipc::model::{Architecture, Head};
use gmipc_ipc::persist::{self, ModelInfo};
use gmipc_ipc::train::{TrainOptions, train_from};
use gmipc_sim::Scenario;
use shared_types::config::MapSettings;

use crate::Failure;
use crate::scene_cmd::load_config;

/// Hidden width of the slot head's MLP.
const SLOT_HIDDEN: usize = 64;
/// A slot head trained with the keep loss serves a cluster's components from this weight on.
/// Below the keep head's decision boundary (0.5) on purpose: at 0.5, 3 % of the closed-loop
/// steps of mixed had every cluster dropped while an obstacle was in view (docs/RESULTS.md).
const SLOT_SERVE_WEIGHT: f64 = 0.25;

#[derive(clap::Args)]
pub struct DatagenArgs {
    #[arg(long, help = crate::scene_cmd::SCENARIO_HELP)]
    scenario: Scenario,
    /// Training trials; validation and calibration get a fifth as many each (at least 2).
    #[arg(long)]
    trials: usize,
    /// First training scene seed. Validation seeds start at SEED + 1,000,000, calibration seeds
    /// at SEED + 2,000,000; evaluation uses seeds from 9,000,000 on.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Output directory (must not exist unless --force).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Replace an existing output directory.
    #[arg(long)]
    force: bool,
    /// Who drives the data-collection trials: oracle (default) or a GM-IPC model file, to
    /// record the states that model drives into.
    #[arg(long, default_value = "oracle")]
    driver: String,
    /// Exploration noise: standard deviation of each command component (m/s).
    #[arg(long, default_value_t = EXPLORATION_STD)]
    noise: f64,
    /// Also record the floor the camera has seen free in the trial with every step (rays over
    /// the maps from every pose), which `train --slot-seen` reads. On by itself when --driver
    /// is a model that reads it.
    #[arg(long)]
    seen: bool,
}

#[derive(clap::Args)]
pub struct TrainArgs {
    /// Directory written by `gmipc datagen`; repeat to train on several (their splits are
    /// joined).
    #[arg(long, value_name = "DIR", required = true)]
    data: Vec<PathBuf>,
    /// Mixture components K (1 and 2 with `--head attention` give the Ellip-1 and Ellip-2
    /// baselines). With the slot head, K / 2 clusters get two components each.
    #[arg(long)]
    components: usize,
    /// Where components come from: `slots` (anchored to the perceived clusters, free to move
    /// into their hidden part; the GM-IPC default) or `attention` (soft attention over the whole
    /// map, the Ellip baselines and the models of sessions 1-4).
    #[arg(long, default_value = "slots", value_parser = ["slots", "attention"])]
    head: String,
    /// Slot head: weight of the area penalty (sum of the tau-ellipse areas over the footprint
    /// area of V_t).
    #[arg(long, default_value_t = 0.1, value_name = "W")]
    area: f64,
    /// Slot head: weight of the keep/drop cross-entropy of each cluster's components.
    #[arg(long, default_value_t = 1.0, value_name = "W")]
    keep: f64,
    /// Slot head: weight of the tail loss (ln of the scale the worst 5 % of each step's V_t
    /// samples need, hinged at 1: what calibration ranks).
    #[arg(long, default_value_t = 0.0, value_name = "W")]
    tail: f64,
    /// Slot head: weight of the calibrated area (the batch's mean area at the scale its two
    /// hardest steps in ten would need: what calibration will serve every step at).
    #[arg(long, default_value_t = 0.0, value_name = "W")]
    calibrated_area: f64,
    /// Slot head: a V_t sample may only be covered by the components of its own obstacle's
    /// clusters, and samples of an obstacle no cluster touches (perception missed it) are left
    /// out. Needs data written by a datagen that labels each sample with its obstacle.
    #[arg(long)]
    own_obstacles: bool,
    /// With --own-obstacles: each obstacle longer than a chair has its samples split in two
    /// (its two wings, by 2-means), each half allowed one component of every cluster touching
    /// the obstacle, so a cluster's two components cover one wing each.
    #[arg(long, requires = "own_obstacles")]
    split_obstacles: bool,
    /// Slot head: each cluster's slot also reads its shape, how full each ninth of its extent
    /// (in the view frame) is, so the network can tell which corner of an L-sofa is open.
    /// Saved in the model's architecture; older files read as without it.
    #[arg(long)]
    slot_shape: bool,
    /// Slot head: each slot also reads the mean height of its cells in each ninth of its
    /// extent (the map's cells carry the tallest return's height), so the network can tell an
    /// L-sofa's back from its seat and a box round bare floor from furniture. Needs data whose
    /// maps carry heights (this version's datagen); saved in the model's architecture.
    #[arg(long)]
    slot_heights: bool,
    /// Slot head: cells holding only floor (the tallest return under 5.5 cm, as the floor
    /// inside a jittered box) are not clustered, so each slot's centroid, moment and extent
    /// come from what stands on the floor. Needs data whose maps carry heights; saved in the
    /// model's architecture.
    #[arg(long)]
    slot_above_floor: bool,
    /// Slot head: each slot also reads how much of the floor round it (past its far edge and
    /// beside it, a 3 x 3 grid) the camera has seen free in this trial, by rays cast over the
    /// maps from the robot's poses: where a hidden wing is not. Needs data recorded with the
    /// seen floor (this version's gmipc datagen); saved in the model's architecture.
    #[arg(long)]
    slot_seen: bool,
    /// Slot head: hidden width of the MLP every slot goes through (saved in the model's
    /// architecture).
    #[arg(long, default_value_t = SLOT_HIDDEN, value_name = "N")]
    slot_width: usize,
    /// Start from this model file's weights instead of fresh ones (fine-tuning on other data).
    /// Its architecture must be the one the other flags ask for (components, head, slot inputs).
    #[arg(long, value_name = "MODEL.safetensors")]
    init: Option<PathBuf>,
    /// Ablation: drop the NLL term.
    #[arg(long)]
    no_nll: bool,
    /// Ablation: drop the empty-space penalty.
    #[arg(long)]
    no_empty: bool,
    #[arg(long, default_value_t = 12)]
    epochs: usize,
    /// Epochs without a better validation inclusion loss before stopping.
    #[arg(long, default_value_t = 4)]
    patience: usize,
    /// Weight of the NLL term (default 0.05).
    #[arg(long)]
    alpha: Option<f64>,
    /// Weight of the empty-space penalty (default 0.3).
    #[arg(long)]
    beta: Option<f64>,
    /// Smoothing scale s of the soft membership (Mahalanobis units, default 0.5).
    #[arg(long)]
    smoothing: Option<f64>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Calibration: a new step should be valid (>= QUANTILE of its V_t covered) with
    /// probability at least 1 - EPSILON; the covariance scale is chosen on the calibration split.
    #[arg(long, default_value_t = 0.02)]
    calibration_epsilon: f64,
    #[arg(long, default_value_t = 0.95, value_name = "QUANTILE")]
    calibration_quantile: f64,
    /// burn backend: flex (CPU, default), ndarray or wgpu (the last two need the cargo feature
    /// of that name).
    #[arg(long, default_value = "flex")]
    backend: String,
    /// Largest trace of a component's covariance (m^2) the network can output (before
    /// calibration scales it): 2.88 = 1.2 m standard deviation per axis.
    #[arg(long, default_value_t = gmipc_ipc::model::DEFAULT_MAX_TRACE, value_name = "M2")]
    max_trace: f64,
    /// Serve the network's covariances as trained (scale 1).
    #[arg(long)]
    no_calibration: bool,
    /// The config the model will be served with: its `ipc.min_weight` decides which components
    /// the calibration counts, as serving does (default: the built-in config).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Weights file to write (.safetensors); its .json sidecar and .train.csv log go beside it.
    #[arg(long, value_name = "MODEL.safetensors")]
    out: PathBuf,
}

fn fnv1a(text: &str) -> String {
    let h = text
        .bytes()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3));
    format!("{h:016x}")
}

pub fn datagen(args: DatagenArgs) -> Result<(), Failure> {
    if args.trials == 0 {
        return Err(Failure::input("--trials must be at least 1"));
    }
    if args.seed + 3 * VALIDATION_OFFSET > EVALUATION_BASE {
        return Err(Failure::input(format!(
            "--seed {} would reach the evaluation seeds ({EVALUATION_BASE}+)",
            args.seed
        )));
    }
    if args.out.exists() && !args.force {
        return Err(Failure::input(format!("{} exists; pass --force to replace it", args.out.display())));
    }
    let mut config = load_config(&args.config)?;
    if !(args.noise.is_finite() && (0.0..=1.0).contains(&args.noise)) {
        return Err(Failure::input(format!("--noise {} must be in [0, 1] m/s", args.noise)));
    }
    let driver: gmipc_ipc::ProviderKind =
        args.driver.parse().map_err(|e| Failure::input(format!("--driver: {e}")))?;
    if driver == gmipc_ipc::ProviderKind::Em {
        return Err(Failure::input("--driver em: use oracle or a model file"));
    }
    if let gmipc_ipc::ProviderKind::Model(p) = &driver {
        // The data is recorded on the maps the driving model reads.
        if let Some(note) = persist::configure_for(&mut config, p).map_err(Failure::input)? {
            eprintln!("--driver {note}");
        }
    }
    let seen = args.seen
        || matches!(&driver, gmipc_ipc::ProviderKind::Model(p)
            if persist::load_info(p).is_ok_and(|i| i.architecture.slot_seen));
    let collector = Collector { driver, noise: args.noise, seen };
    let held_out = (args.trials / 5).max(2);
    let splits = [
        ("train", args.seed, args.trials),
        ("val", args.seed + VALIDATION_OFFSET, held_out),
        ("calibration", args.seed + CALIBRATION_OFFSET, held_out),
    ];
    // Everything goes into a sibling temporary directory, renamed into place at the end.
    let tmp = args.out.with_file_name(format!(
        ".{}.tmp-{}",
        args.out.file_name().and_then(|n| n.to_str()).unwrap_or("data"),
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp)
        .map_err(|e| Failure::runtime(format!("cannot create {}: {e}", tmp.display())))?;
    let mut infos = std::collections::BTreeMap::new();
    for (name, first, trials) in splits {
        let split =
            generate(args.scenario, first..first + trials as u64, &config, &collector, |done, steps| {
                eprint!("\r{name}: {done}/{trials} trials, {steps} samples   ");
                let _ = std::io::stderr().flush();
            })
            .map_err(|e| {
                let _ = std::fs::remove_dir_all(&tmp);
                Failure::input(format!("--driver: {e}"))
            })?;
        eprintln!();
        let path = tmp.join(format!("{name}.safetensors"));
        write_atomic(&path, &split.to_safetensors())
            .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", path.display())))?;
        infos.insert(
            name.to_owned(),
            SplitInfo {
                seeds: [first, first + trials as u64],
                trials,
                steps: split.steps(),
                truth_points: split.truth_points.len(),
            },
        );
    }
    let manifest = Manifest {
        format: FORMAT.into(),
        scenario: args.scenario.as_str().into(),
        grid_cells: config.grid.cells,
        config_hash: fnv1a(&config.to_toml()),
        splits: infos,
        maps: MapSettings::of(&config.perception),
        controller: format!(
            "MPC-CBF planner on {} ellipses, Gaussian exploration noise sd {} m/s per axis, every {STRIDE}nd step with a visible obstacle",
            args.driver, args.noise
        ),
    };
    let text = serde_json::to_string_pretty(&manifest).map_err(|e| Failure::runtime(e.to_string()))?;
    write_atomic(&tmp.join("manifest.json"), text.as_bytes()).map_err(|e| Failure::runtime(e.to_string()))?;
    if args.out.exists() {
        std::fs::remove_dir_all(&args.out)
            .map_err(|e| Failure::runtime(format!("cannot replace {}: {e}", args.out.display())))?;
    }
    std::fs::rename(&tmp, &args.out)
        .map_err(|e| Failure::runtime(format!("cannot move data into {}: {e}", args.out.display())))?;
    for (name, i) in &manifest.splits {
        println!("{name}: {} trials (seeds {}..{}), {} samples", i.trials, i.seeds[0], i.seeds[1], i.steps);
    }
    println!("wrote {}", args.out.display());
    Ok(())
}

fn load_split(dir: &Path, name: &str) -> Result<Split, Failure> {
    Split::load(&dir.join(format!("{name}.safetensors"))).map_err(Failure::input)
}

/// The flags' own checks, before any data is read; the head they ask for.
fn check_train_args(args: &TrainArgs) -> Result<Head, Failure> {
    if args.components == 0 || args.components > shared_types::limits::K_MAX {
        return Err(Failure::input(format!(
            "--components {} must be 1..={}",
            args.components,
            shared_types::limits::K_MAX
        )));
    }
    if args.epochs == 0 {
        return Err(Failure::input("--epochs must be at least 1"));
    }
    if !(4..=1024).contains(&args.slot_width) {
        return Err(Failure::input(format!("--slot-width {}: must be 4-1024", args.slot_width)));
    }
    let head = if args.head == "slots" { Head::Slots } else { Head::Attention };
    if head == Head::Slots && args.components % 2 != 0 {
        return Err(Failure::input(format!(
            "--components {} with --head slots: must be even (two components per cluster)",
            args.components
        )));
    }
    for (on, flag) in [
        (args.slot_shape, "--slot-shape"),
        (args.slot_heights, "--slot-heights"),
        (args.slot_above_floor, "--slot-above-floor"),
        (args.slot_seen, "--slot-seen"),
        (args.slot_width != SLOT_HIDDEN, "--slot-width"),
    ] {
        if on && head != Head::Slots {
            return Err(Failure::input(format!(
                "{flag} needs --head slots (the attention head has no clusters)"
            )));
        }
    }
    for (flag, v) in [
        ("--alpha", args.alpha),
        ("--beta", args.beta),
        ("--smoothing", args.smoothing),
        ("--area", Some(args.area)),
        ("--keep", Some(args.keep)),
        ("--tail", Some(args.tail)),
        ("--calibrated-area", Some(args.calibrated_area)),
    ] {
        if v.is_some_and(|v| !(v.is_finite() && v >= 0.0)) || (flag == "--smoothing" && v == Some(0.0)) {
            return Err(Failure::input(format!(
                "{flag} {v:?} must be a finite number >= 0 (> 0 for --smoothing)"
            )));
        }
    }
    if !(args.calibration_epsilon > 0.0 && args.calibration_epsilon < 1.0)
        || !(0.0..=1.0).contains(&args.calibration_quantile)
    {
        return Err(Failure::input(format!(
            "--calibration-epsilon {} must be in (0, 1) and --calibration-quantile {} in [0, 1]",
            args.calibration_epsilon, args.calibration_quantile
        )));
    }
    if !(args.max_trace > 0.0 && args.max_trace.is_finite()) {
        return Err(Failure::input(format!(
            "--max-trace must be a positive number of m^2, got {}",
            args.max_trace
        )));
    }
    Ok(head)
}

/// The splits of every --data directory joined (one grid and one kind of map for all): the
/// scenarios they hold, the map settings they were recorded with, train, validation and
/// calibration.
fn load_training_data(dirs: &[PathBuf]) -> Result<(String, MapSettings, Split, Split, Split), Failure> {
    let mut scenarios = Vec::new();
    let mut map: Option<(MapSettings, &PathBuf)> = None;
    let (mut train_split, mut val_split, mut calib_split): (Option<Split>, Option<Split>, Option<Split>) =
        (None, None, None);
    for dir in dirs {
        let manifest: Manifest = std::fs::read(dir.join("manifest.json"))
            .map_err(|e| {
                Failure::input(format!("{}: no manifest.json ({e}); run gmipc datagen first", dir.display()))
            })
            .and_then(|b| {
                serde_json::from_slice(&b)
                    .map_err(|e| Failure::input(format!("{}/manifest.json: {e}", dir.display())))
            })?;
        scenarios.push(manifest.scenario);
        match map {
            Some((m, first)) if m != manifest.maps => {
                return Err(Failure::input(format!(
                    "{} was recorded on maps with {}, {} with {}: train on data of one kind",
                    dir.display(),
                    manifest.maps.describe(),
                    first.display(),
                    m.describe()
                )));
            }
            _ => map = Some((manifest.maps, dir)),
        }
        for (slot, name) in
            [(&mut train_split, "train"), (&mut val_split, "val"), (&mut calib_split, "calibration")]
        {
            let split = load_split(dir, name)?;
            match slot {
                Some(s) if (s.width, s.height) != (split.width, split.height) => {
                    return Err(Failure::input(format!(
                        "{}: grid {} differs from the other data",
                        dir.display(),
                        split.width
                    )));
                }
                Some(s) => s.append(split),
                None => *slot = Some(split),
            }
        }
    }
    scenarios.dedup();
    let missing = || Failure::input("--data is required");
    Ok((
        scenarios.join("+"),
        map.map(|(m, _)| m).unwrap_or_default(),
        train_split.ok_or_else(missing)?,
        val_split.ok_or_else(missing)?,
        calib_split.ok_or_else(missing)?,
    ))
}

/// `info` with the covariance scale chosen on the calibration split, counting the components
/// served from `min_weight` on, and what it counted.
fn calibrated(
    args: &TrainArgs,
    model: &gmipc_ipc::model::GmIpc,
    calib_split: &Split,
    info: ModelInfo,
    min_weight: f64,
    device: &burn::prelude::Device,
) -> Result<ModelInfo, Failure> {
    let tau = shared_types::chi2_2(info.rho);
    let need = needed_scales(model, calib_split, tau, min_weight, device);
    let c = calibrate(&need, args.calibration_quantile, args.calibration_epsilon).map_err(|e| {
        Failure::runtime(format!("calibration failed: {e} (--no-calibration serves the network as trained)"))
    })?;
    println!(
        "calibration on {} steps: covariance scale {:.3} (conformal {:.3}); inclusion {:.4} -> {:.4}, valid steps {:.1} % -> {:.1} %",
        c.samples,
        c.scale,
        c.conformal_scale,
        c.inclusion_before,
        c.inclusion_after,
        100.0 * c.valid_before,
        100.0 * c.valid_after
    );
    // What the scale counted, so a sidecar says which components it was calibrated for.
    let mut calibration = serde_json::to_value(&c).ok();
    if let Some(serde_json::Value::Object(m)) = calibration.as_mut() {
        m.insert("min_weight".into(), min_weight.into());
    }
    Ok(ModelInfo { cov_scale: c.scale, calibration, ..info })
}

pub fn train_cmd(args: TrainArgs) -> Result<(), Failure> {
    // Read first: a bad config or flag fails before any data is read or any training.
    let serving = load_config(&args.config)?;
    let head = check_train_args(&args)?;
    let (scenario, map, train_split, val_split, calib_split) = load_training_data(&args.data)?;
    if args.own_obstacles {
        let unlabelled = [&train_split, &val_split]
            .iter()
            .any(|s| s.truth_obstacle.contains(&gmipc_ipc::dataset::UNKNOWN_OBSTACLE));
        if head != Head::Slots || unlabelled {
            return Err(Failure::input(
                "--own-obstacles needs --head slots and data whose samples carry their obstacle \
                 (truth_obstacle); regenerate it with this version's gmipc datagen"
                    .to_string(),
            ));
        }
    }
    if args.slot_heights || args.slot_above_floor {
        if let Some((name, _)) =
            [("train", &train_split), ("val", &val_split)].into_iter().find(|(_, s)| !s.has_heights())
        {
            return Err(Failure::input(format!(
                "--slot-heights / --slot-above-floor: the {name} data has no heights (recorded before heights, or one of \
                 the --data directories lacks them); regenerate it with this version's gmipc datagen"
            )));
        }
    }
    if args.slot_seen {
        if let Some((name, _)) =
            [("train", &train_split), ("val", &val_split)].into_iter().find(|(_, s)| !s.has_seen())
        {
            return Err(Failure::input(format!(
                "--slot-seen: the {name} data has no seen floor (recorded without `gmipc datagen --seen`, \
                 or one of the --data directories lacks it); regenerate it with --seen"
            )));
        }
    }
    let opts = TrainOptions {
        components: args.components,
        epochs: args.epochs,
        alpha: if args.no_nll { 0.0 } else { args.alpha.unwrap_or(TrainOptions::default().alpha) },
        beta: if args.no_empty { 0.0 } else { args.beta.unwrap_or(TrainOptions::default().beta) },
        seed: args.seed,
        patience: args.patience,
        smoothing: args.smoothing.unwrap_or(TrainOptions::default().smoothing),
        area: if head == Head::Slots { args.area } else { 0.0 },
        keep: if head == Head::Slots { args.keep } else { 0.0 },
        tail: if head == Head::Slots { args.tail } else { 0.0 },
        calibrated_area: if head == Head::Slots { args.calibrated_area } else { 0.0 },
        own_obstacles: args.own_obstacles,
        split_obstacles: args.split_obstacles,
        ..TrainOptions::default()
    };
    let arch = Architecture {
        components: args.components,
        grid: train_split.width,
        fusion: if head == Head::Slots { args.slot_width } else { 256 },
        max_trace: args.max_trace,
        head,
        slot_shape: args.slot_shape,
        slot_heights: args.slot_heights,
        slot_above_floor: args.slot_above_floor,
        slot_seen: args.slot_seen,
    };
    if let Some(init) = &args.init {
        persist::load_info_for(init, &arch).map_err(|e| Failure::input(format!("--init: {e}")))?;
    }
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| Failure::runtime(format!("cannot create {}: {e}", dir.display())))?;
    }
    println!(
        "training K = {} on {} ({} samples, validation {}), alpha {}, beta {}, burn backend {}",
        args.components,
        scenario,
        train_split.steps(),
        val_split.steps(),
        opts.alpha,
        opts.beta,
        args.backend
    );
    println!(
        "{:>5} {:>10} {:>10} {:>10} {:>9} {:>7} {:>9}",
        "epoch", "loss", "train_incl", "val_incl", "lr", "s", "samples/s"
    );
    let mut csv =
        String::from("epoch,train_loss,train_inclusion,val_inclusion,learning_rate,seconds,samples_per_s\n");
    let device = gmipc_ipc::backend_device(&args.backend).map_err(Failure::input)?;
    let (model, logs) =
        train_from(&train_split, &val_split, &opts, &arch, args.init.as_deref(), &device, |l| {
            let [e, loss, incl, val, lr, sec, rate] = epoch_figures(l);
            println!("{e:>5} {loss:>10.4} {incl:>10.4} {val:>10.4} {lr:>9.2e} {sec:>7.1} {rate:>9.1}");
        })
        .map_err(Failure::runtime)?;
    for l in &logs {
        let row: Vec<String> = epoch_figures(l).iter().map(|v| v.to_string()).collect();
        csv.push_str(&(row.join(",") + "\n"));
    }
    let best = logs.iter().map(|l| l.val_inclusion).fold(f64::INFINITY, f64::min);
    let name = args.out.file_stem().and_then(|s| s.to_str()).unwrap_or("model").to_owned();
    let info = ModelInfo {
        format: persist::FORMAT.into(),
        architecture: arch,
        rho: opts.rho,
        smoothing: opts.smoothing,
        name,
        trained_on: format!(
            "{} ({scenario}){}",
            args.data.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", "),
            args.init.as_ref().map(|p| format!(", from {}", p.display())).unwrap_or_default()
        ),
        options: serde_json::to_value(&opts).unwrap_or_default(),
        val_inclusion: Some(best),
        cov_scale: 1.0,
        calibration: None,
        serve_weight: (head == Head::Slots && opts.keep > 0.0).then_some(SLOT_SERVE_WEIGHT),
        maps: map,
    };
    let info = if args.no_calibration {
        info
    } else {
        let min_weight = info.serve_threshold(serving.ipc.min_weight);
        calibrated(&args, &model, &calib_split, info, min_weight, &device)?
    };
    persist::save(&model, &info, &args.out).map_err(Failure::runtime)?;
    let log_path = args.out.with_extension("train.csv");
    write_atomic(&log_path, csv.as_bytes())
        .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", log_path.display())))?;
    println!(
        "best validation inclusion loss {best:.4}; wrote {} and {}",
        args.out.display(),
        log_path.display()
    );
    Ok(())
}

/// One epoch's figures, in the order of the .train.csv columns (the epoch as a number).
fn epoch_figures(l: &gmipc_ipc::train::EpochLog) -> [f64; 7] {
    [
        l.epoch as f64,
        l.train_loss,
        l.train_inclusion,
        l.val_inclusion,
        l.learning_rate,
        l.seconds,
        l.samples_per_s,
    ]
}
