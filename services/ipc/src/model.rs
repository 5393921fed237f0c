//! The GM-IPC network with either head: `Head::Slots` (crate::slot_net, the GM-IPC default
//! since session 5: components anchored to the perceived clusters) or `Head::Attention`, below
//! (the Ellip baselines). The attention network is paper Fig. 1(b): a shallow convolutional
//! encoder over the occupancy map, a small MLP over the robot state, one fusion layer and three heads for the means, the
//! covariances (Cholesky factors with softplus diagonals plus a ridge, so every Sigma is
//! strictly positive definite) and the weights (sigmoid, in (0, 1)).
//!
//! The heads are where this network departs from plain linear heads: each component has an
//! attention map (a softmax over the occupied ones of the 32 x 32 cells of the second encoder
//! layer, logits from a 3x3 convolution), and its mean is the attention's centre of mass plus a bounded offset from the
//! fused features, its covariance g * (the attention's second moment) + L L^T + ridge, with g >= 0
//! and the Cholesky factor L from the fused features. Linear heads over the flattened features
//! had to learn where the obstacles are from 5k samples and made up for their error with one
//! ellipse over half the arena (docs/RESULTS.md); moment-matched attention starts from the shape
//! of the cells it attends to.

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Linear, LinearConfig, PaddingConfig2d, Relu};
use burn::prelude::*;
use burn::tensor::activation::{sigmoid, softmax, softplus};
use burn::tensor::module::max_pool2d;
use burn::tensor::ops::MaxPoolOptions;
use serde::{Deserialize, Serialize};

use crate::losses::MixtureTensors;

/// Means live in the arena: 5 tanh(raw) metres.
use shared_types::ARENA_HALF;
/// Scale of the Cholesky factors (m) and the ridge added to every covariance (m^2).
const FACTOR_SCALE: f64 = 0.5;
pub const RIDGE: f64 = 1e-3;
const MIN_FACTOR: f64 = 0.02;
/// State features: x/5, y/5, vx/0.4, vy/0.4, goal x/5, goal y/5, cos heading, sin heading.
pub const STATE_FEATURES: usize = 8;
const CHANNELS: [usize; 4] = [8, 16, 32, 32];
const STATE_HIDDEN: usize = 32;
/// Largest offset of a mean from its soft-argmax (m).
const MEAN_OFFSET: f64 = 0.5;
/// Largest trace of a component's covariance (m^2) unless the architecture says otherwise:
/// 1.2 m standard deviation per axis, a 95 % semi-axis of about 2.9 m.
pub const DEFAULT_MAX_TRACE: f64 = 2.0 * 1.2 * 1.2;

fn default_max_trace() -> f64 {
    DEFAULT_MAX_TRACE
}
/// Added to the attention logits of empty cells: e^-50 of the attention's mass.
const OFF_MAP_LOGIT: f64 = 50.0;

/// The architecture; saved beside the weights so a model file says what it is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Architecture {
    pub components: usize,
    /// Grid cells per side (a multiple of 16).
    pub grid: usize,
    pub fusion: usize,
    /// Largest trace of a component's covariance before calibration (m^2); files without it
    /// were trained with DEFAULT_MAX_TRACE.
    #[serde(default = "default_max_trace")]
    pub max_trace: f64,
    /// Where components come from; files without it have the attention head.
    #[serde(default, skip_serializing_if = "Head::is_attention")]
    pub head: Head,
    /// Slot head only: each slot also reads its cluster's shape (crate::slots::SHAPE_FEATURES:
    /// how full each ninth of its view-frame extent is), so it can tell which corner of an L is
    /// open. Files without it were trained without.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub slot_shape: bool,
    /// Slot head only: each slot also reads the mean height of its cells in each ninth of its
    /// extent (crate::slots::Slot::heights), from maps whose cells carry height codes. Files
    /// without it were trained without.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub slot_heights: bool,
    /// Slot head only: cells that hold only floor (shared_types::heights::FLOOR_ONLY) are not
    /// clustered, so a slot's centroid, moment and extent come from what stands on the floor,
    /// not from the floor inside a jittered box. Needs maps with heights. Files without it
    /// cluster every occupied cell.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub slot_above_floor: bool,
    /// Slot head only: each slot also reads how much of the floor round it the camera has seen
    /// free in this trial (crate::slots::Slot::seen_grid, from crate::seen), which a single
    /// map cannot tell from floor never seen. Files without it were trained without.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub slot_seen: bool,
}

/// How a network places its components.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Head {
    /// Soft attention over the occupied cells of the whole map (sessions 1-4; the Ellip
    /// baselines keep it: one or two ellipses over everything seen).
    #[default]
    Attention,
    /// Components anchored to the perceived clusters, free to move into the hidden part of an
    /// obstacle (crate::slot_net).
    Slots,
}

impl Head {
    fn is_attention(&self) -> bool {
        *self == Head::Attention
    }
}

/// The GM-IPC network of either head.
#[derive(Module, Debug)]
pub enum GmIpc {
    Attention(AttentionNet),
    Slots(crate::slot_net::SlotNet),
}

