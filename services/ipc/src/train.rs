//! Training (paper Sec. IV-A): Adam, batch 16, learning rate 1e-3 with cosine decay, early
//! stopping on the validation inclusion loss; flags for the ablations.

use std::time::Instant;

use burn::lr_scheduler::cosine::CosineAnnealingLrSchedulerConfig;
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::dataset::Split;
use crate::losses::{MixtureTensors, calibrated_area, empty, inclusion_by, nll, step_needs, tail};
use crate::model::{Architecture, GmIpc, STATE_FEATURES, state_features};

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainOptions {
    pub components: usize,
    pub epochs: usize,
    pub batch: usize,
    pub learning_rate: f64,
    /// Epochs without a better validation inclusion loss before stopping.
    pub patience: usize,
    /// Weights of the NLL and the empty-space penalty; 0 turns a term off (the ablations).
    pub alpha: f64,
    pub beta: f64,
    /// Soft-membership smoothing scale s (Mahalanobis units) and the focal exponent of phi.
    pub smoothing: f64,
    pub focal_gamma: f64,
    pub rho: f64,
    /// V_t samples and free cells drawn per training sample.
    pub points: usize,
    pub free_cells: usize,
    pub seed: u64,
    /// Random symmetries of the square arena (rotations by 90 degrees, reflections) and
    /// whole-cell shifts of up to this many cells, applied alike to map, state, V_t and free
    /// cells of each training sample; 0 cells and no symmetry when negative.
    pub augment_shift: i32,
    /// Slot heads only: weight of the union-area penalty (sum of the components' tau-ellipse
    /// areas over the footprint area of V_t) and of the keep/drop cross-entropy of each slot's
    /// weights (a slot is kept when V_t lies within `KEEP_MARGIN` of its cluster).
    #[serde(default)]
    pub area: f64,
    #[serde(default)]
    pub keep: f64,
    /// Slot heads only: weight of the tail loss (losses::tail) on the top `TAIL_FRACTION` of
    /// each step's V_t samples.
    #[serde(default)]
    pub tail: f64,
    /// Slot heads only: weight of the calibrated area (losses::calibrated_area): the batch's
    /// mean area at the scale its hardest `CALIBRATED_TOP` of steps would need.
    #[serde(default)]
    pub calibrated_area: f64,
    /// Slot heads only: each V_t sample may only be covered by the components of the clusters
    /// of its own obstacle (perceived cells within `KEEP_MARGIN`), and samples of an obstacle
    /// no cluster touches (a perception miss) are left out, so one cluster is never taught to
    /// stretch over another obstacle. Needs data with obstacle labels (`truth_obstacle`).
    #[serde(default)]
    pub own_obstacles: bool,
    /// With `own_obstacles`: each large obstacle's samples are split in two (crate::assign),
    /// each half allowed one component of each slot touching the obstacle, so a slot's two
    /// components learn to cover the two wings of an L instead of one covering both.
    #[serde(default)]
    pub split_obstacles: bool,
}

/// The tail loss looks at this fraction of each step's samples: a step is valid with 95 % of
/// V_t covered.
pub const TAIL_FRACTION: f64 = 0.05;
/// The calibrated area takes the batch's scale as the mean need of this fraction of its
/// steps (at least one): the two hardest of a batch of 16. A batch is too small for the
/// served quantile itself (epsilon 0.02 would be its hardest step alone, and noisy).
pub const CALIBRATED_TOP: f64 = 0.1;

pub use crate::assign::KEEP_MARGIN;
/// Footprint area of one V_t sample (m^2): the default lattice spacing squared.
const SAMPLE_AREA: f32 = 0.025 * 0.025;

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            components: 5,
            epochs: 12,
            batch: 16,
            learning_rate: 1e-3,
            patience: 3,
            alpha: 0.05,
            // Chosen by closed-loop inclusion and area on mixed (docs/RESULTS.md): beta 1 needed
            // a larger calibration scale, beta 0.1 grew ellipses over the arena.
            beta: 0.3,
            smoothing: 0.5,
            focal_gamma: 2.0,
            rho: 0.95,
            points: 192,
            free_cells: 192,
            seed: 0,
            augment_shift: 16,
            area: 0.0,
            keep: 0.0,
            tail: 0.0,
            calibrated_area: 0.0,
            own_obstacles: false,
            split_obstacles: false,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpochLog {
    pub epoch: usize,
    pub train_loss: f64,
    pub train_inclusion: f64,
    pub val_inclusion: f64,
    pub learning_rate: f64,
    pub seconds: f64,
    pub samples_per_s: f64,
}

