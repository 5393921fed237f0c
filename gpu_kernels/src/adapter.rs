//! Adapter selection: a hardware GPU, a software Vulkan adapter (Mesa lavapipe), or the CPU
//! reference, by policy.

use core::fmt;

use shared_types::config::ComputePolicy;

use crate::gpu::Gpu;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AdapterKind {
    /// A discrete, integrated or virtual GPU.
    HardwareGpu,
    /// A software rasterizer exposed as a Vulkan device (llvmpipe).
    Software,
    /// The kernels' CPU reference implementations, no wgpu at all.
    CpuReference,
}

impl AdapterKind {
    pub fn as_str(self) -> &'static str {
        match self {
            AdapterKind::HardwareGpu => "gpu",
            AdapterKind::Software => "software",
            AdapterKind::CpuReference => "cpu",
        }
    }
}

/// What a context runs on, for logs, `gmipc info` and run summaries.
#[derive(Debug, Clone, PartialEq)]
pub struct AdapterReport {
    pub policy: ComputePolicy,
    pub kind: AdapterKind,
    pub name: String,
    pub backend: String,
    pub driver: String,
    /// Set when `auto` had to fall back to the CPU reference.
    pub warning: Option<String>,
}

impl fmt::Display for AdapterReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({}; backend {}; driver {})", self.name, self.kind.as_str(), self.backend, self.driver)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct ComputeError(pub String);

impl fmt::Display for ComputeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ComputeError {}

/// `GMIPC_COMPUTE` if set (an unknown value is an error naming it), else `default`.
pub fn policy_from_env(default: ComputePolicy) -> Result<ComputePolicy, ComputeError> {
    match std::env::var("GMIPC_COMPUTE") {
        Err(_) => Ok(default),
        Ok(v) if v.trim().is_empty() => Ok(default),
        Ok(v) => ComputePolicy::parse(&v).ok_or_else(|| {
            ComputeError(format!("GMIPC_COMPUTE={v:?} is not one of auto, gpu, software, cpu"))
        }),
    }
}

/// The compute context every kernel runs in.
pub struct Compute {
    pub(crate) gpu: Option<Gpu>,
    report: AdapterReport,
}

impl Compute {
    /// Picks an adapter by `policy`.
    pub fn new(policy: ComputePolicy) -> Result<Self, ComputeError> {
        if policy == ComputePolicy::Cpu {
            return Ok(Self::cpu(policy, None));
        }
        let adapters = Gpu::adapters();
        let pick = |kind| adapters.iter().find(|(k, _)| *k == kind).map(|(_, a)| a.clone());
        let found = || {
            if adapters.is_empty() {
                "none".to_owned()
            } else {
                adapters
                    .iter()
                    .map(|(k, a)| format!("{} ({})", a.get_info().name, k.as_str()))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        };
        let chosen = match policy {
            ComputePolicy::Gpu => Some(pick(AdapterKind::HardwareGpu).ok_or_else(|| {
                ComputeError(format!(
                    "compute policy gpu: no hardware GPU adapter found (adapters: {}); use auto or software",
                    found()
                ))
            })?),
            ComputePolicy::Software => Some(pick(AdapterKind::Software).ok_or_else(|| {
                ComputeError(format!(
                    "compute policy software: no software Vulkan adapter found (adapters: {}); \
                     install Mesa lavapipe (Debian package mesa-vulkan-drivers)",
                    found()
                ))
            })?),
            _ => pick(AdapterKind::HardwareGpu).or_else(|| pick(AdapterKind::Software)),
        };
        let Some(adapter) = chosen else {
            let warning = format!(
                "no GPU or software Vulkan adapter found (adapters: {}); kernels run on the CPU reference",
                found()
            );
            return Ok(Self::cpu(policy, Some(warning)));
        };
        let kind = if adapters
            .iter()
            .any(|(k, a)| *k == AdapterKind::HardwareGpu && a.get_info() == adapter.get_info())
        {
            AdapterKind::HardwareGpu
        } else {
            AdapterKind::Software
        };
        let info = adapter.get_info();
        let gpu = Gpu::open(adapter).map_err(ComputeError)?;
        let report = AdapterReport {
            policy,
            kind,
            name: info.name,
            backend: format!("{:?}", info.backend),
            driver: format!("{} {}", info.driver, info.driver_info).trim().to_owned(),
            warning: None,
        };
        Ok(Self { gpu: Some(gpu), report })
    }

    /// `GMIPC_COMPUTE` if set, else `default` (usually the config's `compute.adapter`).
    pub fn from_env(default: ComputePolicy) -> Result<Self, ComputeError> {
        Self::new(policy_from_env(default)?)
    }

    fn cpu(policy: ComputePolicy, warning: Option<String>) -> Self {
        let report = AdapterReport {
            policy,
            kind: AdapterKind::CpuReference,
            name: "CPU reference".to_owned(),
            backend: "none".to_owned(),
            driver: "none".to_owned(),
            warning,
        };
        Self { gpu: None, report }
    }

    pub fn report(&self) -> &AdapterReport {
        &self.report
    }

    pub fn kind(&self) -> AdapterKind {
        self.report.kind
    }
}
