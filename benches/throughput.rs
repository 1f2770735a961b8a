//! Criterion benches.
//!
//! - `instance_steps`: instance-steps per second of each backend and
//!   precision at three grid sizes, so that scaling is visible.
//! - `regions`: the same for an event-free region of the map and for the
//!   default map, side by side, on every backend.
//! - `step_cost`: one scalar step (`lane_step`) from states where it meets
//!   an event and from states where it does not; their difference is the
//!   cost of one event on one lane.
//! - `block_event_pass`: one SIMD event pass of a 16-lane block with 4
//!   lanes meeting an event, next to one plain RK4 step of the block
//!   (compiled with AVX2 and FMA where the CPU has them, by
//!   `cpu::with_fma`, not as the AVX-512 copy the backend may pick).
//! - `reference`: one reference run (the paper's point, 40 + 20 periods,
//!   rtol 1e-10, each method's step cap) with each way the reference
//!   steps, Dormand–Prince and the Taylor series: the cost `boundary` pays
//!   per bracket end.
//!
//! - `model_files`: the paper's map on the built-in CPU backend next to
//!   the same map through its model file (`models/relative_rotation.toml`,
//!   read at run time, on the model files' CPU ensemble), and the three
//!   other shipped models on that ensemble.
//!
//! Horizons are short (20 periods of 64 steps) to keep a bench run to minutes.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use slidemap::core::model::{Backlash, Coeffs, Cubic, Params};
use slidemap::core::observe::Horizon;
use slidemap::ensemble::scheme::{initial_sign, lane_step, EventSink, PhaseTable, StepPhase};
use slidemap::ensemble::{gpu::GpuContext, GridRows, Job};
use slidemap::study::validate::available_backends;
use std::hint::black_box;
use std::time::Duration;

/// An n x n grid over fs in `fs` and f0 in `f0`.
fn region_job(n: usize, fs: (f64, f64), f0: (f64, f64)) -> Job {
    let base = Params::default();
    let mut instances = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let t = |k: usize, r: (f64, f64)| r.0 + (r.1 - r.0) * k as f64 / (n - 1) as f64;
            instances.push(Params {
                fs: t(i, fs),
                f0: t(j, f0),
                ..base
            });
        }
    }
    let horizon = Horizon {
        transient_periods: 10,
        window_periods: 10,
    };
    let mut job = Job::new(instances, Backlash::Cubic, horizon, 64).expect("valid job");
    job.grid = Some(GridRows { nx: n, first: 0 });
    job
}

/// The default map's region.
fn grid_job(n: usize) -> Job {
    region_job(n, (0.0, 3.0), (2.0, 5.0))
}

/// A region of the default map where no instance ever reaches Sigma.
fn event_free_job(n: usize) -> Job {
    region_job(n, (0.0, 0.3), (2.0, 2.5))
}

fn throughput(c: &mut Criterion) {
    let backends = available_backends(GpuContext::new().ok().flatten());
    let mut group = c.benchmark_group("instance_steps");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5))
        .warm_up_time(Duration::from_secs(1));
    for n in [32usize, 64, 128] {
        let job = grid_job(n);
        group.throughput(Throughput::Elements(job.instance_steps()));
        for b in &backends {
            b.run(&job, &|_| {}).expect("warm-up run"); // builds pipelines outside the timing
            group.bench_with_input(
                BenchmarkId::new(b.label(), format!("{n}x{n}")),
                &job,
                |bench, job| bench.iter(|| b.run(job, &|_| {}).expect("run")),
            );
        }
    }
    group.finish();
}

fn regions(c: &mut Criterion) {
    let backends = available_backends(GpuContext::new().ok().flatten());
    let mut group = c.benchmark_group("regions");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5))
        .warm_up_time(Duration::from_secs(1));
    for (name, job) in [
        ("event_free", event_free_job(64)),
        ("default_map", grid_job(64)),
    ] {
        group.throughput(Throughput::Elements(job.instance_steps()));
        for b in &backends {
            b.run(&job, &|_| {}).expect("warm-up run");
            group.bench_with_input(BenchmarkId::new(b.label(), name), &job, |bench, job| {
                bench.iter(|| b.run(job, &|_| {}).expect("run"))
            });
        }
    }
    group.finish();
}

/// Whether a step met an event.
#[derive(Default)]
struct Met(bool);

impl EventSink<f32> for Met {
    fn arrival(&mut self, _: f32, _: [f32; 3], _: f32) {}
    fn stick_exit(&mut self, _: f32) {}
    fn event(&mut self) {
        self.0 = true;
    }
}

/// A step's starting point: coefficients, phase, step, state and mode.
type StepStart = (Coeffs<f32>, StepPhase<f32>, f32, [f32; 3], f32);