/// One batch's tensors.
pub struct Batch {
    pub maps: Tensor<4>,
    pub states: Tensor<2>,
    pub points: Tensor<3>,
    pub point_mask: Tensor<2>,
    pub free: Tensor<3>,
    pub free_mask: Tensor<2>,
    /// Footprint area of each sample's V_t (m^2): [B].
    pub footprint: Tensor<1>,
    /// V_t as drawn (the first `points` of each sample), for the keep labels, and the obstacle
    /// of each drawn sample.
    drawn: Vec<Vec<[f32; 2]>>,
    drawn_obstacle: Vec<Vec<u8>>,
}

/// One of the 8 symmetries of the square (rotation by `rot` quarter turns after an optional
/// reflection in x) followed by a shift in metres. Training augments with it; the route_dump
/// example serves a model under it (test-time symmetry).
#[derive(Clone, Copy)]
pub struct Transform {
    flip: bool,
    rot: u8,
    shift: [f32; 2],
}

impl Transform {
    const IDENTITY: Transform = Transform { flip: false, rot: 0, shift: [0.0, 0.0] };

    /// Symmetry `t` of the 8 (t % 4 quarter turns, after a reflection when t >= 4), no shift.
    pub fn symmetry(t: u8) -> Self {
        Transform { flip: t >= 4, rot: t % 4, shift: [0.0, 0.0] }
    }

    pub fn vector(&self, v: [f32; 2]) -> [f32; 2] {
        let [mut x, y] = v;
        if self.flip {
            x = -x;
        }
        match self.rot % 4 {
            0 => [x, y],
            1 => [-y, x],
            2 => [-x, -y],
            _ => [y, -x],
        }
    }

    pub fn point(&self, p: [f32; 2]) -> [f32; 2] {
        let q = self.vector(p);
        [q[0] + self.shift[0], q[1] + self.shift[1]]
    }

    pub fn heading(&self, h: f32) -> f32 {
        let v = self.vector([h.cos(), h.sin()]);
        v[1].atan2(v[0])
    }
}

const HALF: f32 = shared_types::ARENA_HALF as f32;

/// Cell index of a world point on the G x G grid over the arena, if inside.
pub fn cell_index(p: [f32; 2], g: usize) -> Option<usize> {
    let cs = 2.0 * HALF / g as f32;
    let (i, j) = (((p[0] + HALF) / cs).floor(), ((p[1] + HALF) / cs).floor());
    (i >= 0.0 && j >= 0.0 && (i as usize) < g && (j as usize) < g).then(|| j as usize * g + i as usize)
}

/// Tensors of the steps `idx` of `split`: V_t and free cells subsampled (with `rng`) to the
/// option's counts, padded and masked; with `augment`, each sample under a random symmetry
/// and shift.
pub fn batch(
    split: &Split,
    idx: &[usize],
    opts: &TrainOptions,
    rng: &mut impl Rng,
    device: &Device,
) -> Batch {
    batch_with(split, idx, opts, rng, device, false)
}

