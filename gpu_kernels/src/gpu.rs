//! The wgpu device and the pipelines built on it.

use std::sync::mpsc::channel;
use std::sync::{Arc, Mutex};

use crate::adapter::AdapterKind;
use crate::raster::RasterPipeline;
use crate::union_area::AreaPipeline;

pub(crate) struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub raster: Option<RasterPipeline>,
    pub area: Option<AreaPipeline>,
    /// wgpu reports validation and out-of-memory errors through a callback whose default
    /// panics; this one keeps the first error so the kernel call can return it instead.
    pub errors: Arc<Mutex<Option<String>>>,
}

impl Gpu {
    /// Every adapter wgpu can see, classified.
    pub fn adapters() -> Vec<(AdapterKind, wgpu::Adapter)> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::VULKAN,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
        adapters
            .into_iter()
            .map(|a| {
                let kind = match a.get_info().device_type {
                    wgpu::DeviceType::DiscreteGpu
                    | wgpu::DeviceType::IntegratedGpu
                    | wgpu::DeviceType::VirtualGpu => AdapterKind::HardwareGpu,
                    wgpu::DeviceType::Cpu | wgpu::DeviceType::Other => AdapterKind::Software,
                };
                (kind, a)
            })
            .collect()
    }

    pub fn open(adapter: wgpu::Adapter) -> Result<Self, String> {
        let name = adapter.get_info().name;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("gmipc compute"),
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| format!("cannot open compute device on adapter {name}: {e}"))?;
        let errors = Arc::new(Mutex::new(None));
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let mut slot = sink.lock().unwrap_or_else(|p| p.into_inner());
            slot.get_or_insert_with(|| e.to_string().split_whitespace().collect::<Vec<_>>().join(" "));
        }));
        Ok(Self { device, queue, raster: None, area: None, errors })
    }

    /// The first device error since the last call, if any.
    pub fn take_error(&self) -> Option<String> {
        self.errors.lock().unwrap_or_else(|p| p.into_inner()).take()
    }
}

/// Submits `encoder` after a copy of `size` bytes of `src` into `staging`, waits, and returns
/// those bytes.
pub(crate) fn read_back(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    mut encoder: wgpu::CommandEncoder,
    src: &wgpu::Buffer,
    staging: &wgpu::Buffer,
    size: u64,
) -> Result<Vec<u8>, String> {
    encoder.copy_buffer_to_buffer(src, 0, staging, 0, size);
    queue.submit([encoder.finish()]);
    let slice = staging.slice(..size);
    let (tx, rx) = channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| format!("device poll failed: {e}"))?;
    rx.recv()
        .map_err(|_| "buffer map callback never ran".to_owned())?
        .map_err(|e| format!("cannot map the result buffer: {e}"))?;
    let bytes =
        slice.get_mapped_range().map_err(|e| format!("cannot read the result buffer: {e:?}"))?.to_vec();
    staging.unmap();
    Ok(bytes)
}

/// A compute pipeline of the WGSL `source` (entry point `main`) whose bind group 0 holds one
/// buffer per entry of `buffers`, binding i of type `buffers[i]`; also that group's layout.
pub(crate) fn compute_pipeline(
    device: &wgpu::Device,
    label: &str,
    source: &str,
    buffers: &[wgpu::BufferBindingType],
) -> (wgpu::ComputePipeline, wgpu::BindGroupLayout) {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let entries: Vec<_> = buffers
        .iter()
        .enumerate()
        .map(|(binding, &ty)| wgpu::BindGroupLayoutEntry {
            binding: binding as u32,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
            count: None,
        })
        .collect();
    let layout = device
        .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(label), entries: &entries });
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: Some(&pipeline_layout),
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    (pipeline, layout)
}
