//! The anchored GM-IPC head: every perceived cluster of the map (crate::slots) is a slot with
//! `PER_SLOT` components. A shared MLP reads the slot's features (in its view frame) and the
//! robot state and gives each component an offset from the cluster's centroid of up to
//! `MAX_OFFSET` metres (so it can sit over the hidden seat or the far wing of a sofa), a
//! covariance g * (the cluster's moment) + L L^T + ridge in the view frame, and a weight. Every
//! size is bounded smoothly (sigmoids), never clamped, so the area terms keep a gradient.
//!
//! Why: the attention head's means stayed within 0.5 m of the centre of the cells it attended
//! to and one component could span several pieces of furniture, so only huge covariances could
//! cover what the camera did not see (docs/RESULTS.md, session 5).

use burn::nn::{Linear, LinearConfig, Relu};
use burn::prelude::*;
use burn::tensor::activation::sigmoid;

use crate::losses::MixtureTensors;
use crate::model::{Architecture, RIDGE, STATE_FEATURES};
use crate::slots::{Pose, SHAPE_FEATURES, SLOT_FEATURES, Slot, extract};
use shared_types::ARENA_HALF;
use shared_types::heights::FLOOR_ONLY;

/// Components per slot: an L-shaped cluster needs two.
pub const PER_SLOT: usize = 2;
/// Largest offset of a mean from its cluster's centroid, per view-frame axis (m).
const MAX_OFFSET: f64 = 2.5;
/// Largest gain on the cluster's own moment, and largest Cholesky diagonal (m).
const MAX_GAIN: f64 = 3.0;
const MAX_FACTOR: f64 = 2.0;
const MIN_FACTOR: f64 = 0.02;
/// Shifts the initial factors to about 0.26 m instead of 1 m.
const FACTOR_BIAS: f64 = 2.0;
/// Raw outputs per component: two offsets, gain, three Cholesky entries, weight.
const RAW: usize = 7;
/// Where an empty slot's components sit: far outside the arena, tiny, weight ~0.
const PARKED: f32 = 50.0;

#[derive(Module, Debug)]
pub struct SlotNet {
    input: Linear,
    hidden: Linear,
    /// A mean-pooled summary of every slot of the map joins each slot's own features.
    context: Linear,
    out: Linear,
    relu: Relu,
    slots: usize,
    /// Whether each slot also reads its cluster's shape (Architecture::slot_shape).
    shape: bool,
    /// Whether each slot also reads its cells' heights (Architecture::slot_heights).
    heights: bool,
    /// Whether floor-only cells are left out of the clusters (Architecture::slot_above_floor).
    above_floor: bool,
    /// Whether each slot also reads the floor seen free round it (Architecture::slot_seen).
    seen: bool,
}

/// The slots of one batch as constant tensors, and the clusters they came from.
pub struct SlotInputs {
    pub slots: Vec<Vec<Slot>>,
    features: Tensor<3>,
    mask: Tensor<3>,
    anchor: Tensor<3>,
    axis: Tensor<3>,
    moment: Tensor<3>,
    /// 1 for each component of an occupied slot: [B, K].
    pub component_mask: Tensor<2>,
}

/// The pose the state features encode (model::state_features).
pub fn pose_of(f: &[f32]) -> Pose {
    Pose {
        position: [f[0] as f64 * ARENA_HALF, f[1] as f64 * ARENA_HALF],
        velocity: [f[2] as f64 * 0.4, f[3] as f64 * 0.4],
        heading: (f[7] as f64).atan2(f[6] as f64),
    }
}

impl SlotNet {
    pub fn new(arch: &Architecture, device: &Device) -> Self {
        let h = arch.fusion;
        let inputs = Self::slot_inputs(arch.slot_shape, arch.slot_heights, arch.slot_seen) + STATE_FEATURES;
        Self {
            input: LinearConfig::new(inputs, h).init(device),
            hidden: LinearConfig::new(2 * h, h).init(device),
            context: LinearConfig::new(h, h).init(device),
            out: LinearConfig::new(h, RAW * PER_SLOT).init(device),
            relu: Relu::new(),
            slots: arch.components.div_ceil(PER_SLOT),
            shape: arch.slot_shape,
            heights: arch.slot_heights,
            above_floor: arch.slot_above_floor,
            seen: arch.slot_seen,
        }
    }