/// Starting points of steps of a 16 x 16 default map, split by whether
/// the step meets an event, `count` of each at most.
fn step_starts(count: usize) -> (Vec<StepStart>, Vec<StepStart>) {
    let job = grid_job(16);
    let n = job.steps_per_period;
    let phases = PhaseTable::<f32>::new(n);
    let (mut with, mut without) = (Vec::new(), Vec::new());
    for p in &job.instances {
        let c = p.coeffs::<f32>();
        let h = (p.period() / n as f64) as f32;
        let mut x = [0.0f32; 3];
        let mut s = initial_sign::<f32, Cubic>(&c, x);
        for k in 0..job.total_steps() as usize {
            let kp = k % n as usize;
            let phase = phases.phase(kp);
            let mut met = Met::default();
            let out = lane_step::<f32, Cubic>(&c, &phase, h, x, s, 8, &mut met);
            if met.0 {
                if with.len() < count {
                    with.push((c, phase, h, x, s));
                }
            } else if k % 7 == 0 && without.len() < count {
                without.push((c, phase, h, x, s));
            }
            (x, s) = (out.x, out.s);
        }
    }
    (with, without)
}

fn step_cost(c: &mut Criterion) {
    let (with, without) = step_starts(4096);
    let mut group = c.benchmark_group("step_cost");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1));
    for (name, starts) in [("with_event", &with), ("without_event", &without)] {
        group.throughput(Throughput::Elements(starts.len() as u64));
        group.bench_function(BenchmarkId::new("cpu-f32-scalar", name), |bench| {
            bench.iter(|| {
                slidemap::ensemble::cpu::with_fma(|| {
                    for (c, phase, h, x, s) in starts.iter() {
                        black_box(lane_step::<f32, Cubic>(
                            c,
                            phase,
                            *h,
                            black_box(*x),
                            *s,
                            8,
                            &mut slidemap::ensemble::scheme::NoSink,
                        ));
                    }
                })
            })
        });
    }
    group.finish();
}

/// One SIMD event pass of a 16-lane block with 4 lanes meeting an event,
/// against one plain RK4 step of the block: the CPU's cost of an event.
fn block_event_pass(c: &mut Criterion) {
    use slidemap::core::model::CoeffLanes;
    use slidemap::ensemble::scheme::{rk4, switched_lanes, SwitchLanes};
    const L: usize = 16;
    let (with, _) = step_starts(L);
    let phase = with[0].1;
    let coeffs = CoeffLanes::<f32, L>::new(&std::array::from_fn(|l| with[l].0));
    let h: [f32; L] = std::array::from_fn(|l| with[l].2);
    let mut block = SwitchLanes::<f32, L>::default();
    for (l, &(c, _, h, x, s)) in with.iter().enumerate() {
        let (y, dense) = rk4::<f32, Cubic>(&c, x, s, h, phase.forcing);
        block.start(l, x, s, y, &dense);
        block.active[l] = l % 4 == 0;
    }
    let mut group = c.benchmark_group("block_event_pass");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1));
    group.bench_function("cpu-f32-4-of-16-lanes", |bench| {
        bench.iter(|| {
            slidemap::ensemble::cpu::with_fma(|| {
                let mut sw = black_box(block);
                switched_lanes::<f32, Cubic, L>(
                    &coeffs,
                    &phase,
                    &h,
                    &mut sw,
                    8,
                    &mut [slidemap::ensemble::scheme::NoSink; L],
                );
                black_box(sw)
            })
        })
    });
    group.bench_function("cpu-f32-plain-block-step", |bench| {
        bench.iter(|| {
            slidemap::ensemble::cpu::with_fma(|| {
                let x = black_box(block.x);
                let mut y = [[0.0f32; L]; 3];
                for l in 0..L {
                    let xl = [x[0][l], x[1][l], x[2][l]];
                    let (yl, _) =
                        rk4::<f32, Cubic>(&coeffs.lane(l), xl, block.s[l], h[l], phase.forcing);
                    for i in 0..3 {
                        y[i][l] = yl[i];
                    }
                }
                black_box(y)
            })
        })
    });
    group.finish();
}

/// One reference run with each method.
fn reference(c: &mut Criterion) {
    use slidemap::reference::{Method, Run, SolverConfig};
    let params = Params::default();
    let horizon = Horizon {
        transient_periods: 40,
        window_periods: 20,
    };
    let mut group = c.benchmark_group("reference");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1));
    for method in [Method::Dopri5, Method::Taylor] {
        let run = Run {
            solver: SolverConfig::for_method(&params, 1e-10, 1e-12, method).expect("valid"),
            ..Run::new(params, Backlash::Cubic, [0.0; 3], horizon)
        };
        group.bench_function(method.name(), |bench| {
            bench.iter(|| black_box(run.integrate().expect("a reference run")))
        });
    }
    group.finish();
}