pub fn batch_with(
    split: &Split,
    idx: &[usize],
    opts: &TrainOptions,
    rng: &mut impl Rng,
    device: &Device,
    augment: bool,
) -> Batch {
    let (b, g) = (idx.len(), split.width);
    let cells = split.cells();
    let (np, nf) = (opts.points, opts.free_cells);
    let mut maps = vec![0f32; b * cells];
    let mut states = Vec::with_capacity(b * STATE_FEATURES);
    let (mut pts, mut pmask) = (vec![0f32; b * np * 2], vec![0f32; b * np]);
    let (mut free, mut fmask) = (vec![0f32; b * nf * 2], vec![0f32; b * nf]);
    let mut map = vec![0u8; cells];
    let mut footprint = Vec::with_capacity(b);
    let mut drawn = Vec::with_capacity(b);
    let mut drawn_obstacle = Vec::with_capacity(b);
    let mut free_map = vec![0u8; cells];
    let mut seen = vec![0u8; cells];
    let cs = 2.0 * HALF / g as f32;
    for (j, &n) in idx.iter().enumerate() {
        let tf = if augment && opts.augment_shift >= 0 {
            let s = opts.augment_shift;
            let shift = [rng.random_range(-s..=s) as f32 * cs, rng.random_range(-s..=s) as f32 * cs];
            Transform { flip: rng.random(), rot: rng.random_range(0..4), shift }
        } else {
            Transform::IDENTITY
        };
        split.map(n, &mut map);
        let out = &mut maps[j * cells..(j + 1) * cells];
        // The cell's byte (its height code) as is: the attention head reads only > 0.5.
        for (c, &v) in map.iter().enumerate().filter(|(_, v)| **v != 0) {
            let centre = [-HALF + ((c % g) as f32 + 0.5) * cs, -HALF + ((c / g) as f32 + 0.5) * cs];
            if let Some(d) = cell_index(tf.point(centre), g) {
                out[d] = f32::from(v);
            }
        }
        // The floor seen free as -1 (slot_net reads it; the attention head reads only > 0.5).
        if split.has_seen() {
            split.seen_of(n, &mut seen);
            for (c, _) in seen.iter().enumerate().filter(|(c, s)| **s != 0 && map[*c] == 0) {
                let centre = [-HALF + ((c % g) as f32 + 0.5) * cs, -HALF + ((c / g) as f32 + 0.5) * cs];
                if let Some(d) = cell_index(tf.point(centre), g) {
                    out[d] = -1.0;
                }
            }
        }
        let st = &split.states[n];
        let (p, v, goal) = (tf.point([st[0], st[1]]), tf.vector([st[2], st[3]]), tf.point([st[4], st[5]]));
        states.extend(state_features(&[p[0], p[1], v[0], v[1], goal[0], goal[1], tf.heading(st[6])]));
        let truth = split.truth(n);
        footprint.push(truth.len() as f32 * SAMPLE_AREA);
        let labels = split.truth_obstacles(n);
        let (mut mine, mut theirs) = (Vec::with_capacity(np), Vec::with_capacity(np));
        for k in 0..np.min(truth.len()) {
            let i = if truth.len() <= np { k } else { rng.random_range(0..truth.len()) };
            let p = tf.point(truth[i]);
            pts[(j * np + k) * 2..(j * np + k) * 2 + 2].copy_from_slice(&p);
            pmask[j * np + k] = 1.0;
            mine.push(p);
            theirs.push(labels[i]);
        }
        drawn.push(mine);
        drawn_obstacle.push(theirs);
        // Half hard negatives (free cells within 1.5 m of the obstacle points), half from the
        // whole arena, so no component can park in free space far from the obstacles.
        split.free_of(n, &mut free_map);
        let (lo, hi) = truth.iter().fold(([f32::MAX; 2], [f32::MIN; 2]), |(lo, hi), p| {
            ([lo[0].min(p[0]), lo[1].min(p[1])], [hi[0].max(p[0]), hi[1].max(p[1])])
        });
        let centre = |c: usize| [-HALF + ((c % g) as f32 + 0.5) * cs, -HALF + ((c / g) as f32 + 0.5) * cs];
        let all_free: Vec<usize> = (0..cells).filter(|&c| free_map[c] == 1).collect();
        let close: Vec<usize> = all_free
            .iter()
            .copied()
            .filter(|&c| {
                let p = centre(c);
                p[0] >= lo[0] - 1.5 && p[0] <= hi[0] + 1.5 && p[1] >= lo[1] - 1.5 && p[1] <= hi[1] + 1.5
            })
            .collect();
        let mut near: Vec<[f32; 2]> = Vec::with_capacity(nf);
        for (pool, want) in [(&close, nf / 2), (&all_free, nf - nf / 2)] {
            for k in 0..want.min(pool.len()) {
                let c = if pool.len() <= want { pool[k] } else { pool[rng.random_range(0..pool.len())] };
                near.push(tf.point(centre(c)));
            }
        }
        for (k, p) in near.iter().enumerate() {
            free[(j * nf + k) * 2..(j * nf + k) * 2 + 2].copy_from_slice(p);
            fmask[j * nf + k] = 1.0;
        }
    }
    let t = |v: Vec<f32>, s: Vec<usize>| TensorData::new(v, s);
    Batch {
        maps: Tensor::from_data(t(maps, vec![b, 1, g, g]), device),
        states: Tensor::from_data(t(states, vec![b, STATE_FEATURES]), device),
        points: Tensor::from_data(t(pts, vec![b, np, 2]), device),
        point_mask: Tensor::from_data(t(pmask, vec![b, np]), device),
        free: Tensor::from_data(t(free, vec![b, nf, 2]), device),
        free_mask: Tensor::from_data(t(fmask, vec![b, nf]), device),
        footprint: Tensor::from_data(t(footprint, vec![b]), device),
        drawn,
        drawn_obstacle,
    }
}

