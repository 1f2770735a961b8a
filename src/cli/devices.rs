//! `slidemap devices`: the GPU adapters wgpu sees, with their index (what
//! `--adapter INDEX` counts), backend, type and f64 support.

use anyhow::Result;
use clap::Args;
use slidemap::ensemble::gpu::adapters;

#[derive(Debug, Clone, Args)]
pub struct DevicesArgs {
    /// Print the list as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: DevicesArgs) -> Result<()> {
    let list = adapters();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&list)?);
        return Ok(());
    }
    if list.is_empty() {
        println!("no GPU adapter found (install a Vulkan driver, e.g. mesa-vulkan-drivers)");
        return Ok(());
    }
    println!(
        "{:<6} {:<8} {:<14} {:<4} name (driver)",
        "index", "backend", "type", "f64"
    );
    for d in &list {
        println!(
            "{:<6} {:<8} {:<14} {:<4} {} ({})",
            d.index,
            d.backend,
            d.device_type,
            if d.f64 { "yes" } else { "no" },
            d.name,
            d.driver
        );
    }
    Ok(())
}
