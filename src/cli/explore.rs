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
    if !a.host.is_loopback() {
        eprintln!("slidemap: listening on {}: any machine that can reach it and knows the token can drive it", a.host);
    }
    if !a.no_open {
        open_browser(&url);
    }
    explorer.serve(8, &AtomicBool::new(false));
    Ok(())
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