impl GmIpc {
    pub fn new(arch: &Architecture, device: &Device) -> Self {
        match arch.head {
            Head::Attention => GmIpc::Attention(AttentionNet::new(arch, device)),
            Head::Slots => GmIpc::Slots(crate::slot_net::SlotNet::new(arch, device)),
        }
    }

    pub fn components(&self) -> usize {
        match self {
            GmIpc::Attention(n) => n.components(),
            GmIpc::Slots(n) => n.components(),
        }
    }

    /// Whether the network reads the floor seen free beside the map (Architecture::slot_seen).
    pub fn reads_seen(&self) -> bool {
        matches!(self, GmIpc::Slots(n) if n.reads_seen())
    }

    /// The mixture of one map of `cells` (G x G, row-major; 0 free, else a height code), the
    /// floor seen free (`seen`, the same layout; empty for a network that does not read it) and
    /// its state features. The slot head reads the cells directly; the attention head gets
    /// them as a 0/1 map tensor.
    pub fn infer(
        &self,
        cells: &[u8],
        seen: &[u8],
        g: usize,
        state: &[f32; STATE_FEATURES],
        device: &Device,
    ) -> MixtureTensors {
        match self {
            GmIpc::Slots(n) => n.infer(cells, seen, g, state, device),
            GmIpc::Attention(n) => {
                let map: Vec<f32> = cells.iter().map(|&c| f32::from(u8::from(c != 0))).collect();
                let maps = Tensor::<4>::from_data(TensorData::new(map, [1, 1, g, g]), device);
                let states =
                    Tensor::<2>::from_data(TensorData::new(state.to_vec(), [1, STATE_FEATURES]), device);
                n.forward(maps, states)
            }
        }
    }

    /// maps [B, 1, G, G] (0 free, else the cell's byte: a height code, or 1), states
    /// [B, STATE_FEATURES] -> the mixture.
    pub fn forward(&self, maps: Tensor<4>, states: Tensor<2>) -> MixtureTensors {
        match self {
            // The attention head was trained on 0/1 maps and reads occupancy only.
            GmIpc::Attention(n) => n.forward(maps.greater_elem(0.5).float(), states),
            GmIpc::Slots(n) => n.forward(maps, states).0,
        }
    }
}

/// The attention network (the original GM-IPC head).
#[derive(Module, Debug)]
pub struct AttentionNet {
    conv1: Conv2d,
    conv2: Conv2d,
    conv3: Conv2d,
    conv4: Conv2d,
    state1: Linear,
    state2: Linear,
    fuse: Linear,
    mean_head: Linear,
    attention: Conv2d,
    cov_head: Linear,
    weight_head: Linear,
    relu: Relu,
    components: usize,
    max_trace: f64,
}

fn conv(i: usize, o: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([i, o], [3, 3])
        .with_stride([2, 2])
        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
        .init(device)
}

impl AttentionNet {
    pub fn new(arch: &Architecture, device: &Device) -> Self {
        let side = arch.grid / 16;
        let flat = CHANNELS[3] * side * side;
        let k = arch.components;
        Self {
            conv1: conv(3, CHANNELS[0], device),
            conv2: conv(CHANNELS[0], CHANNELS[1], device),
            conv3: conv(CHANNELS[1], CHANNELS[2], device),
            conv4: conv(CHANNELS[2], CHANNELS[3], device),
            state1: LinearConfig::new(STATE_FEATURES, STATE_HIDDEN).init(device),
            state2: LinearConfig::new(STATE_HIDDEN, STATE_HIDDEN).init(device),
            fuse: LinearConfig::new(flat + STATE_HIDDEN, arch.fusion).init(device),
            mean_head: LinearConfig::new(arch.fusion, 2 * k).init(device),
            attention: Conv2dConfig::new([CHANNELS[1], k], [3, 3])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                .init(device),
            cov_head: LinearConfig::new(arch.fusion, 4 * k).init(device),
            weight_head: LinearConfig::new(arch.fusion, k).init(device),
            relu: Relu::new(),
            components: k,
            max_trace: arch.max_trace,
        }
    }

    pub fn components(&self) -> usize {
        self.components
    }

