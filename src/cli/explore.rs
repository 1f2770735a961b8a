//! `slidemap explore`: a map folder (or, without one, the paper's map,
//! computed first) on a local web page, served until Ctrl-C
//! ([`slidemap::explore`]).

use super::{width_arg, BackendArgs, Bar};
use anyhow::Result;
use clap::Args;
use slidemap::explore::{ExploreConfig, Explorer};
use slidemap::{FigureStyle, SweepConfig};
use std::io::Write;
use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

#[derive(Debug, Clone, Args)]
pub struct ExploreArgs {
    /// A map folder written by `slidemap sweep` or `merge` (default: the
    /// paper's map, computed first, in memory).
    pub dir: Option<PathBuf>,
    /// Draw the boundary points of a `slidemap boundary` result over the
    /// maps (its folder, or its boundary.csv).
    #[arg(long, value_name = "DIR")]
    pub boundary: Option<PathBuf>,
    /// The address to listen on; other machines reach the page only if
    /// this is not a loopback address (the token is then its only guard).
    #[arg(long, default_value = "127.0.0.1")]
    pub host: IpAddr,
    /// The port (default: the first free of 8750 to 8759; 0: any free one).
    #[arg(long)]
    pub port: Option<u16>,
    /// Print the page's address, and open no browser.
    #[arg(long)]
    pub no_open: bool,
    /// The memory the page's maps may take, zooms and what their answers
    /// are built in together (4G, 512M; default: 4G, or half of what the
    /// machine has available if that is less); a zoom past it is refused,
    /// and older zooms are let go to make room.
    #[arg(long, value_name = "SIZE", value_parser = memory_arg)]
    pub memory: Option<u64>,
    /// Width of the figures the page exports (3.5in, 1050px).
    #[arg(long, default_value = "3.5in", value_parser = width_arg)]
    pub figure_width: u32,
    #[command(flatten)]
    pub backend: BackendArgs,
}

pub fn run(a: ExploreArgs) -> Result<()> {
    let config = ExploreConfig {
        dir: a.dir.clone(),
        sweep: SweepConfig {
            device: a.backend.device(),
            ..SweepConfig::default()
        },
        boundary: a.boundary.clone(),
        host: a.host,
        port: a.port,
        figures: FigureStyle {
            width_px: a.figure_width,
            ..FigureStyle::default()
        },
        memory: a.memory,
    };
    if a.dir.is_none() {
        eprintln!(
            "slidemap: no map folder given: computing the paper's map (fs x f0, 256 x 256) first"
        );
    }
    let explorer = Explorer::open(&config, &Bar::default())?;
    let url = explorer.url().to_string();
    // The address alone on stdout, for scripts; the rest on stderr.
    println!("{url}");
    std::io::stdout().flush()?;
    eprintln!("slidemap: serving the page at {url} (Ctrl-C stops it)");
    if let Some(warning) = explorer.exposure() {
        eprintln!("slidemap: {warning}");
    }
    if !a.no_open {
        open_browser(&url);
    }
    explorer.serve(8, &AtomicBool::new(false));
    Ok(())
}

/// A size in bytes as `4G`, `512M`, `64K` (powers of 1024) or bytes.
fn memory_arg(text: &str) -> std::result::Result<u64, String> {
    let t = text.trim();
    let (number, unit) = match t.char_indices().find(|(_, c)| c.is_ascii_alphabetic()) {
        Some((i, _)) => t.split_at(i),
        None => (t, ""),
    };
    let scale: u64 = match unit
        .to_ascii_uppercase()
        .trim_end_matches("IB")
        .trim_end_matches('B')
    {
        "" => 1,
        "K" => 1 << 10,
        "M" => 1 << 20,
        "G" => 1 << 30,
        "T" => 1 << 40,
        _ => return Err(format!("'{text}' must look like 4G, 512M or 64K")),
    };
    match number.trim().parse::<f64>() {
        Ok(v)
            if v.is_finite()
                && v * scale as f64 >= (16 << 20) as f64
                && v * (scale as f64) < 1e18 =>
        {
            Ok((v * scale as f64) as u64)
        }
        Ok(_) => Err(format!("'{text}' must be at least 16M")),
        Err(_) => Err(format!("'{text}' must look like 4G, 512M or 64K")),
    }
}

/// Opens `url` in the desktop's browser, where there is a desktop.
fn open_browser(url: &str) {
    let opener = if cfg!(target_os = "macos") {
        Some("open")
    } else if std::env::var_os("DISPLAY").is_some() || std::env::var_os("WAYLAND_DISPLAY").is_some()
    {
        Some("xdg-open")
    } else {
        None
    };
    let opened = opener.is_some_and(|o| {
        std::process::Command::new(o)
            .arg(url)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .is_ok()
    });
    if !opened {
        eprintln!("slidemap: no browser to open here; open the address above in one (over ssh: ssh -L PORT:127.0.0.1:PORT this-host)");
    }
}