/// (total, inclusion) losses of a batch, each averaged over the batch.
pub fn losses(model: &GmIpc, b: &Batch, opts: &TrainOptions) -> (Tensor<1>, Tensor<1>) {
    let tau = -2.0 * (-opts.rho).ln_1p();
    let (m, slots) = match model {
        GmIpc::Slots(net) => {
            let (m, inputs) = net.forward(b.maps.clone(), b.states.clone());
            (m, Some(inputs))
        }
        other => (other.forward(b.maps.clone(), b.states.clone()), None),
    };
    let owners = match &slots {
        Some(inputs) if opts.own_obstacles => {
            Some(assignment(inputs, b, m.weights.dims()[1], opts.split_obstacles))
        }
        _ => None,
    };
    let (allowed, point_mask) = match owners {
        Some((a, mask)) => (Some(a), mask),
        None => (None, b.point_mask.clone()),
    };
    let incl =
        inclusion_by(&m, b.points.clone(), point_mask.clone(), allowed.clone(), tau, opts.smoothing).mean();
    let mut total = incl.clone();
    if let Some(inputs) = &slots {
        if opts.area > 0.0 {
            total =
                total + union_area_bound(&m, &inputs.component_mask, &b.footprint, tau).mean() * opts.area;
        }
        if opts.keep > 0.0 {
            total = total + keep_loss(&m, inputs, b).mean() * opts.keep;
        }
        if opts.tail > 0.0 || opts.calibrated_area > 0.0 {
            let present = allowed.clone().unwrap_or_else(|| inputs.component_mask.clone().unsqueeze_dim(1));
            let needs = step_needs(&m, b.points.clone(), point_mask.clone(), present, tau, TAIL_FRACTION);
            if opts.tail > 0.0 {
                total = total + tail(needs.clone()).mean() * opts.tail;
            }
            if opts.calibrated_area > 0.0 {
                let area = union_area_bound(&m, &inputs.component_mask, &b.footprint, tau);
                let top = (CALIBRATED_TOP * needs.dims()[0] as f64).ceil() as usize;
                total = total + calibrated_area(area, needs, top) * opts.calibrated_area;
            }
        }
    }
    if opts.alpha > 0.0 {
        total = total + nll(&m, b.points.clone(), b.point_mask.clone()).mean() * opts.alpha;
    }
    if opts.beta > 0.0 {
        total = total
            + empty(&m, b.free.clone(), b.free_mask.clone(), tau, opts.smoothing, opts.focal_gamma).mean()
                * opts.beta;
    }
    (total, incl)
}

