//! The SIMT cost model on a hand-made warp: one lane meets one known event
//! and 31 meet none, in a model whose solution is known in closed form.

use slidemap::core::model::{Backlash, Params};
use slidemap::core::observe::Horizon;
use slidemap::ensemble::simt::{simulate, DEFAULT_WARP};
use slidemap::ensemble::{Backend, GridRows, Job, Precision};

/// In [`Params::linear_ramp`], x2 grows at f0 = 0.5 from 0 and, off Sigma
/// in Omega1, x3 at fs + x2. From x3 = 10 - d the lane meets Sigma (x3 = 10) after
/// about d, and sticks there until K2 = x2 - fs reaches 0 at t = 2: longer
/// than the one period (2 pi / 10) the job runs.
fn one_event_warp() -> Job {
    let p = Params::linear_ramp();
    let horizon = Horizon {
        transient_periods: 0,
        window_periods: 1,
    };
    let mut job = Job::new(vec![p; DEFAULT_WARP], Backlash::Cubic, horizon, 64).unwrap();
    // Lane 7 starts 0.003 below Sigma, a third of its first step away; the
    // others start at x3 = 0 and reach about 0.7 in the period.
    let mut x0 = vec![[0.0, 0.0, 0.0]; DEFAULT_WARP];
    x0[7] = [0.0, 0.0, 10.0 - 0.003];
    job.x0_each = Some(x0);
    job.grid = Some(GridRows {
        nx: DEFAULT_WARP,
        first: 0,
    });
    job
}

#[test]
fn one_lane_with_one_event_costs_the_warp_one_event() {
    let job = one_event_warp();
    // The backend agrees that only lane 7 touches Sigma, and that it sticks.
    let obs = slidemap::ensemble::cpu::CpuBackend {
        precision: Precision::F64,
    }
    .run(&job, &|_| {})
    .unwrap();
    for (l, o) in obs.iter().enumerate() {
        assert_eq!(o.duty > 0.9, l == 7, "lane {l}: duty {}", o.duty);
    }
    for precision in [Precision::F32, Precision::F64] {
        let m = simulate(&job, precision, DEFAULT_WARP);
        let steps = 64u64;
        assert_eq!(m.cost.lane_steps, 32 * steps);
        assert_eq!(m.cost.warp_steps, steps);
        assert_eq!(m.cost.events, 1);
        // The event adds one partial RK4 step, 4 evaluations, to one step
        // of one lane, and the whole warp waits for it.
        assert_eq!(m.cost.evals, 4 * 32 * steps + 4);
        assert_eq!(m.cost.warp_cost, 4 * steps + 4);
        assert_eq!(m.cost.divergent_steps, 1);
        let expected = (4 * 32 * steps) as f64 / (32 * (4 * steps + 4)) as f64;
        assert!((m.lane_efficiency - expected).abs() < 1e-12);
        assert_eq!(m.evals_per_event, 4.0);
    }
}

#[test]
fn warps_follow_the_gpu_tiles() {
    // A 16 x 4 grid: a warp of 32 holds one 8 x 4 tile, so the left half of
    // the grid fills the first warp. One event at cell (2, 1), in the left
    // half, leaves the second warp uniform.
    let mut job = one_event_warp();
    let p = job.instances[0];
    job.instances = vec![p; 64];
    let mut x0 = vec![[0.0, 0.0, 0.0]; 64];
    x0[16 + 2] = [0.0, 0.0, 10.0 - 0.003];
    job.x0_each = Some(x0);
    job.grid = Some(GridRows { nx: 16, first: 0 });
    let m = simulate(&job, Precision::F64, DEFAULT_WARP);
    assert_eq!(m.cost.warp_steps, 2 * 64);
    assert_eq!(m.cost.warp_cost, 2 * 4 * 64 + 4);
    // With warps of 64 both halves share one warp and it still pays once.
    let m = simulate(&job, Precision::F64, 64);
    assert_eq!(m.cost.warp_cost, 4 * 64 + 4);
}
