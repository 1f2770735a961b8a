//! `slidemap reproduce`: regenerates every figure of the paper (Figs. 6–12)
//! and the default map into one folder, with index.md, boundaries.csv and
//! run.json ([`slidemap::study::paper`]).

use super::{report, BackendArgs, Bar, FigureArgs, OutputArgs};
use anyhow::Result;
use clap::Args;
use slidemap::study::paper::{self, ReproduceConfig};

#[derive(Debug, Clone, Args)]
pub struct ReproduceArgs {
    /// Reduced resolution (61-point diagrams, a 48 x 48 map), for CI.
    #[arg(long)]
    pub quick: bool,
    #[command(flatten)]
    pub device: BackendArgs,
    #[command(flatten)]
    pub figures: FigureArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

pub fn run(a: ReproduceArgs) -> Result<()> {
    let config = ReproduceConfig {
        quick: a.quick,
        device: a.device.device(),
        figures: a.figures.style(),
        out: a.output.dir("out/reproduce"),
    };
    let started = std::time::Instant::now();
    let done = paper::run(&config, &Bar::default())?;
    report(a.output.json, &done, || {
        let agreeing = done.verdicts.iter().filter(|v| v.agrees).count();
        println!(
            "reproduced the paper's figures in {:.1} s: {agreeing} of {} claims agree; see {}",
            started.elapsed().as_secs_f64(),
            done.verdicts.len(),
            config.out.join("index.md").display()
        );
        for v in done.verdicts.iter().filter(|v| !v.agrees) {
            println!("  {} differs from the paper", v.figure);
        }
    })
}
