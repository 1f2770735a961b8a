//! Running a backend over many instances in bounded chunks, with a
//! progress bar.

use crate::core::model::{Backlash, Params};
use crate::core::observe::{Horizon, Observables};
use crate::ensemble::{Backend, GridRows, Job};
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;

/// Instances per backend call: bounds the host memory of parameters and
/// device buffers whatever the grid size.
pub const CHUNK: usize = 1 << 18;

/// A progress bar on stderr, hidden when stderr is not a terminal.
pub fn progress_bar(total: u64, what: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {percent}% {elapsed_precise} eta {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// Runs `backend` over every instance of `instances` (by index), chunk by
/// chunk; `grid_width` says, for a grid stored row by row, how many cells
/// a row has (the backends then run it in tiles); with `lyapunov` every
/// instance also gets its Lyapunov spectrum.
#[allow(clippy::too_many_arguments)]
pub fn run_instances(
    backend: &dyn Backend,
    count: usize,
    instance: impl Fn(usize) -> Params,
    x0: &(dyn Fn(usize) -> [f64; 3] + Sync),
    backlash: Backlash,
    horizon: Horizon,
    steps_per_period: u32,
    event_cap: u32,
    lyapunov: bool,
    grid_width: Option<usize>,
    pb: &ProgressBar,
) -> Result<Vec<Observables>> {
    let mut out = Vec::with_capacity(count);
    let mut start = 0;
    while start < count {
        let end = (start + CHUNK).min(count);
        let mut job = Job::new(
            (start..end).map(&instance).collect(),
            backlash,
            horizon,
            steps_per_period,
        )?;
        job.x0_each = Some((start..end).map(x0).collect());
        job.event_cap = event_cap;
        job.lyapunov = lyapunov;
        job.grid = grid_width.map(|nx| GridRows { nx, first: start });
        out.extend(backend.run(&job, &|n| pb.inc(n))?);
        start = end;
    }
    Ok(out)
}