    /// Features each slot contributes before the robot state.
    fn slot_inputs(shape: bool, heights: bool, seen: bool) -> usize {
        SLOT_FEATURES + SHAPE_FEATURES * (usize::from(shape) + usize::from(heights) + usize::from(seen))
    }

    /// Whether the network reads the floor seen free (crate::seen) beside the map.
    pub fn reads_seen(&self) -> bool {
        self.seen
    }

    pub fn components(&self) -> usize {
        self.slots * PER_SLOT
    }

    /// The slots of every map of a batch (maps [B, 1, G, G]: a cell's byte, or -1 where the
    /// floor was seen free (crate::seen); state features [B, 8]).
    pub fn inputs(&self, maps: &Tensor<4>, states: &Tensor<2>) -> SlotInputs {
        let [b, _, g, _] = maps.dims();
        let cells: Vec<f32> =
            maps.clone().into_data().convert::<f32>().try_into_vec::<f32>().unwrap_or_default();
        let st: Vec<f32> =
            states.clone().into_data().convert::<f32>().try_into_vec::<f32>().unwrap_or_default();
        let map_of = |n: usize, out: &mut [u8], seen: &mut [u8]| {
            let values = cells.get(n * g * g..(n + 1) * g * g).unwrap_or(&[]);
            for ((d, f), &v) in out.iter_mut().zip(seen.iter_mut()).zip(values) {
                *d = if v > 0.5 { v.round().min(255.0) as u8 } else { 0 };
                *f = u8::from(v < -0.5);
            }
        };
        self.inputs_with(b, g, &maps.device(), map_of, &st)
    }

    /// The mixture of one map given as its cells' bytes (G x G, row-major), the floor seen free
    /// (the same layout, 1 = seen; empty when unknown) and its state features, without a map
    /// tensor: the provider's path, which never reads the map back from burn.
    pub fn infer(
        &self,
        cells: &[u8],
        seen: &[u8],
        g: usize,
        state: &[f32; STATE_FEATURES],
        device: &Device,
    ) -> MixtureTensors {
        let copy = |_, out: &mut [u8], free: &mut [u8]| {
            out.iter_mut().zip(cells).for_each(|(d, &c)| *d = c);
            free.iter_mut().zip(seen).for_each(|(d, &c)| *d = c);
        };
        let inp = self.inputs_with(1, g, device, copy, state);
        self.forward_inputs(inp).0
    }

    /// `inputs` with `map_of(n, out, seen)` writing map n's cells into `out` and its seen-free
    /// floor into `seen` (G x G each) and the state features of all B maps in `st` ([B x 8],
    /// missing rows read as zeros).
    fn inputs_with(
        &self,
        b: usize,
        g: usize,
        device: &Device,
        mut map_of: impl FnMut(usize, &mut [u8], &mut [u8]),
        st: &[f32],
    ) -> SlotInputs {
        let device = device.clone();
        let (s, k) = (self.slots, self.components());
        let own = Self::slot_inputs(self.shape, self.heights, self.seen);
        let width = own + STATE_FEATURES;
        let mut feats = vec![0f32; b * s * width];
        let mut mask = vec![0f32; b * s];
        let mut anchor = vec![PARKED; b * k * 2];
        let mut axis = vec![0f32; b * k * 2];
        let mut moment = vec![0f32; b * k * 3];
        let mut cmask = vec![0f32; b * k];
        let mut all = Vec::with_capacity(b);
        let mut map = vec![0u8; g * g];
        let mut seen = vec![0u8; g * g];
        for n in 0..b {
            let state =
                st.get(n * STATE_FEATURES..(n + 1) * STATE_FEATURES).unwrap_or(&[0.0; STATE_FEATURES]);
            map.fill(0);
            seen.fill(0);
            map_of(n, &mut map, &mut seen);
            if self.above_floor {
                map.iter_mut().filter(|c| **c <= FLOOR_ONLY).for_each(|c| *c = 0);
            }
            let pose = pose_of(state);
            let found = extract(&map, g, &pose, s);
            for c in 0..k {
                axis[(n * k + c) * 2] = 1.0;
            }
            for (j, slot) in found.iter().enumerate() {
                let f = &mut feats[(n * s + j) * width..][..width];
                f[..SLOT_FEATURES].copy_from_slice(&slot.features(&pose, found.len()));
                let mut at = SLOT_FEATURES;
                let free = if self.seen { slot.seen_grid(&seen, g) } else { [0.0; SHAPE_FEATURES] };
                for (on, grid) in
                    [(self.shape, &slot.shape), (self.heights, &slot.heights), (self.seen, &free)]
                {
                    if on {
                        for (d, &v) in f[at..at + SHAPE_FEATURES].iter_mut().zip(grid) {
                            *d = v as f32;
                        }
                        at += SHAPE_FEATURES;
                    }
                }
                f[own..].copy_from_slice(state);
                mask[n * s + j] = 1.0;
                for c in 0..PER_SLOT {
                    let i = n * k + j * PER_SLOT + c;
                    anchor[2 * i..2 * i + 2].copy_from_slice(&slot.centroid.map(|v| v as f32));
                    axis[2 * i..2 * i + 2].copy_from_slice(&slot.axis.map(|v| v as f32));
                    moment[3 * i..3 * i + 3].copy_from_slice(&slot.moment.map(|v| v as f32));
                    cmask[i] = 1.0;
                }
            }
            all.push(found);
        }
        let t3 = |v: Vec<f32>, d: [usize; 3]| Tensor::<3>::from_data(TensorData::new(v, d), &device);
        SlotInputs {
            slots: all,
            features: t3(feats, [b, s, width]),
            mask: t3(mask, [b, s, 1]),
            anchor: t3(anchor, [b, k, 2]),
            axis: t3(axis, [b, k, 2]),
            moment: t3(moment, [b, k, 3]),
            component_mask: Tensor::from_data(TensorData::new(cmask, [b, k]), &device),
        }
    }