    /// maps [B, 1, G, G] (0/1), states [B, STATE_FEATURES] -> the mixture. Two coordinate
    /// channels (x and y of each cell centre in [-1, 1]) join the map, so the encoder can tell
    /// where things are, which the means need.
    pub fn forward(&self, maps: Tensor<4>, states: Tensor<2>) -> MixtureTensors {
        let [b, _, g, _] = maps.dims();
        let device = maps.device();
        let ramp = Tensor::<1, Int>::arange(0..g as i64, &device)
            .float()
            .add_scalar(0.5)
            .mul_scalar(2.0 / g as f64)
            .sub_scalar(1.0);
        let xs = ramp.clone().reshape([1, 1, 1, g]).expand([b, 1, g, g]);
        let ys = ramp.reshape([1, 1, g, 1]).expand([b, 1, g, g]);
        let occupied = max_pool2d(maps.clone(), MaxPoolOptions::new([4, 4]));
        let x = self.relu.forward(self.conv1.forward(Tensor::cat(vec![maps, xs, ys], 1)));
        let x2 = self.relu.forward(self.conv2.forward(x));
        let x = self.relu.forward(self.conv3.forward(x2.clone()));
        let x = self.relu.forward(self.conv4.forward(x));
        let [b, c, h, w] = x.dims();
        let x = x.reshape([b, c * h * w]);
        let s = self.relu.forward(self.state1.forward(states));
        let s = self.relu.forward(self.state2.forward(s));
        let f = self.relu.forward(self.fuse.forward(Tensor::cat(vec![x, s], 1)));
        let k = self.components;
        let (centre, moment) = self.attend(x2, occupied);
        let means =
            centre + self.mean_head.forward(f.clone()).tanh().mul_scalar(MEAN_OFFSET).reshape([b, k, 2]);
        let raw = self.cov_head.forward(f.clone()).reshape([b, k, 4]);
        let l11 = softplus(raw.clone().slice([0..b, 0..k, 0..1]), 1.0) * FACTOR_SCALE + MIN_FACTOR;
        let l21 = raw.clone().slice([0..b, 0..k, 1..2]) * FACTOR_SCALE;
        let l22 = softplus(raw.clone().slice([0..b, 0..k, 2..3]), 1.0) * FACTOR_SCALE + MIN_FACTOR;
        let gain = softplus(raw.slice([0..b, 0..k, 3..4]), 1.0);
        let m = |i: usize| moment.clone().slice([0..b, 0..k, i..i + 1]) * gain.clone();
        let xx = l11.clone().powi_scalar(2) + RIDGE + m(0);
        let xy = l11 * l21.clone() + m(1);
        let yy = l21.powi_scalar(2) + l22.powi_scalar(2) + RIDGE + m(2);
        // Every Sigma is scaled down to trace <= max_trace: no component can grow over the arena
        // to buy inclusion (the local minimum training otherwise fell into).
        let trace = xx.clone() + yy.clone();
        let cap = self.max_trace;
        let shrink = trace.clamp_min(cap).recip().mul_scalar(cap);
        let covs = Tensor::cat(vec![xx, xy, yy], 2) * shrink;
        let weights = sigmoid(self.weight_head.forward(f)).clamp(1e-6, 1.0);
        MixtureTensors { means, covs, weights }
    }
}

impl AttentionNet {
    /// [B, C, H, W] features over the arena and [B, 1, H, W] occupancy (1 where the map has a
    /// cell) -> per component the attention's centre of mass [B, K, 2] (m) and second central
    /// moment [B, K, 3] (xx, xy, yy; m^2, each cell counted as the uniform square it is). The
    /// attention only goes to occupied cells, so a component is a soft cluster of what was
    /// perceived (with an empty map it spreads evenly; the provider serves nothing then).
    fn attend(&self, features: Tensor<4>, occupied: Tensor<4>) -> (Tensor<3>, Tensor<3>) {
        let [b, _, h, w] = features.dims();
        let k = self.components;
        let device = features.device();
        let mask = (occupied.reshape([b, 1, h * w]) - 1.0) * OFF_MAP_LOGIT;
        let attn = softmax(self.attention.forward(features).reshape([b, k, h * w]) + mask, 2);
        let centre = |n: usize| {
            Tensor::<1, Int>::arange(0..n as i64, &device)
                .float()
                .add_scalar(0.5)
                .mul_scalar(2.0 * ARENA_HALF / n as f64)
                .sub_scalar(ARENA_HALF)
        };
        // Row-major cells: x varies fastest.
        let xs = centre(w).reshape([1, w]).expand([h, w]).reshape([1, 1, h * w]);
        let ys = centre(h).reshape([h, 1]).expand([h, w]).reshape([1, 1, h * w]);
        let ex = (attn.clone() * xs.clone()).sum_dim(2);
        let ey = (attn.clone() * ys.clone()).sum_dim(2);
        // Central moments from centred coordinates (no cancellation of large squares).
        let dx = xs - ex.clone();
        let dy = ys - ey.clone();
        let cell = (2.0 * ARENA_HALF / w as f64).powi(2) / 12.0;
        let sxx = (attn.clone() * dx.clone().powi_scalar(2)).sum_dim(2) + cell;
        let sxy = (attn.clone() * dx * dy.clone()).sum_dim(2);
        let syy = (attn * dy.powi_scalar(2)).sum_dim(2) + cell;
        (Tensor::cat(vec![ex, ey], 2), Tensor::cat(vec![sxx, sxy, syy], 2))
    }
}

/// The network's state features of a robot state (x, y, vx, vy, goal x, goal y, heading).
pub fn state_features(s: &[f32; 7]) -> [f32; STATE_FEATURES] {
    let h = ARENA_HALF as f32;
    [s[0] / h, s[1] / h, s[2] / 0.4, s[3] / 0.4, s[4] / h, s[5] / h, s[6].cos(), s[6].sin()]
}
