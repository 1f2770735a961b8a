//! The SIMT cost model: what the switched scheme would cost on a GPU whose
//! warps run `W` lanes in lockstep, measured on the CPU. Each lane runs the
//! scalar scheme ([`lane_step`]) with a sink that counts its field
//! evaluations; lanes are grouped into warps in the order the wgpu backend
//! gives them to threads, and a warp pays, at every step, for the lane that
//! evaluated the field most often while the others wait.
//!
//! The model counts field evaluations only: not the arithmetic of locating
//! an event on the interpolant, not memory traffic, not the cost of the
//! branches themselves. It predicts how much of a warp's work is useful,
//! not how fast a particular GPU runs.

use super::scheme::{initial_sign, lane_step, runaway, EventSink, PhaseTable, RK4_EVALS};
use super::{cpu, gpu, Job, Precision};
use crate::core::model::{Backlash, BacklashLaw, Cubic, Deadzone};
use crate::core::real::Real;
use rayon::prelude::*;
use serde::Serialize;

/// Lanes of a warp on NVIDIA GPUs (AMD's wavefronts have 32 or 64).
pub const DEFAULT_WARP: usize = 32;

/// What the warps of a job cost, in field evaluations.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct WarpCost {
    /// Lanes per warp.
    pub warp: usize,
    /// Steps taken by real lanes.
    pub lane_steps: u64,
    /// Steps taken by warps (a warp takes a step when its lanes do).
    pub warp_steps: u64,
    /// Field evaluations by real lanes.
    pub evals: u64,
    /// Events located by real lanes.
    pub events: u64,
    /// The sum over warp-steps of the most evaluations one lane made.
    pub warp_cost: u64,
    /// Warp-steps whose lanes did not all make the same evaluations.
    pub divergent_steps: u64,
}

impl WarpCost {
    pub fn new(warp: usize) -> Self {
        Self {
            warp,
            ..Self::default()
        }
    }

    /// Adds one step of one warp, given each of its real lanes' field
    /// evaluations and events (a warp's missing lanes idle at no cost).
    pub(crate) fn add_step(&mut self, lanes: &[(u32, u32)]) {
        let most = lanes.iter().map(|l| l.0).max().unwrap_or(0);
        let least = lanes.iter().map(|l| l.0).min().unwrap_or(0);
        self.lane_steps += lanes.len() as u64;
        self.warp_steps += 1;
        self.evals += lanes.iter().map(|l| l.0 as u64).sum::<u64>();
        self.events += lanes.iter().map(|l| l.1 as u64).sum::<u64>();
        self.warp_cost += most as u64;
        self.divergent_steps += (most != least) as u64;
    }

    /// Sums two tallies of the same warp size.
    pub fn merge(mut self, other: WarpCost) -> WarpCost {
        self.lane_steps += other.lane_steps;
        self.warp_steps += other.warp_steps;
        self.evals += other.evals;
        self.events += other.events;
        self.warp_cost += other.warp_cost;
        self.divergent_steps += other.divergent_steps;
        self
    }

    /// Mean field evaluations per lane-step (4 without events).
    pub(crate) fn evals_per_lane_step(&self) -> f64 {
        self.evals as f64 / self.lane_steps as f64
    }

    /// Events per lane-step.
    pub(crate) fn events_per_lane_step(&self) -> f64 {
        self.events as f64 / self.lane_steps as f64
    }

    /// Field evaluations an event adds to its step.
    pub(crate) fn evals_per_event(&self) -> f64 {
        (self.evals - RK4_EVALS as u64 * self.lane_steps) as f64 / self.events.max(1) as f64
    }

    /// Useful lane-steps (one RK4 step each) over what the warps paid for:
    /// useful evaluations / (W x warp cost).
    pub(crate) fn lane_efficiency(&self) -> f64 {
        (RK4_EVALS as u64 * self.lane_steps) as f64 / (self.warp as f64 * self.warp_cost as f64)
    }

    /// The share of warp-steps with a lane that does more than another.
    pub(crate) fn divergent_share(&self) -> f64 {
        self.divergent_steps as f64 / self.warp_steps as f64
    }
}

/// The model's report for one job.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SimtReport {
    pub precision: Precision,
    #[serde(flatten)]
    pub cost: WarpCost,
    pub evals_per_lane_step: f64,
    pub events_per_lane_step: f64,
    pub evals_per_event: f64,
    pub lane_efficiency: f64,
    pub divergent_share: f64,
}

/// Counts one lane's field evaluations and events during one step.
#[derive(Default)]
struct Counter {
    evals: u32,
    events: u32,
}