    /// The mixture of a batch and the slots it was built on.
    pub fn forward(&self, maps: Tensor<4>, states: Tensor<2>) -> (MixtureTensors, SlotInputs) {
        self.forward_inputs(self.inputs(&maps, &states))
    }

    fn forward_inputs(&self, inp: SlotInputs) -> (MixtureTensors, SlotInputs) {
        let [b, s, _] = inp.features.dims();
        let k = self.components();
        let h = self.relu.forward(self.input.forward(inp.features.clone())) * inp.mask.clone();
        // Mean over the occupied slots of the map: what else is there.
        let count = inp.mask.clone().sum_dim(1).clamp_min(1.0);
        let pooled = self.relu.forward(self.context.forward(h.clone().sum_dim(1) / count));
        let [_, _, width] = h.dims();
        let h = self.relu.forward(self.hidden.forward(Tensor::cat(vec![h, pooled.expand([b, s, width])], 2)));
        let raw = self.out.forward(h).reshape([b, k, RAW]);
        let r = |i: usize| raw.clone().slice([0..b, 0..k, i..i + 1]);
        let c = |t: &Tensor<3>, i: usize| t.clone().slice([0..b, 0..k, i..i + 1]);
        let (ux, uy) = (c(&inp.axis, 0), c(&inp.axis, 1));
        let along = r(0).tanh() * MAX_OFFSET;
        let across = r(1).tanh() * MAX_OFFSET;
        let mx = c(&inp.anchor, 0) + ux.clone() * along.clone() - uy.clone() * across.clone();
        let my = c(&inp.anchor, 1) + uy.clone() * along + ux.clone() * across;
        let gain = sigmoid(r(2)) * MAX_GAIN;
        let l11 = sigmoid(r(3) - FACTOR_BIAS) * MAX_FACTOR + MIN_FACTOR;
        let l21 = r(4).tanh();
        let l22 = sigmoid(r(5) - FACTOR_BIAS) * MAX_FACTOR + MIN_FACTOR;
        // Sigma' in the view frame, then R Sigma' R^T with R = [axis, axis turned left].
        let a = gain.clone() * c(&inp.moment, 0) + l11.clone().powi_scalar(2) + RIDGE;
        let ab = gain.clone() * c(&inp.moment, 1) + l11 * l21.clone();
        let bb = gain * c(&inp.moment, 2) + l21.powi_scalar(2) + l22.powi_scalar(2) + RIDGE;
        let (uxx, uyy, uxy) = (ux.clone().powi_scalar(2), uy.clone().powi_scalar(2), ux * uy);
        let xx = uxx.clone() * a.clone() - uxy.clone() * ab.clone() * 2.0 + uyy.clone() * bb.clone();
        let xy = uxy.clone() * (a.clone() - bb.clone()) + (uxx.clone() - uyy.clone()) * ab.clone();
        let yy = uyy * a + uxy * ab * 2.0 + uxx * bb;
        let weights = (sigmoid(r(6)).reshape([b, k]) * inp.component_mask.clone()).clamp(1e-6, 1.0);
        let mixture = MixtureTensors {
            means: Tensor::cat(vec![mx, my], 2),
            covs: Tensor::cat(vec![xx, xy, yy], 2),
            weights,
        };
        (mixture, inp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{GmIpc, Head, state_features};

    fn arch() -> Architecture {
        Architecture {
            components: 4,
            grid: 64,
            fusion: 16,
            max_trace: 1.0,
            head: Head::Slots,
            slot_shape: false,
            slot_heights: false,
            slot_above_floor: false,
            slot_seen: false,
        }
    }

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f64> {
        t.into_data().try_into_vec_as::<f64>().unwrap()
    }

    #[test]
    fn components_sit_on_their_clusters_and_empty_slots_are_parked() {
        let device = Device::flex();
        let net = SlotNet::new(&arch(), &device);
        let g = 64;
        // One 8 x 2 cell bar at about (0, 2) m seen by a robot at (0, -4) looking along +y.
        let mut map = vec![0f32; g * g];
        for i in 28..36 {
            for j in 44..46 {
                map[j * g + i] = 1.0;
            }
        }
        let state = state_features(&[0.0, -4.0, 0.0, 0.3, 0.0, 4.0, std::f32::consts::FRAC_PI_2]);
        let maps = Tensor::<4>::from_data(TensorData::new(map, [1, 1, g, g]), &device);
        let states = Tensor::<2>::from_data(TensorData::new(state.to_vec(), [1, STATE_FEATURES]), &device);
        let (m, inputs) = net.forward(maps, states);
        assert_eq!(inputs.slots[0].len(), 1);
        let (means, covs, weights) = (values(m.means), values(m.covs), values(m.weights));
        assert_eq!(weights.len(), 4);
        // The first slot's two components: within MAX_OFFSET of the centroid, positive definite.
        let c = inputs.slots[0][0].centroid;
        for k in 0..2 {
            let d = ((means[2 * k] - c[0]).powi(2) + (means[2 * k + 1] - c[1]).powi(2)).sqrt();
            assert!(d <= MAX_OFFSET * 2f64.sqrt() + 1e-6, "component {k} is {d} m away");
            let [xx, xy, yy] = [covs[3 * k], covs[3 * k + 1], covs[3 * k + 2]];
            assert!(xx > 0.0 && xx * yy - xy * xy > 0.0, "{xx} {xy} {yy}");
            assert!(weights[k] > 0.01, "{}", weights[k]);
        }
        // The empty slot: weight ~0 (never served), far outside the arena.
        for k in 2..4 {
            assert!(weights[k] < 1e-5, "{}", weights[k]);
            assert!(means[2 * k] > 40.0, "{}", means[2 * k]);
        }
        // The same through the GmIpc enum.
        assert_eq!(GmIpc::new(&arch(), &device).components(), 4);
    }

    #[test]
    fn inference_from_cells_equals_the_batch_path_and_only_height_models_read_heights() {
        let device = Device::flex();
        let g = 64;
        let mut cells = vec![0u8; g * g];
        for (i, j) in (20..30).flat_map(|i| (40..43).map(move |j| (i, j))).chain((44..47).map(|i| (i, 10))) {
            // Height codes: a back (0.85 m) along the bar's far row, a seat elsewhere.
            cells[j * g + i] = shared_types::heights::height_code(if j == 42 { 0.85 } else { 0.42 });
        }
        let state = state_features(&[0.5, -3.0, 0.1, 0.2, 0.0, 4.0, 1.2]);
        let plain: Vec<u8> = cells.iter().map(|&c| u8::from(c != 0)).collect();
        for model in [
            GmIpc::new(&arch(), &device),
            GmIpc::new(&Architecture { slot_shape: true, ..arch() }, &device),
            GmIpc::new(&Architecture { slot_shape: true, slot_heights: true, ..arch() }, &device),
            GmIpc::new(&Architecture { slot_above_floor: true, ..arch() }, &device),
            GmIpc::new(&Architecture { head: Head::Attention, ..arch() }, &device),
        ] {
            let map: Vec<f32> = cells.iter().map(|&c| f32::from(c)).collect();
            let maps = Tensor::<4>::from_data(TensorData::new(map, [1, 1, g, g]), &device);
            let states =
                Tensor::<2>::from_data(TensorData::new(state.to_vec(), [1, STATE_FEATURES]), &device);
            let batch = model.forward(maps, states);
            let one = model.infer(&cells, &[], g, &state, &device);
            assert_eq!(values(one.means), values(batch.means));
            assert_eq!(values(one.covs), values(batch.covs));
            assert_eq!(values(one.weights), values(batch.weights));
            // A model that does not read heights gives what it gave on the 0/1 map.
            let reads_heights = matches!(&model, GmIpc::Slots(n) if n.heights || n.above_floor);
            let flat = model.infer(&plain, &[], g, &state, &device);
            let same = values(flat.means) == values(model.infer(&cells, &[], g, &state, &device).means);
            assert_eq!(same, !reads_heights, "heights read: {reads_heights}");
        }
    }

    #[test]
    fn a_seen_model_reads_the_seen_floor_the_same_way_from_cells_and_from_a_batch() {
        let device = Device::flex();
        let g = 64;
        let mut cells = vec![0u8; g * g];
        for (i, j) in (20..30).flat_map(|i| (40..43).map(move |j| (i, j))) {
            cells[j * g + i] = 40;
        }
        // Floor seen beside and behind the bar; none under it.
        let seen: Vec<u8> = (0..g * g).map(|c| u8::from(c % g < 20 && c / g > 36)).collect();
        let state = state_features(&[0.5, -3.0, 0.1, 0.2, 0.0, 4.0, 1.2]);
        let plain = GmIpc::new(&arch(), &device);
        let model = GmIpc::new(&Architecture { slot_seen: true, ..arch() }, &device);
        assert!(model.reads_seen() && !plain.reads_seen());
        // The batch path: seen floor as -1 in the map tensor.
        let map: Vec<f32> = cells
            .iter()
            .zip(&seen)
            .map(|(&c, &f)| if c != 0 { f32::from(c) } else { -f32::from(f) })
            .collect();
        let maps = Tensor::<4>::from_data(TensorData::new(map, [1, 1, g, g]), &device);
        let states = Tensor::<2>::from_data(TensorData::new(state.to_vec(), [1, STATE_FEATURES]), &device);
        let batch = model.forward(maps.clone(), states.clone());
        let one = model.infer(&cells, &seen, g, &state, &device);
        let means = values(one.means);
        assert_eq!(means, values(batch.means));
        assert_eq!(values(one.covs), values(batch.covs));
        // Only the seen model reads it.
        assert_ne!(values(model.infer(&cells, &[], g, &state, &device).means), means);
        let a = values(plain.infer(&cells, &seen, g, &state, &device).means);
        assert_eq!(a, values(plain.infer(&cells, &[], g, &state, &device).means));
        assert_eq!(a, values(plain.forward(maps, states).means));
    }

    #[test]
    fn an_above_floor_model_ignores_floor_only_cells() {
        let device = Device::flex();
        let g = 64;
        let mut cells = vec![0u8; g * g];
        for (i, j) in (20..30).flat_map(|i| (40..43).map(move |j| (i, j))) {
            cells[j * g + i] = shared_types::heights::height_code(0.6);
        }
        // The same map with a halo of floor-only cells round it and a box of bare floor apart.
        let mut halo = cells.clone();
        for (i, j) in (18..32).flat_map(|i| (38..45).map(move |j| (i, j))).chain((50..54).map(|i| (i, 10))) {
            if halo[j * g + i] == 0 {
                halo[j * g + i] = 1 + (i % 5) as u8;
            }
        }
        let state = state_features(&[0.5, -3.0, 0.1, 0.2, 0.0, 4.0, 1.2]);
        let model = GmIpc::new(&Architecture { slot_above_floor: true, ..arch() }, &device);
        let (a, b) =
            (model.infer(&cells, &[], g, &state, &device), model.infer(&halo, &[], g, &state, &device));
        assert_eq!(values(a.means), values(b.means));
        assert_eq!(values(a.weights), values(b.weights));
        // Without the flag the halo and the bare box are clusters like any other.
        let plain = GmIpc::new(&arch(), &device);
        let (a, b) =
            (plain.infer(&cells, &[], g, &state, &device), plain.infer(&halo, &[], g, &state, &device));
        assert_ne!(values(a.means), values(b.means));
    }
}
