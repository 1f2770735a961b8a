//! The native CPU backend: the switched scheme of [`super::scheme`] on blocks
//! of SIMD lanes. A block holds its instances as structure-of-arrays, the
//! mode as the friction-sign number, and takes every step for all lanes with
//! branch-free arithmetic the compiler vectorises; the rare lanes whose step
//! ends in an event are then resolved one by one with the scalar scheme.
//! Blocks run in parallel with rayon; on x86-64 the block loop is also
//! compiled for AVX2 and for AVX-512, and the best copy is picked at run time.

use super::record::{LaneRecord, LaneSink};
use super::scheme::{
    initial_sign, kink_free, mode_holds, phase_table, rk4, switched_step, NoSink, StepPhase,
};
use super::{Backend, Job, Outcome, Precision, Progress, RawTally};
use crate::model::{Backlash, BacklashLaw, Coeffs, Cubic, Deadzone};
use crate::observe::{Flags, PeriodDetector, RUNAWAY};
use crate::real::Real;
use anyhow::Result;
use rayon::prelude::*;

/// Lanes per block.
pub const LANES: usize = 16;

/// The native backend in one precision.
#[derive(Debug, Clone, Copy)]
pub struct CpuBackend {
    pub precision: Precision,
}

impl Backend for CpuBackend {
    fn label(&self) -> String {
        format!("cpu-{}", self.precision.name())
    }

    fn device(&self) -> String {
        format!(
            "native CPU, {} threads, {}",
            rayon::current_num_threads(),
            simd_level()
        )
    }

    fn precision(&self) -> Precision {
        self.precision
    }

    fn run_with(&self, job: &Job, record: bool, progress: Progress) -> Result<Vec<Outcome>> {
        Ok(match self.precision {
            Precision::F32 => run_typed::<f32>(job, record, progress),
            Precision::F64 => run_typed::<f64>(job, record, progress),
        })
    }
}

/// The instruction sets the block loop has a copy for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Simd {
    Avx512,
    Avx2,
    Baseline,
}

/// The best copy this CPU can run.
fn simd() -> Simd {
    #[cfg(target_arch = "x86_64")]
    {
        use std::is_x86_feature_detected as has;
        if has!("avx512f") && has!("avx512vl") && has!("avx512dq") && has!("avx512bw") {
            return Simd::Avx512;
        }
        if has!("avx2") && has!("fma") {
            return Simd::Avx2;
        }
    }
    Simd::Baseline
}

/// Which instruction set the block loop runs with.
pub fn simd_level() -> &'static str {
    match simd() {
        Simd::Avx512 => "avx512",
        Simd::Avx2 => "avx2",
        Simd::Baseline => "baseline",
    }
}

/// Every instance of a job in precision R.
pub fn run_typed<R: Real>(job: &Job, record: bool, progress: Progress) -> Vec<Outcome> {
    match job.backlash {
        Backlash::Cubic => run_law::<R, Cubic>(job, record, progress),
        Backlash::Deadzone => run_law::<R, Deadzone>(job, record, progress),
    }
}

/// What every block shares: the phase table and the step counts.
struct Shared<R> {
    sin_k: Vec<R>,
    cos_k: Vec<R>,
    dphi: R,
    n: u64,
    transient_steps: u64,
    total_steps: u64,
    transient_periods: u64,
    total_periods: u64,
    event_cap: u32,
}

