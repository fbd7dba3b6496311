//! The wgpu adapter outside Bevy: finding one before Bevy starts (Bevy panics without one),
//! and why no GPU result came back.

/// Why no GPU frame was produced.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter found ({0})")]
    NoAdapter(String),
    #[error("{0}")]
    Failed(String),
}

/// Checks for a wgpu adapter before starting Bevy (which would panic without one).
pub fn find_adapter() -> Result<String, GpuError> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::from_env().unwrap_or(wgpu::Backends::VULKAN),
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let adapter = bevy::tasks::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).map_err(|e| GpuError::NoAdapter(e.to_string()))?;
    Ok(adapter.get_info().name)
}