/// Which components may cover each drawn sample ([B, P, K], 1 = allowed) and the point mask
/// with the samples of untouched obstacles left out: see `TrainOptions::own_obstacles` and
/// `crate::assign::allowed`.
fn assignment(
    inputs: &crate::slot_net::SlotInputs,
    b: &Batch,
    k: usize,
    split: bool,
) -> (Tensor<3>, Tensor<2>) {
    let device = b.points.device();
    let [n, p] = b.point_mask.dims();
    let mut mask: Vec<f32> =
        b.point_mask.clone().into_data().convert::<f32>().try_into_vec::<f32>().unwrap_or_default();
    mask.resize(n * p, 0.0);
    let drawn = crate::assign::Drawn { points: &b.drawn, labels: &b.drawn_obstacle };
    let allowed = crate::assign::allowed(&inputs.slots, &drawn, &mut mask, p, k, split);
    (
        Tensor::from_data(TensorData::new(allowed, [n, p, k]), &device),
        Tensor::from_data(TensorData::new(mask, [n, p]), &device),
    )
}

/// Sum of the served components' tau-ellipse areas (pi tau sqrt(det Sigma)), an upper bound
/// of their union, over the footprint area of V_t: [B].
fn union_area_bound(m: &MixtureTensors, mask: &Tensor<2>, footprint: &Tensor<1>, tau: f64) -> Tensor<1> {
    let [b, k, _] = m.covs.dims();
    let c = |i: usize| m.covs.clone().slice([0..b, 0..k, i..i + 1]).reshape([b, k]);
    let det = (c(0) * c(2) - c(1).powi_scalar(2)).clamp_min(1e-12);
    let area = det.sqrt() * (std::f64::consts::PI * tau) * mask.clone();
    area.sum_dim(1).reshape([b]) / footprint.clone().clamp_min(0.05)
}

/// Cross-entropy of each occupied slot's component weights against whether the slot is a real
/// obstacle (V_t near its cluster): [B].
fn keep_loss(m: &MixtureTensors, inputs: &crate::slot_net::SlotInputs, b: &Batch) -> Tensor<1> {
    let [n, k] = m.weights.dims();
    let mut labels = vec![0f32; n * k];
    for (j, slots) in inputs.slots.iter().enumerate() {
        for (s, slot) in slots.iter().enumerate() {
            let real = b.drawn[j].iter().any(|p| slot.near([p[0] as f64, p[1] as f64], KEEP_MARGIN));
            for c in 0..crate::slot_net::PER_SLOT {
                labels[j * k + s * crate::slot_net::PER_SLOT + c] = f32::from(u8::from(real));
            }
        }
    }
    let y = Tensor::<2>::from_data(TensorData::new(labels, [n, k]), &m.weights.device());
    let w = m.weights.clone().clamp(1e-6, 1.0 - 1e-6);
    let ce = (y.clone() * w.clone().log() + (y.neg() + 1.0) * (w.neg() + 1.0).log()).neg();
    let mask = inputs.component_mask.clone();
    ((ce * mask.clone()).sum_dim(1) / mask.sum_dim(1).clamp_min(1.0)).reshape([n])
}

fn value(t: Tensor<1>) -> f64 {
    t.into_data().try_into_vec_as::<f64>().map(|v| v[0]).unwrap_or(f64::NAN)
}

/// Mean inclusion loss over a split (no gradients).
pub fn evaluate(model: &GmIpc, split: &Split, opts: &TrainOptions, device: &Device) -> f64 {
    evaluate_both(model, split, opts, device).1
}

/// Mean (total, inclusion) losses over a split (no gradients).
pub fn evaluate_both(model: &GmIpc, split: &Split, opts: &TrainOptions, device: &Device) -> (f64, f64) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed ^ 0xE7A1);
    let idx: Vec<usize> = (0..split.steps()).collect();
    let (mut total, mut sum, mut n) = (0.0, 0.0, 0usize);
    for chunk in idx.chunks(64) {
        let b = batch(split, chunk, opts, &mut rng, device);
        let (t, i) = losses(model, &b, opts);
        total += value(t) * chunk.len() as f64;
        sum += value(i) * chunk.len() as f64;
        n += chunk.len();
    }
    (total / n.max(1) as f64, sum / n.max(1) as f64)
}