fn run_law<R: Real, B: BacklashLaw>(job: &Job, record: bool, progress: Progress) -> Vec<Outcome> {
    let (sin_k, cos_k) = phase_table(job.steps_per_period);
    let shared = Shared {
        sin_k: sin_k.into_iter().map(R::from_f64).collect(),
        cos_k: cos_k.into_iter().map(R::from_f64).collect(),
        dphi: R::from_f64(std::f64::consts::TAU / job.steps_per_period as f64),
        n: job.steps_per_period as u64,
        transient_steps: job.transient_steps(),
        total_steps: job.total_steps(),
        transient_periods: job.horizon.transient_periods as u64,
        total_periods: job.horizon.total_periods() as u64,
        event_cap: job.event_cap,
    };
    let steps = job.total_steps();
    job.instances
        .par_chunks(LANES)
        .enumerate()
        .flat_map_iter(|(b, chunk)| {
            let mut lanes = Lanes {
                coeffs: [chunk[0].coeffs::<R>(); LANES],
                h: [R::ONE; LANES],
                x0: [[R::ZERO; 3]; LANES],
            };
            for l in 0..LANES {
                let i = l.min(chunk.len() - 1);
                let p = &chunk[i];
                lanes.coeffs[l] = p.coeffs();
                lanes.h[l] = R::from_f64(p.period() / job.steps_per_period as f64);
                lanes.x0[l] = job.x0_of(b * LANES + i).map(R::from_f64);
            }
            let mut records = record.then(|| {
                std::array::from_fn(|l| {
                    LaneRecord::new(initial_sign::<R, B>(&lanes.coeffs[l], lanes.x0[l]) == R::ZERO)
                })
            });
            let (tallies, strobes) = run_block_dispatch::<R, B>(&shared, &lanes, records.as_mut());
            progress(steps * chunk.len() as u64);
            (0..chunk.len())
                .map(|l| {
                    let rec = records
                        .as_ref()
                        .map(|r| r[l].finish(strobes[l].recent(), chunk[l].period()));
                    (tallies[l].observables(job), rec)
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// What differs between the lanes of a block.
struct Lanes<R> {
    coeffs: [Coeffs<R>; LANES],
    h: [R; LANES],
    x0: [[R; 3]; LANES],
}

/// A block's tallies and stroboscopic detectors.
type BlockResult<R> = ([RawTally; LANES], [PeriodDetector<R>; LANES]);

fn run_block_dispatch<R: Real, B: BacklashLaw>(
    shared: &Shared<R>,
    lanes: &Lanes<R>,
    records: Option<&mut [LaneRecord<R>; LANES]>,
) -> BlockResult<R> {
    // SAFETY: each copy runs only where the CPU has the features it is
    // compiled for.
    match simd() {
        #[cfg(target_arch = "x86_64")]
        Simd::Avx512 => unsafe { run_block_avx512::<R, B>(shared, lanes, records) },
        #[cfg(target_arch = "x86_64")]
        Simd::Avx2 => unsafe { run_block_avx2::<R, B>(shared, lanes, records) },
        _ => run_block::<R, B>(shared, lanes, records),
    }
}

/// A copy of [`run_block`] compiled for more instruction-set features.
macro_rules! run_block_with {
    ($name:ident, $features:literal) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        unsafe fn $name<R: Real, B: BacklashLaw>(
            shared: &Shared<R>,
            lanes: &Lanes<R>,
            records: Option<&mut [LaneRecord<R>; LANES]>,
        ) -> BlockResult<R> {
            run_block::<R, B>(shared, lanes, records)
        }
    };
}

run_block_with!(
    run_block_avx512,
    "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma"
);
run_block_with!(run_block_avx2, "avx2,fma");

/// The coefficients of a block as structure-of-arrays.
struct CoeffLanes<R> {
    alpha: [R; LANES],
    k1: [R; LANES],
    k2: [R; LANES],
    c1: [R; LANES],
    c12: [R; LANES],
    c3: [R; LANES],
    c34: [R; LANES],
    mu1: [R; LANES],
    mu2: [R; LANES],
    rl: [R; LANES],
    v: [R; LANES],
    f0: [R; LANES],
    f1: [R; LANES],
    fs: [R; LANES],
}

impl<R: Real> CoeffLanes<R> {
    fn new(c: &[Coeffs<R>; LANES]) -> Self {
        Self {
            alpha: c.map(|c| c.alpha),
            k1: c.map(|c| c.k1),
            k2: c.map(|c| c.k2),
            c1: c.map(|c| c.c1),
            c12: c.map(|c| c.c12),
            c3: c.map(|c| c.c3),
            c34: c.map(|c| c.c34),
            mu1: c.map(|c| c.mu1),
            mu2: c.map(|c| c.mu2),
            rl: c.map(|c| c.rl),
            v: c.map(|c| c.v),
            f0: c.map(|c| c.f0),
            f1: c.map(|c| c.f1),
            fs: c.map(|c| c.fs),
        }
    }

    #[inline(always)]
    fn lane(&self, l: usize) -> Coeffs<R> {
        Coeffs {
            alpha: self.alpha[l],
            k1: self.k1[l],
            k2: self.k2[l],
            c1: self.c1[l],
            c12: self.c12[l],
            c3: self.c3[l],
            c34: self.c34[l],
            mu1: self.mu1[l],
            mu2: self.mu2[l],
            rl: self.rl[l],
            v: self.v[l],
            f0: self.f0[l],
            f1: self.f1[l],
            fs: self.fs[l],
        }
    }
}

// Lanes are indexed explicitly: that is the structure-of-arrays layout.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn run_block<R: Real, B: BacklashLaw>(
    shared: &Shared<R>,
    lanes: &Lanes<R>,
    mut records: Option<&mut [LaneRecord<R>; LANES]>,
) -> BlockResult<R> {
    let c = CoeffLanes::new(&lanes.coeffs);
    let h = &lanes.h;
    let mut x = [[R::ZERO; LANES]; 3];
    let mut s = [R::ZERO; LANES];
    for l in 0..LANES {
        for i in 0..3 {
            x[i][l] = lanes.x0[l][i];
        }
        s[l] = initial_sign::<R, B>(&lanes.coeffs[l], lanes.x0[l]);
    }
    let mut stick_steps = [0u32; LANES];
    let mut stick_frac = [R::ZERO; LANES];
    let mut free = [false; LANES];
    let big = R::from_f64(RUNAWAY);
    let mut x1_min = [big; LANES];
    let mut x1_max = [-big; LANES];
    let mut x3_min = [big; LANES];
    let mut x3_max = [-big; LANES];
    let mut tally = [RawTally::default(); LANES];
    let mut strobe = [PeriodDetector::<R>::default(); LANES];
    if shared.transient_periods == 0 {
        for (d, x0) in strobe.iter_mut().zip(&lanes.x0) {
            d.push(*x0);
        }
    }

    for k in 0..shared.total_steps {
        let kp = (k % shared.n) as usize;
        let phase = StepPhase {
            sin_k: shared.sin_k[kp],
            cos_k: shared.cos_k[kp],
            dphi: shared.dphi,
        };
        let f = [
            phase.forcing_sin(R::ZERO),
            phase.forcing_sin(R::HALF),
            phase.forcing_sin(R::ONE),
        ];
        let mut y = [[R::ZERO; LANES]; 3];
        let mut holds = [true; LANES];
        for l in 0..LANES {
            let cl = c.lane(l);
            let yl = rk4::<R, B>(&cl, [x[0][l], x[1][l], x[2][l]], s[l], h[l], f);
            y[0][l] = yl[0];
            y[1][l] = yl[1];
            y[2][l] = yl[2];
            holds[l] = mode_holds::<R, B>(&cl, yl, s[l]) && kink_free::<R, B>(x[0][l], yl[0]);
        }
        let in_window = k >= shared.transient_steps;
        if holds.iter().all(|&b| b) {
            x = y;
            if in_window {
                for l in 0..LANES {
                    let stuck = s[l] == R::ZERO;
                    stick_steps[l] += stuck as u32;
                    free[l] |= !stuck;
                }
            }
        } else {
            for l in 0..LANES {
                let yl = [y[0][l], y[1][l], y[2][l]];
                if holds[l] {
                    for i in 0..3 {
                        x[i][l] = yl[i];
                    }
                    if in_window {
                        let stuck = s[l] == R::ZERO;
                        stick_steps[l] += stuck as u32;
                        free[l] |= !stuck;
                    }
                    continue;
                }
                let cl = c.lane(l);
                let xl = [x[0][l], x[1][l], x[2][l]];
                let out = match records.as_deref_mut() {
                    None => switched_step::<R, B>(
                        &cl,
                        &phase,
                        h[l],
                        xl,
                        s[l],
                        yl,
                        shared.event_cap,
                        &mut NoSink,
                    ),
                    Some(r) => {
                        let mut sink = LaneSink {
                            record: &mut r[l],
                            step_in_period: R::from_f64(kp as f64),
                            steps_per_period: R::from_f64(shared.n as f64),
                            in_window,
                        };
                        switched_step::<R, B>(
                            &cl,
                            &phase,
                            h[l],
                            xl,
                            s[l],
                            yl,
                            shared.event_cap,
                            &mut sink,
                        )
                    }
                };
                for i in 0..3 {
                    x[i][l] = out.x[i];
                }
                s[l] = out.s;
                if out.cap_hit {
                    tally[l].flags |= Flags::EVENT_CAP;
                }
                if in_window {
                    if out.stick_fraction == R::ONE {
                        stick_steps[l] += 1;
                    } else {
                        stick_frac[l] += out.stick_fraction;
                    }
                    free[l] |= out.free;
                    tally[l].arrivals += out.arrivals;
                    tally[l].stick_entries += out.stick_entries;
                    tally[l].crossings += out.crossings;
                }
            }
        }
        if in_window {
            for l in 0..LANES {
                x1_min[l] = x1_min[l].min(x[0][l]);
                x1_max[l] = x1_max[l].max(x[0][l]);
                x3_min[l] = x3_min[l].min(x[2][l]);
                x3_max[l] = x3_max[l].max(x[2][l]);
            }
        }
        if kp + 1 == shared.n as usize {
            let n = (k + 1) / shared.n;
            for l in 0..LANES {
                let xl = [x[0][l], x[1][l], x[2][l]];
                // Comparisons are false for NaN, so this also catches it.
                let bounded = xl.iter().all(|v| v.abs() < big);
                if !bounded {
                    // Park a diverged lane on a finite state so it stays cheap.
                    tally[l].flags |= Flags::DIVERGED;
                    for i in 0..3 {
                        x[i][l] = lanes.x0[l][i];
                    }
                    s[l] = R::ONE;
                }
                if n >= shared.transient_periods && n < shared.total_periods {
                    strobe[l].push(xl);
                }
            }
        }
    }
    for l in 0..LANES {
        let t = &mut tally[l];
        t.stick_steps = stick_steps[l];
        t.stick_frac = stick_frac[l].to_f64();
        t.ever_free = free[l];
        t.x1_min = x1_min[l].to_f64();
        t.x1_max = x1_max[l].to_f64();
        t.x3_min = x3_min[l].to_f64();
        t.x3_max = x3_max[l].to_f64();
        let (count, mismatch) = strobe[l].raw();
        t.strobe_count = count;
        t.strobe_mismatch = mismatch;
    }
    (tally, strobe)
}
