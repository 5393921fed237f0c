//! Model files: the weights as safetensors (burn-store; tensor names are the module's field
//! paths, e.g. `conv1.weight`, loadable from PyTorch with `safetensors.torch.load_file`) and a
//! JSON sidecar with the architecture and how the model was trained. Both are written through a
//! temporary file and a rename; a truncated, foreign or mismatched file is an error that names
//! the file, never a panic.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};
use serde::{Deserialize, Serialize};
use shared_types::config::{Config, MapSettings};

use crate::dataset::write_atomic;
use crate::model::{Architecture, GmIpc};

pub const FORMAT: &str = "gmipc-gm-ipc-2";

/// The sidecar: everything needed to rebuild and use the network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    pub format: String,
    pub architecture: Architecture,
    /// Confidence rho of the ellipses the model was trained for.
    pub rho: f64,
    pub smoothing: f64,
    pub name: String,
    pub trained_on: String,
    pub options: serde_json::Value,
    /// Best validation inclusion loss, when trained.
    pub val_inclusion: Option<f64>,
    /// Every covariance is multiplied by this before use: the split-conformal calibration of
    /// `gmipc train` (1 = uncalibrated).
    #[serde(default = "unit_scale")]
    pub cov_scale: f64,
    /// How `cov_scale` was found, when it was.
    #[serde(default)]
    pub calibration: Option<serde_json::Value>,
    /// Components whose weight is below this are not served (with `ipc.min_weight`, the larger
    /// counts). Slot heads learn their weights as the probability that the cluster is an
    /// obstacle in view and serve from 0.25; files without it use `ipc.min_weight` alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub serve_weight: Option<f64>,
    /// The kind of occupancy map the network was trained on (its data's perception settings):
    /// served another, it sees shapes it never learned. Files without it had the defaults.
    #[serde(default)]
    pub maps: MapSettings,
}

impl ModelInfo {
    /// The weight a component needs to be served under `config_min_weight`.
    pub fn serve_threshold(&self, config_min_weight: f64) -> f64 {
        self.serve_weight.map_or(config_min_weight, |w| w.max(config_min_weight))
    }
}

/// Gives `config` the map settings `weights` was trained on; returns a note saying so when
/// that changed it (every command that serves a model calls this before it builds the
/// perception stage, and `Provider::new` refuses a model served on other maps).
pub fn configure_for(config: &mut Config, weights: &Path) -> Result<Option<String>, String> {
    let info = load_info(weights)?;
    let was = MapSettings::of(&config.perception);
    if was == info.maps {
        return Ok(None);
    }
    info.maps.apply(&mut config.perception);
    Ok(Some(format!(
        "{} was trained on maps with {}: served so (the config had {})",
        weights.display(),
        info.maps.describe(),
        was.describe()
    )))
}

fn unit_scale() -> f64 {
    1.0
}

/// `model.safetensors` -> `model.json`.
pub fn sidecar_path(weights: &Path) -> PathBuf {
    weights.with_extension("json")
}

pub fn save(model: &GmIpc, info: &ModelInfo, weights: &Path) -> Result<(), String> {
    let mut store = SafetensorsStore::from_bytes(None);
    model.save_into(&mut store).map_err(|e| format!("cannot serialize the model: {e}"))?;
    let bytes = store.get_bytes().map_err(|e| format!("cannot serialize the model: {e}"))?;
    write_atomic(weights, &bytes).map_err(|e| format!("cannot write {}: {e}", weights.display()))?;
    save_info(info, weights)
}

/// Rewrites only the sidecar of `weights` (a new calibration), atomically.
pub fn save_info(info: &ModelInfo, weights: &Path) -> Result<(), String> {
    let json = serde_json::to_string_pretty(info).map_err(|e| e.to_string())?;
    let side = sidecar_path(weights);
    write_atomic(&side, json.as_bytes()).map_err(|e| format!("cannot write {}: {e}", side.display()))
}

/// The sidecar of a weights file, refused unless the model is of architecture `arch` (a file
/// to start training from).
pub fn load_info_for(weights: &Path, arch: &Architecture) -> Result<ModelInfo, String> {
    let info = load_info(weights)?;
    if info.architecture != *arch {
        return Err(format!(
            "{} is a model of {:?}, not of the architecture asked for, {arch:?}: pass the flags it was trained with (components, head, slot inputs)",
            weights.display(),
            info.architecture
        ));
    }
    Ok(info)
}

/// The sidecar of a weights file, checked.
pub fn load_info(weights: &Path) -> Result<ModelInfo, String> {
    let side = sidecar_path(weights);
    let text = std::fs::read_to_string(&side)
        .map_err(|e| format!("cannot read the model sidecar {}: {e}", side.display()))?;
    let info: ModelInfo = serde_json::from_str(&text)
        .map_err(|e| format!("{} is not a gmipc model sidecar: {e}", side.display()))?;
    if info.format != FORMAT {
        return Err(format!("{}: format {:?}, this gmipc reads {FORMAT:?}", side.display(), info.format));
    }
    let a = info.architecture;
    if a.components == 0
        || a.components > shared_types::limits::K_MAX
        || a.grid == 0
        || a.grid % 16 != 0
        || a.fusion == 0
        || !(a.max_trace > 0.0 && a.max_trace.is_finite())
    {
        return Err(format!("{}: architecture {a:?} is not one this gmipc builds", side.display()));
    }
    if info.serve_weight.is_some_and(|w| !(0.0..1.0).contains(&w)) {
        return Err(format!("{}: serve_weight {:?} must lie in [0, 1)", side.display(), info.serve_weight));
    }
    if !(info.cov_scale.is_finite() && info.cov_scale > 0.0 && info.cov_scale <= 1e4) {
        return Err(format!(
            "{}: cov_scale {} is not a positive finite factor",
            side.display(),
            info.cov_scale
        ));
    }
    Ok(info)
}

pub fn load(weights: &Path, device: &Device) -> Result<(GmIpc, ModelInfo), String> {
    let info = load_info(weights)?;
    let a = info.architecture;
    let bytes = std::fs::read(weights).map_err(|e| format!("cannot read {}: {e}", weights.display()))?;
    // A fresh module each time: a failed load may have applied part of the file. Tensor names
    // carry the head (`Slots.input.weight`); files of sessions 1-4 have the attention head's
    // names without it (`conv1.weight`), so those are tried second.
    let attempt = |skip: bool| {
        let mut model = GmIpc::new(&a, device);
        let store = &mut SafetensorsStore::from_bytes(Some(bytes.clone())).skip_enum_variants(skip);
        match model.load_from(store) {
            Ok(r) if r.missing.is_empty() && r.errors.is_empty() => Ok(model),
            Ok(r) => Err(format!("{}: missing {:?}, errors {:?}", weights.display(), r.missing, r.errors)),
            Err(e) => Err(format!("{} is not a GM-IPC model of {a:?}: {e}", weights.display())),
        }
    };
    let model = match attempt(false) {
        Ok(m) => m,
        Err(e) if a.head == crate::model::Head::Attention => attempt(true).map_err(|_| e)?,
        Err(e) => return Err(e),
    };
    Ok((model, info))
}