/// Trains a model; `progress` sees each epoch's log. Returns the best model by validation
/// inclusion loss and every epoch's log.
pub fn train(
    train: &Split,
    val: &Split,
    opts: &TrainOptions,
    arch: &Architecture,
    device: &Device,
    progress: impl FnMut(&EpochLog),
) -> Result<(GmIpc, Vec<EpochLog>), String> {
    train_from(train, val, opts, arch, None, device, progress)
}

/// `train`, starting from the weights of the model file `init` (of the same architecture)
/// instead of fresh ones: a shipped model fine-tuned on other data.
pub fn train_from(
    train: &Split,
    val: &Split,
    opts: &TrainOptions,
    arch: &Architecture,
    init: Option<&std::path::Path>,
    device: &Device,
    mut progress: impl FnMut(&EpochLog),
) -> Result<(GmIpc, Vec<EpochLog>), String> {
    if train.steps() == 0 || val.steps() == 0 {
        return Err(format!(
            "need training and validation samples (have {} and {})",
            train.steps(),
            val.steps()
        ));
    }
    if train.width != arch.grid || train.height != arch.grid {
        return Err(format!(
            "the data's grid is {} x {}, the model's {}",
            train.width, train.height, arch.grid
        ));
    }
    let ad = device.clone().autodiff();
    ad.seed(opts.seed);
    let mut model = match init {
        Some(path) => {
            crate::persist::load_info_for(path, arch)?;
            crate::persist::load(path, &ad)?.0
        }
        None => GmIpc::new(arch, &ad),
    };
    let mut optim = AdamConfig::new().init();
    let per_epoch = train.steps().div_ceil(opts.batch);
    let mut sched =
        CosineAnnealingLrSchedulerConfig::new(opts.learning_rate, (per_epoch * opts.epochs).max(1))
            .with_min_lr(opts.learning_rate * 0.01)
            .init()?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed);
    let mut logs = Vec::new();
    let mut best: Option<(f64, GmIpc)> = None;
    let mut stale = 0;
    for epoch in 1..=opts.epochs {
        let start = Instant::now();
        let mut order: Vec<usize> = (0..train.steps()).collect();
        order.shuffle(&mut rng);
        let (mut loss_sum, mut incl_sum, mut lr) = (0.0, 0.0, opts.learning_rate);
        for chunk in order.chunks(opts.batch) {
            let b = batch_with(train, chunk, opts, &mut rng, &ad, true);
            let (total, incl) = losses(&model, &b, opts);
            let (t, i) = (value(total.clone().inner()), value(incl.inner()));
            if !t.is_finite() {
                return Err(format!("the training loss became {t} in epoch {epoch}"));
            }
            loss_sum += t;
            incl_sum += i;
            let grads = GradientsParams::from_grads(total.backward(), &model);
            let step_lr = sched.step();
            lr = step_lr.base();
            model = optim.step(step_lr, model, grads);
        }
        let (val_total, val_inclusion) = evaluate_both(&model.valid(), val, opts, device);
        // A slot head trades inclusion against area: keep the epoch best at both.
        let criterion = if matches!(model, GmIpc::Slots(_)) { val_total } else { val_inclusion };
        let seconds = start.elapsed().as_secs_f64();
        let log = EpochLog {
            epoch,
            train_loss: loss_sum / per_epoch as f64,
            train_inclusion: incl_sum / per_epoch as f64,
            val_inclusion,
            learning_rate: lr,
            seconds,
            samples_per_s: train.steps() as f64 / seconds,
        };
        progress(&log);
        logs.push(log);
        if best.as_ref().is_none_or(|(b, _)| criterion < *b) {
            best = Some((criterion, model.valid()));
            stale = 0;
        } else {
            stale += 1;
            if stale >= opts.patience {
                break;
            }
        }
    }
    Ok((best.expect("at least one epoch ran").1, logs))
}
