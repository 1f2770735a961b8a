//! `slidemap explore`: a map folder (or, without one, the paper's map or
//! a model file's, computed first) on a local web page, served until
//! Ctrl-C ([`slidemap::explore`]).

use super::{axis_arg, width_arg, BackendArgs, Bar, EnsembleArgs};
use anyhow::Result;
use clap::Args;
use slidemap::explore::{ExploreConfig, Explorer};
use slidemap::{FigureStyle, SweepConfig};
use std::io::Write;
use std::net::IpAddr;
use std::path::PathBuf;

#[derive(Debug, Clone, Args)]
pub struct ExploreArgs {
    /// A map folder written by `slidemap sweep` (`--model` included) or
    /// `merge` (default: the paper's map, or with --model a model file's,
    /// computed first, in memory).
    pub dir: Option<PathBuf>,
    /// Without a folder: the map's x axis, NAME=START:END:COUNT (default
    /// fs=0:3:256; with --model, required).
    #[arg(long, conflicts_with = "dir")]
    pub x: Option<String>,
    /// Without a folder: the map's y axis (default f0=2:5:256).
    #[arg(long, conflicts_with = "dir")]
    pub y: Option<String>,
    #[command(flatten)]
    pub model: super::model::ModelMapArgs,
    #[command(flatten)]
    pub ensemble: EnsembleArgs,
    /// Draw the boundary points of a `slidemap boundary` result over the
    /// maps (its folder, or its boundary.csv).
    #[arg(long, value_name = "DIR")]
    pub boundary: Option<PathBuf>,
    /// The address to listen on; other machines reach the page only if
    /// this is not a loopback address (the token is then its only guard).
    #[arg(long, default_value = slidemap::study::defaults::HOST)]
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

pub fn run(mut a: ExploreArgs) -> Result<()> {
    let mut model = None;
    if let Some(text) = &a.model.file {
        if a.dir.is_some() {
            anyhow::bail!("--model computes a map; a folder is a map already (its model is the one kept in its run.json)");
        }
        let backlash = &mut a.ensemble.model.backlash;
        if let Some(system) = super::model::engine(text, backlash, a.model.run_time())? {
            model = Some(super::model::explore_config(&a, system)?);
        }
    }
    // The paper's map, unless a model's is computed instead.
    let sweep = match &model {
        Some(_) => SweepConfig::default(),
        None => SweepConfig {
            x: axis_arg(a.x.as_deref().unwrap_or("fs=0:3:256"), "--x")?,
            y: axis_arg(a.y.as_deref().unwrap_or("f0=2:5:256"), "--y")?,
            ensemble: a.ensemble.ensemble()?,
            device: a.backend.device(),
            ..SweepConfig::default()
        },
    };
    let config = ExploreConfig {
        dir: a.dir.clone(),
        sweep,
        model,
        boundary: a.boundary.clone(),
        host: a.host,
        port: a.port,
        figures: FigureStyle {
            width_px: a.figure_width,
            ..FigureStyle::default()
        },
        memory: a.memory,
    };
    match (&a.dir, &config.model) {
        (Some(_), _) => {}
        (None, Some(m)) => eprintln!(
            "slidemap: computing the map of the model '{}' ({} x {}) first",
            m.model.system.id, m.x.name, m.y.name
        ),
        (None, None) => eprintln!(
            "slidemap: no map folder given: computing the paper's map ({} x {}, {} x {}) first",
            config.sweep.x.name, config.sweep.y.name, config.sweep.x.count, config.sweep.y.count
        ),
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
    // Ctrl-C stops the server.
    explorer.serve(8, super::interrupt_flag());
    eprintln!("slidemap: the page was stopped (Ctrl-C)");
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