/// The paper's default-map job through a model file: the same parameters,
/// by name, in the model's order.
fn model_job<'a>(
    sys: &'a slidemap::core::system::System,
    job: &Job,
    precision: slidemap::Precision,
) -> slidemap::ensemble::model::ModelJob<'a> {
    use slidemap::core::model::PARAM_NAMES;
    let params = job
        .instances
        .iter()
        .map(|p| {
            let a = p.to_array();
            sys.params
                .iter()
                .map(|q| {
                    a[PARAM_NAMES
                        .iter()
                        .position(|n| *n == q.quantity.name)
                        .expect("the paper's names")]
                })
                .collect()
        })
        .collect();
    let steps = job.steps_per_period as u64;
    slidemap::ensemble::model::ModelJob {
        system: sys,
        params,
        x0: vec![vec![0.0; 3]],
        steps: job
            .instances
            .iter()
            .map(|p| p.period() / steps as f64)
            .collect(),
        transient_steps: job.horizon.transient_periods as u64 * steps,
        window_steps: job.horizon.window_periods as u64 * steps,
        strobe_every: steps,
        event_cap: job.event_cap,
        period_max: 16,
        lyapunov: false,
        precision,
    }
}

/// A model's job over two of its parameters, `n` x `n`, at its defaults
/// otherwise: 20 periods of 64 steps (or 20 time units of 1e-3).
fn shipped_job<'a>(
    sys: &'a slidemap::core::system::System,
    x: (&str, f64, f64),
    y: (&str, f64, f64),
    n: usize,
) -> slidemap::ensemble::model::ModelJob<'a> {
    let (kx, ky) = (sys.param_index(x.0).unwrap(), sys.param_index(y.0).unwrap());
    let mut params = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let mut p = sys.defaults();
            p[kx] = x.1 + (x.2 - x.1) * i as f64 / (n - 1) as f64;
            p[ky] = y.1 + (y.2 - y.1) * j as f64 / (n - 1) as f64;
            params.push(p);
        }
    }
    let mut scratch = Vec::new();
    let (steps, count) = match sys.period(&params[0], &mut scratch) {
        Some(_) => (
            params
                .iter()
                .map(|p| sys.period(p, &mut scratch).unwrap() / 64.0)
                .collect(),
            20 * 64,
        ),
        None => (vec![1e-3; params.len()], 20_000),
    };
    slidemap::ensemble::model::ModelJob {
        system: sys,
        params,
        x0: vec![sys.start.clone()],
        steps,
        transient_steps: count / 2,
        window_steps: count / 2,
        strobe_every: 0,
        event_cap: 8,
        period_max: 16,
        lyapunov: false,
        precision: slidemap::Precision::F32,
    }
}

fn model_files(c: &mut Criterion) {
    use slidemap::core::system::System;
    use slidemap::ensemble::cpu::CpuBackend;
    use slidemap::ensemble::Backend;
    use slidemap::Precision;
    let mut group = c.benchmark_group("model_files");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5))
        .warm_up_time(Duration::from_secs(1));
    let job = grid_job(64);
    let text = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/relative_rotation.toml"
    ))
    .unwrap();
    let paper = System::parse("paper_copy", "paper_copy.toml", &text).unwrap();
    group.throughput(Throughput::Elements(job.instance_steps()));
    for precision in [Precision::F32, Precision::F64] {
        let cpu = CpuBackend { precision };
        group.bench_function(BenchmarkId::new("built-in", cpu.label()), |bench| {
            bench.iter(|| cpu.run(&job, &|_| {}).expect("run"))
        });
        let mj = model_job(&paper, &job, precision);
        group.bench_function(BenchmarkId::new("model-file", cpu.label()), |bench| {
            bench.iter(|| mj.run(&|_| {}).expect("run"))
        });
    }
    let coulomb = System::shipped("coulomb_oscillator").unwrap();
    let stribeck = System::shipped("stribeck_belt").unwrap();
    let relay = System::shipped("relay_feedback").unwrap();
    for (name, mj) in [
        (
            "coulomb_oscillator",
            shipped_job(&coulomb, ("omega", 0.3, 2.0), ("F", 0.0, 1.2), 64),
        ),
        (
            "stribeck_belt",
            shipped_job(&stribeck, ("epsilon", 0.0, 3.0), ("omega", 0.5, 2.0), 64),
        ),
        (
            "relay_feedback",
            shipped_job(&relay, ("sigma", 0.5, 1.5), ("zeta", 0.02, 0.1), 16),
        ),
    ] {
        let steps = mj.params.len() as u64 * (mj.transient_steps + mj.window_steps);
        group.throughput(Throughput::Elements(steps));
        group.bench_function(
            BenchmarkId::new("model-file", format!("{name}-cpu-f32")),
            |bench| bench.iter(|| mj.run(&|_| {}).expect("run")),
        );
    }
    group.finish();
}

criterion_group!(
    benches,
    throughput,
    model_files,
    regions,
    step_cost,
    block_event_pass,
    reference
);
criterion_main!(benches);