impl<R> EventSink<R> for Counter {
    fn arrival(&mut self, _: R, _: [R; 3], _: R) {}
    fn stick_exit(&mut self, _: R) {}
    fn field_evals(&mut self, n: u32) {
        self.evals += n;
    }
    fn event(&mut self) {
        self.events += 1;
    }
}

/// Runs the model on a job, with warps of `warp` lanes in the wgpu
/// backend's thread order.
pub fn simulate(job: &Job, precision: Precision, warp: usize) -> SimtReport {
    let warp = warp.max(1);
    let cost = match (precision, job.backlash) {
        (Precision::F32, Backlash::Cubic) => simulate_law::<f32, Cubic>(job, warp),
        (Precision::F32, Backlash::Deadzone) => simulate_law::<f32, Deadzone>(job, warp),
        (Precision::F64, Backlash::Cubic) => simulate_law::<f64, Cubic>(job, warp),
        (Precision::F64, Backlash::Deadzone) => simulate_law::<f64, Deadzone>(job, warp),
    };
    SimtReport {
        precision,
        cost,
        evals_per_lane_step: cost.evals_per_lane_step(),
        events_per_lane_step: cost.events_per_lane_step(),
        evals_per_event: cost.evals_per_event(),
        lane_efficiency: cost.lane_efficiency(),
        divergent_share: cost.divergent_share(),
    }
}

fn simulate_law<R: Real, B: BacklashLaw>(job: &Job, warp: usize) -> WarpCost {
    let order = job.lane_order(gpu::LANE_TILE);
    let phases = PhaseTable::<R>::new(job.steps_per_period);
    order
        .par_chunks(warp)
        .map(|lanes| cpu::with_fma(|| warp_cost::<R, B>(job, lanes, &phases, warp)))
        .reduce(|| WarpCost::new(warp), WarpCost::merge)
}

/// The cost of one warp: its lanes' scalar steps, counted.
#[inline(always)]
fn warp_cost<R: Real, B: BacklashLaw>(
    job: &Job,
    lanes: &[usize],
    phases: &PhaseTable<R>,
    warp: usize,
) -> WarpCost {
    let n = job.steps_per_period as u64;
    let coeffs: Vec<_> = lanes
        .iter()
        .map(|&k| job.instances[k].coeffs::<R>())
        .collect();
    let h: Vec<R> = lanes
        .iter()
        .map(|&k| R::from_f64(job.instances[k].period() / n as f64))
        .collect();
    let x0: Vec<[R; 3]> = lanes
        .iter()
        .map(|&k| job.x0_of(k).map(R::from_f64))
        .collect();
    let mut x = x0.clone();
    let mut s: Vec<R> = (0..lanes.len())
        .map(|l| initial_sign::<R, B>(&coeffs[l], x0[l]))
        .collect();
    let mut cost = WarpCost::new(warp);
    let mut step = vec![(0, 0); lanes.len()];
    for k in 0..job.total_steps() {
        let phase = phases.phase((k % n) as usize);
        for l in 0..lanes.len() {
            let mut count = Counter::default();
            let out = lane_step::<R, B>(
                &coeffs[l],
                &phase,
                h[l],
                x[l],
                s[l],
                job.event_cap,
                &mut count,
            );
            (x[l], s[l]) = (out.x, out.s);
            step[l] = (count.evals, count.events);
            if runaway(x[l]) {
                (x[l], s[l]) = (x0[l], R::ONE);
            }
        }
        cost.add_step(&step);
    }
    cost
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_lane_with_an_event_costs_the_warp_its_evaluations() {
        let mut c = WarpCost::new(32);
        let mut lanes = vec![(4, 0); 32];
        lanes[7] = (13, 1);
        c.add_step(&lanes);
        c.add_step(&[(4, 0); 32]);
        assert_eq!(c.warp_cost, 13 + 4);
        assert_eq!(c.lane_steps, 64);
        assert_eq!(c.divergent_steps, 1);
        assert_eq!(c.evals_per_event(), 9.0);
        assert!((c.lane_efficiency() - 4.0 * 64.0 / (32.0 * 17.0)).abs() < 1e-15);
        assert!((c.divergent_share() - 0.5).abs() < 1e-15);
    }

    #[test]
    fn a_partial_warp_pays_for_its_idle_slots() {
        let mut c = WarpCost::new(32);
        c.add_step(&[(4, 0); 16]);
        assert_eq!(c.divergent_steps, 0);
        assert!((c.lane_efficiency() - 0.5).abs() < 1e-15);
    }
}
