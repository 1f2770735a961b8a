//! `slidemap reproduce`: regenerates every figure of the paper (Figs. 6–12)
//! and the default map into one folder with [`slidemap::study::paper::reproduce`],
//! and writes index.md, boundaries.csv and run.json.

use super::{BackendArgs, OutputArgs};
use anyhow::Result;
use clap::Args;
use slidemap::io::export::write_bytes;
use slidemap::io::output::{Command, OutDir, RunInfo};
use std::time::Instant;

#[derive(Debug, Clone, Args)]
pub struct ReproduceArgs {
    /// Reduced resolution (61-point diagrams, a 48 x 48 map), for CI.
    #[arg(long)]
    pub quick: bool,
    #[command(flatten)]
    pub device: BackendArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

pub fn run(a: ReproduceArgs) -> Result<()> {
    let dir = a.output.dir("out/reproduce");
    let out = OutDir::create(&dir, Command::Reproduce)?;
    let work = out.path().to_path_buf();
    let backend = a.device.open()?;
    let started = Instant::now();
    let done = slidemap::study::paper::reproduce(backend.as_ref(), &work, a.quick)?;
    write_bytes(&work.join("index.md"), done.markdown.as_bytes())?;
    let seconds = started.elapsed().as_secs_f64();
    let agreeing = done.verdicts.iter().filter(|v| v.agrees).count();
    RunInfo::on_backend(
        serde_json::json!({ "quick": a.quick }),
        backend.as_ref(),
        seconds,
    )
    .finish(out, a.output.json, &done, || {
        println!(
            "reproduced the paper's figures in {:.1} s: {agreeing} of {} claims agree; see {}",
            seconds,
            done.verdicts.len(),
            dir.join("index.md").display()
        );
        for v in done.verdicts.iter().filter(|v| !v.agrees) {
            println!("  {} differs from the paper", v.figure);
        }
    })
}
