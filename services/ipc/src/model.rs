//! The GM-IPC network of paper Fig. 1(b): a shallow convolutional encoder over the occupancy
//! map, a small MLP over the robot state, one fusion layer and three linear heads for the
//! means, the covariances (Cholesky factors with softplus diagonals plus a ridge, so every
//! Sigma is strictly positive definite) and the weights (sigmoid, in (0, 1)).

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Linear, LinearConfig, PaddingConfig2d, Relu};
use burn::prelude::*;
use burn::tensor::activation::{sigmoid, softplus};
use serde::{Deserialize, Serialize};

use crate::losses::MixtureTensors;

/// Means live in the arena: 5 tanh(raw) metres.
const ARENA_HALF: f64 = 5.0;
/// Scale of the Cholesky factors (m) and the ridge added to every covariance (m^2).
const FACTOR_SCALE: f64 = 0.5;
pub const RIDGE: f64 = 1e-3;
const MIN_FACTOR: f64 = 0.02;
/// State features: x/5, y/5, vx/0.4, vy/0.4, goal x/5, goal y/5, cos heading, sin heading.
pub const STATE_FEATURES: usize = 8;
const CHANNELS: [usize; 4] = [8, 16, 32, 32];
const STATE_HIDDEN: usize = 32;

/// The architecture; saved beside the weights so a model file says what it is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Architecture {
    pub components: usize,
    /// Grid cells per side (a multiple of 16).
    pub grid: usize,
    pub fusion: usize,
}

#[derive(Module, Debug)]
pub struct GmIpc {
    conv1: Conv2d,
    conv2: Conv2d,
    conv3: Conv2d,
    conv4: Conv2d,
    state1: Linear,
    state2: Linear,
    fuse: Linear,
    mean_head: Linear,
    cov_head: Linear,
    weight_head: Linear,
    relu: Relu,
    components: usize,
}

fn conv(i: usize, o: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([i, o], [3, 3])
        .with_stride([2, 2])
        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
        .init(device)
}

impl GmIpc {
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
            cov_head: LinearConfig::new(arch.fusion, 3 * k).init(device),
            weight_head: LinearConfig::new(arch.fusion, k).init(device),
            relu: Relu::new(),
            components: k,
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
        let x = self.relu.forward(self.conv1.forward(Tensor::cat(vec![maps, xs, ys], 1)));
        let x = self.relu.forward(self.conv2.forward(x));
        let x = self.relu.forward(self.conv3.forward(x));
        let x = self.relu.forward(self.conv4.forward(x));
        let [b, c, h, w] = x.dims();
        let x = x.reshape([b, c * h * w]);
        let s = self.relu.forward(self.state1.forward(states));
        let s = self.relu.forward(self.state2.forward(s));
        let f = self.relu.forward(self.fuse.forward(Tensor::cat(vec![x, s], 1)));
        let k = self.components;
        let means = self.mean_head.forward(f.clone()).tanh().mul_scalar(ARENA_HALF).reshape([b, k, 2]);
        let raw = self.cov_head.forward(f.clone()).reshape([b, k, 3]);
        let l11 = softplus(raw.clone().slice([0..b, 0..k, 0..1]), 1.0) * FACTOR_SCALE + MIN_FACTOR;
        let l21 = raw.clone().slice([0..b, 0..k, 1..2]) * FACTOR_SCALE;
        let l22 = softplus(raw.slice([0..b, 0..k, 2..3]), 1.0) * FACTOR_SCALE + MIN_FACTOR;
        let xx = l11.clone().powi_scalar(2) + RIDGE;
        let xy = l11 * l21.clone();
        let yy = l21.powi_scalar(2) + l22.powi_scalar(2) + RIDGE;
        let covs = Tensor::cat(vec![xx, xy, yy], 2);
        let weights = sigmoid(self.weight_head.forward(f)).clamp(1e-6, 1.0);
        MixtureTensors { means, covs, weights }
    }
}

/// The network's state features of a robot state (x, y, vx, vy, goal x, goal y, heading).
pub fn state_features(s: &[f32; 7]) -> [f32; STATE_FEATURES] {
    [s[0] / 5.0, s[1] / 5.0, s[2] / 0.4, s[3] / 0.4, s[4] / 5.0, s[5] / 5.0, s[6].cos(), s[6].sin()]
}
