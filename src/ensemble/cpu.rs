//! The native CPU backend: the switched scheme of [`super::scheme`] on blocks
//! of SIMD lanes, each block a tile of the grid four rows high (16 lanes, or
//! 32 in f32 with AVX-512 without the spectrum, two vectors per operation).
//! A block holds its instances as structure-of-arrays, the mode as the
//! friction-sign number, and takes every step for all lanes with
//! branch-free arithmetic the compiler vectorises; when some lanes' steps
//! end in an event, the others take theirs masked and the events are
//! resolved together, masked, by [`switched_lanes`]. With the Lyapunov spectrum (a compile-time choice,
//! so plain runs carry none of it) the block also keeps its lanes' tangent
//! bases as structure-of-arrays, moved along the plain steps by
//! `segment_lanes` and along the switched steps by a [`TangentSink`].
//! Blocks run in parallel with rayon; on x86-64 the block loop is also
//! compiled for AVX2 and for AVX-512, and the best copy is picked at run
//! time (or the one `SLIDEMAP_SIMD` names, where the CPU has it). It also
//! says what one core's FMA peak is for the copy that runs, at a measured
//! clock ([`fma_peak`]), for the share of peak that `slidemap bench` gives.

use super::record::{LaneRecord, LaneSink};
use super::scheme::{
    initial_sign, kink_free, mode_holds, rk4_lanes, runaway, switched_lanes, Dense, NoSink,
    PhaseTable, StepPhase, SwitchLanes,
};
use super::tangent::{lane_basis, segment_lanes, set_lane_basis, BasisLanes, TangentSink};
use super::BackendError;
use super::{Backend, Job, Outcome, Precision, Tile};
use crate::core::lanes::{blend_lanes, update_lanes};
use crate::core::model::{Backlash, BacklashLaw, CoeffLanes, Coeffs, Cubic, Deadzone};
use crate::core::observe::{Flags, PeriodDetector, Tally};
use crate::core::progress::Progress;
use crate::core::real::Real;
use crate::core::spectrum::Tangent;
use rayon::prelude::*;

/// Lanes per block where the block loop runs with AVX-512 in f32, without
/// the spectrum: two vectors in each operation, so that a plain step's
/// chain of dependent RK4 stages runs as two chains at once (one alone
/// waits on latency).
pub(crate) const WIDE_LANES: usize = 32;
/// Lanes per block otherwise (more only spill registers).
pub(crate) const LANES: usize = 16;

/// The tile of the grid a block of `lanes` runs: 4 rows (4 x 4, or 8 x 4).
pub(crate) const fn lane_tile(lanes: usize) -> Tile {
    Tile { w: lanes / 4, h: 4 }
}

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

    fn run_with(
        &self,
        job: &Job,
        record: bool,
        progress: &dyn Progress,
    ) -> Result<Vec<Outcome>, BackendError> {
        // With the spectrum a block also carries its tangent bases, and 32
        // lanes of those spill (f32 with the spectrum ran 25 % slower).
        let wide = simd() == Simd::Avx512 && !job.lyapunov;
        match self.precision {
            Precision::F32 if wide => run_in_tiles::<f32, WIDE_LANES>(job, record, progress),
            Precision::F32 => run_in_tiles::<f32, LANES>(job, record, progress),
            Precision::F64 => run_in_tiles::<f64, LANES>(job, record, progress),
        }
    }
}

/// [`run_typed`] on the job in the tile order of blocks of L lanes.
fn run_in_tiles<R: Real, const L: usize>(
    job: &Job,
    record: bool,
    progress: &dyn Progress,
) -> Result<Vec<Outcome>, BackendError> {
    job.in_tiles(lane_tile(L), |job| run_typed::<R, L>(job, record, progress))
}

/// The instruction sets the block loop has a copy for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Simd {
    Avx512,
    Avx2,
    Baseline,
}

impl Simd {
    const ALL: [(Simd, &'static str); 3] = [
        (Simd::Avx512, "avx512"),
        (Simd::Avx2, "avx2"),
        (Simd::Baseline, "baseline"),
    ];

    fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(s, _)| *s == self)
            .map_or("?", |p| p.1)
    }

    /// Whether this CPU can run the copy.
    fn available(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            use std::is_x86_feature_detected as has;
            match self {
                Simd::Avx512 => {
                    has!("avx512f") && has!("avx512vl") && has!("avx512dq") && has!("avx512bw")
                }
                Simd::Avx2 => has!("avx2") && has!("fma"),
                Simd::Baseline => true,
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            self == Simd::Baseline
        }
    }
}

/// The copy the block loop runs: the one `SLIDEMAP_SIMD` names if this CPU
/// has it (tests force each copy this way), else the best one it has.
fn simd() -> Simd {
    static CHOICE: std::sync::OnceLock<Simd> = std::sync::OnceLock::new();
    *CHOICE.get_or_init(|| {
        let asked = std::env::var("SLIDEMAP_SIMD").ok();
        Simd::ALL
            .iter()
            .map(|p| p.0)
            .find(|s| s.available() && asked.as_deref().is_none_or(|a| a == s.name()))
            .unwrap_or(Simd::Baseline)
    })
}

/// Whether this CPU has the FMA instructions that make `Real::mul_add` one
/// instruction (in the AVX2 and AVX-512 copies, or any code compiled for
/// them); elsewhere it calls libm's `fma`, which rounds the same.
pub(crate) fn has_fma() -> bool {
    Simd::Avx2.available()
}

/// Runs `f` compiled with AVX2 and FMA where the CPU has them, so that the
/// scheme's `Real::mul_add` inlined into `f` is one instruction there, as
/// in the block loop's copies (the scalar runs of the SIMT model, the
/// benches). The numbers are the same either way.
#[inline(always)]
pub fn with_fma<T>(f: impl FnOnce() -> T) -> T {
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn compiled_with_fma<T>(f: impl FnOnce() -> T) -> T {
        f()
    }
    #[cfg(target_arch = "x86_64")]
    if has_fma() {
        // SAFETY: the CPU has the features the copy is compiled for.
        return unsafe { compiled_with_fma(f) };
    }
    f()
}

/// Runs `f` compiled for the instruction set the block loop runs with
/// (AVX-512 or AVX2 and FMA where the CPU has them): code inlined into
/// `f`, such as a model's tape over a block of lanes, then vectorises as
/// wide as the built-in model's blocks do.
#[inline(always)]
pub(crate) fn with_simd<T>(f: impl FnOnce() -> T) -> T {
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma")]
    unsafe fn avx512<T>(f: impl FnOnce() -> T) -> T {
        f()
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn avx2<T>(f: impl FnOnce() -> T) -> T {
        f()
    }
    // SAFETY: each copy runs only where the CPU has the features it is
    // compiled for.
    match simd() {
        #[cfg(target_arch = "x86_64")]
        Simd::Avx512 => unsafe { avx512(f) },
        #[cfg(target_arch = "x86_64")]
        Simd::Avx2 => unsafe { avx2(f) },
        _ => f(),
    }
}

/// Which instruction set the block loop runs with.
/// The target features of the copy the block loop runs (as rustc's
/// `-C target-feature` takes them), for a model's compiled tapes to match.
pub(crate) fn simd_features() -> &'static str {
    match simd() {
        Simd::Avx512 => "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma",
        Simd::Avx2 => "avx2,fma",
        Simd::Baseline => "",
    }
}

pub(crate) fn simd_level() -> &'static str {
    simd().name()
}

/// One core's FMA peak for the copy the block loop runs, and what it
/// assumes.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FmaPeak {
    /// Floating-point operations a cycle (an FMA two).
    pub flops_per_cycle: f64,
    /// The clock: measured on x86-64 ([`measured_mhz`]), elsewhere
    /// /proc/cpuinfo's "cpu MHz".
    pub mhz: f64,
    /// How the peak was made, in words.
    pub basis: String,
}

impl FmaPeak {
    /// The peak in operations a second.
    pub fn flops(&self) -> f64 {
        self.flops_per_cycle * self.mhz * 1e6
    }
}

/// This CPU's [`FmaPeak`] for one core in `precision`, as the copy the
/// block loop runs uses it: two FMA pipes a core, each as wide as the
/// copy's vectors (AVX-512 512 bits, AVX2 256), except that AMD's Zen 4
/// (family 0x19) runs AVX-512 on 256-bit pipes; the baseline copy has no
/// FMA (SSE2, a multiply and an add pipe of 128 bits). None where the
/// clock is not known.
pub fn fma_peak(precision: Precision) -> Option<FmaPeak> {
    let info = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    let field = |key: &str| {
        info.lines()
            .find(|l| l.split(':').next().is_some_and(|k| k.trim() == key))
            .and_then(|l| l.split(':').nth(1))
            .map(|v| v.trim().to_string())
    };
    let mhz = match measured_mhz() {
        Some(m) => m,
        None => field("cpu MHz")?.parse().ok()?,
    };
    let amd = field("vendor_id").is_some_and(|v| v == "AuthenticAMD");
    let family: u32 = field("cpu family")
        .and_then(|f| f.parse().ok())
        .unwrap_or(0);
    let (bits, fma, isa) = match simd() {
        Simd::Avx512 if amd && family < 0x1A => (256, 2, "AVX-512 on 256-bit pipes (Zen 4)"),
        Simd::Avx512 => (512, 2, "AVX-512"),
        Simd::Avx2 => (256, 2, "AVX2 + FMA"),
        Simd::Baseline => (128, 1, "SSE2, no FMA"),
    };
    let width = match precision {
        Precision::F32 => 32,
        Precision::F64 => 64,
    };
    let lanes = bits / width;
    Some(FmaPeak {
        flops_per_cycle: (2 * lanes * fma) as f64,
        mhz,
        basis: format!(
            "{isa}: 2 pipes x {lanes} {} lanes x {fma} at {mhz:.0} MHz, one core",
            precision.name()
        ),
    })
}

/// This core's clock while it runs, in MHz: the time of a chain of
/// dependent integer additions, one a cycle on every x86-64 core, the
/// fastest of 20 runs of about a millisecond (one that another job
/// interrupts is slower, so the fastest is the clock; a virtual machine's
/// /proc/cpuinfo gives a nominal clock, which a boosting core beats). None
/// off x86-64.
pub fn measured_mhz() -> Option<f64> {
    #[cfg(target_arch = "x86_64")]
    {
        const ROUNDS: u64 = 1 << 18;
        let mut best = f64::INFINITY;
        for _ in 0..20 {
            let started = std::time::Instant::now();
            let mut x: u64 = 0;
            // SAFETY: the loop only adds to and counts down registers.
            unsafe {
                std::arch::asm!(
                    "2:",
                    "add {x}, 1", "add {x}, 1", "add {x}, 1", "add {x}, 1",
                    "add {x}, 1", "add {x}, 1", "add {x}, 1", "add {x}, 1",
                    "add {x}, 1", "add {x}, 1", "add {x}, 1", "add {x}, 1",
                    "add {x}, 1", "add {x}, 1", "add {x}, 1", "add {x}, 1",
                    "dec {n}",
                    "jnz 2b",
                    x = inout(reg) x,
                    n = inout(reg) ROUNDS => _,
                    options(nomem, nostack),
                );
            }
            std::hint::black_box(x);
            best = best.min(started.elapsed().as_secs_f64());
        }
        Some((16 * ROUNDS) as f64 / best * 1e-6)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        None
    }
}

/// The copies this CPU can run, best first (each can be forced with
/// `SLIDEMAP_SIMD`).
pub fn simd_levels() -> Vec<&'static str> {
    Simd::ALL
        .iter()
        .filter(|p| p.0.available())
        .map(|p| p.1)
        .collect()
}

/// Every instance of a job in precision R, in blocks of L lanes.
pub(crate) fn run_typed<R: Real, const L: usize>(
    job: &Job,
    record: bool,
    progress: &dyn Progress,
) -> Result<Vec<Outcome>, BackendError> {
    match job.backlash {
        Backlash::Cubic => run_law::<R, Cubic, L>(job, record, progress),
        Backlash::Deadzone => run_law::<R, Deadzone, L>(job, record, progress),
    }
}

/// What every block shares: the phase table and the step counts.
struct Shared<R> {
    phases: PhaseTable<R>,
    n: u64,
    transient_steps: u64,
    total_steps: u64,
    transient_periods: u64,
    total_periods: u64,
    event_cap: u32,
}

fn run_law<R: Real, B: BacklashLaw, const L: usize>(
    job: &Job,
    record: bool,
    progress: &dyn Progress,
) -> Result<Vec<Outcome>, BackendError> {
    if job.lyapunov {
        run_tangent::<R, B, true, L>(job, record, progress)
    } else {
        run_tangent::<R, B, false, L>(job, record, progress)
    }
}

/// [`run_law`] with (`LYAP`) or without the tangent basis.
fn run_tangent<R: Real, B: BacklashLaw, const LYAP: bool, const L: usize>(
    job: &Job,
    record: bool,
    progress: &dyn Progress,
) -> Result<Vec<Outcome>, BackendError> {
    let shared = Shared {
        phases: PhaseTable::new(job.steps_per_period),
        n: job.steps_per_period as u64,
        transient_steps: job.transient_steps(),
        total_steps: job.total_steps(),
        transient_periods: job.horizon.transient_periods as u64,
        total_periods: job.horizon.total_periods() as u64,
        event_cap: job.event_cap,
    };
    let steps = job.total_steps();
    let out: Vec<Outcome> = job
        .instances
        .par_chunks(L)
        .enumerate()
        .flat_map_iter(|(b, chunk)| {
            // A stop asked for: the blocks not yet begun are skipped.
            if progress.cancelled() {
                return Vec::new();
            }
            let mut lanes = Lanes {
                coeffs: [chunk[0].coeffs::<R>(); L],
                h: [R::ONE; L],
                x0: [[R::ZERO; 3]; L],
            };
            for l in 0..L {
                let i = l.min(chunk.len() - 1);
                let p = &chunk[i];
                lanes.coeffs[l] = p.coeffs();
                lanes.h[l] = R::from_f64(p.period() / job.steps_per_period as f64);
                lanes.x0[l] = job.x0_of(b * L + i).map(R::from_f64);
            }
            let mut records = record.then(|| {
                std::array::from_fn(|l| {
                    LaneRecord::new(initial_sign::<R, B>(&lanes.coeffs[l], lanes.x0[l]) == R::ZERO)
                })
            });
            let (tally, strobes, tangents) =
                run_block_dispatch::<R, B, LYAP, L>(&shared, &lanes, records.as_mut());
            progress.advance(steps * chunk.len() as u64);
            (0..chunk.len())
                .map(|l| {
                    let rec = records
                        .as_ref()
                        .map(|r| r[l].finish(strobes[l].recent(), chunk[l].period()));
                    let period = strobes[l].period();
                    (
                        job.observables_with(&tally, l, period, &tangents[l], &chunk[l]),
                        rec,
                    )
                })
                .collect::<Vec<_>>()
        })
        .collect();
    if out.len() < job.instances.len() {
        return Err(BackendError::Cancelled);
    }
    Ok(out)
}

/// What differs between the lanes of a block.
struct Lanes<R, const L: usize> {
    coeffs: [Coeffs<R>; L],
    h: [R; L],
    x0: [[R; 3]; L],
}

/// A block's tallies, stroboscopic detectors and tangent states.
type BlockResult<R, const L: usize> = (Tally<R, L>, [PeriodDetector<R>; L], [Tangent<R>; L]);

fn run_block_dispatch<R: Real, B: BacklashLaw, const LYAP: bool, const L: usize>(
    shared: &Shared<R>,
    lanes: &Lanes<R, L>,
    records: Option<&mut [LaneRecord<R>; L]>,
) -> BlockResult<R, L> {
    // SAFETY: each copy runs only where the CPU has the features it is
    // compiled for.
    match simd() {
        #[cfg(target_arch = "x86_64")]
        Simd::Avx512 => unsafe { run_block_avx512::<R, B, LYAP, L>(shared, lanes, records) },
        #[cfg(target_arch = "x86_64")]
        Simd::Avx2 => unsafe { run_block_avx2::<R, B, LYAP, L>(shared, lanes, records) },
        _ => run_block::<R, B, LYAP, L>(shared, lanes, records),
    }
}

/// A copy of [`run_block`] compiled for more instruction-set features.
macro_rules! run_block_with {
    ($name:ident, $features:literal) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        unsafe fn $name<R: Real, B: BacklashLaw, const LYAP: bool, const L: usize>(
            shared: &Shared<R>,
            lanes: &Lanes<R, L>,
            records: Option<&mut [LaneRecord<R>; L]>,
        ) -> BlockResult<R, L> {
            run_block::<R, B, LYAP, L>(shared, lanes, records)
        }
    };
}

run_block_with!(
    run_block_avx512,
    "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma"
);
run_block_with!(run_block_avx2, "avx2,fma");

/// A block's lanes as it steps them: their states and modes, what they
/// tally, their stroboscopic detectors and their tangent bases.
struct Block<R: Real, const L: usize> {
    x: [[R; L]; 3],
    s: [R; L],
    tally: Tally<R, L>,
    strobe: [PeriodDetector<R>; L],
    tangent: [Tangent<R>; L],
    /// The lanes' tangent bases as structure-of-arrays: vector j, component i.
    basis: BasisLanes<R, L>,
}

/// Every lane's plain step: its end, its stages k1, k2 + k3 and k4 (for
/// its dense output) and its middle (for its tangent basis). Written for
/// every lane in every step, so made once.
struct PlainSteps<R, const L: usize> {
    y: [[R; L]; 3],
    stages: [[[R; L]; 3]; 3],
    mid: [[R; L]; 3],
}

impl<R: Real, const L: usize> PlainSteps<R, L> {
    /// Lane `l`'s dense output, of its step of length `h[l]` from `x`.
    #[inline(always)]
    fn dense(&self, x: &[[R; L]; 3], h: &[R; L], l: usize) -> Dense<R> {
        let lane = SwitchLanes::<R, L>::lane;
        Dense {
            x: lane(x, l),
            k1: lane(&self.stages[0], l),
            k23: lane(&self.stages[1], l),
            k4: lane(&self.stages[2], l),
            dt: h[l],
        }
    }
}

// Lanes are indexed explicitly: that is the structure-of-arrays layout.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn run_block<R: Real, B: BacklashLaw, const LYAP: bool, const L: usize>(
    shared: &Shared<R>,
    lanes: &Lanes<R, L>,
    mut records: Option<&mut [LaneRecord<R>; L]>,
) -> BlockResult<R, L> {
    let c = CoeffLanes::new(&lanes.coeffs);
    let h = &lanes.h;
    let mut b = Block::<R, L>::start::<B>(shared, lanes);
    let mut plain = PlainSteps {
        y: [[R::ZERO; L]; 3],
        stages: [[[R::ZERO; L]; 3]; 3],
        mid: [[R::ZERO; L]; 3],
    };
    let mut kp = 0;
    for step in 0..shared.total_steps {
        let phase = shared.phases.phase(kp);
        let f = phase.forcing;
        let mut holds = [true; L];
        // Whether every lane's step holds, reduced in the lane loop (a
        // reduction over the bool array after it costs a store and reloads).
        let mut all_hold = true;
        rk4_lanes::<R, B, L>(&c, &b.x, &b.s, h, f, &mut plain.y, &mut plain.stages);
        for l in 0..L {
            let yl = [plain.y[0][l], plain.y[1][l], plain.y[2][l]];
            if LYAP {
                let m = plain.dense(&b.x, h, l).state(R::HALF).0;
                for i in 0..3 {
                    plain.mid[i][l] = m[i];
                }
            }
            holds[l] =
                mode_holds::<R, B>(&c.lane(l), yl, b.s[l]) & kink_free::<R, B>(b.x[0][l], yl[0]);
            all_hold &= holds[l];
        }
        if LYAP {
            // Every lane's basis along its plain step, where the step holds.
            let xs = [b.x, plain.mid, plain.y];
            segment_lanes::<R, B, L>(&c, &b.s, &xs, h, &mut b.basis, &holds);
        }
        let in_window = step >= shared.transient_steps;
        if all_hold {
            // The plain ends become the states; the old states' buffer
            // takes the next step's ends.
            std::mem::swap(&mut b.x, &mut plain.y);
            if in_window {
                for l in 0..L {
                    b.tally.whole_step(l, b.s[l] == R::ZERO);
                }
            }
        } else {
            let at = StepAt {
                phase,
                kp,
                in_window,
            };
            let records = records.as_deref_mut();
            b.switch::<B, LYAP>(shared, &c, h, &plain, &holds, at, records);
        }
        b.park_diverged::<LYAP>(lanes);
        if in_window {
            b.tally.extrema_lanes(&b.x);
        }
        kp += 1;
        if kp == shared.n as usize {
            kp = 0;
            b.at_strobe::<LYAP>(shared, (step + 1) / shared.n);
        }
    }
    (b.tally, b.strobe, b.tangent)
}

/// Where in the run a block's step is.
#[derive(Clone, Copy)]
struct StepAt<R> {
    phase: StepPhase<R>,
    /// The step's index within its period.
    kp: usize,
    in_window: bool,
}

// Lanes are indexed explicitly: that is the structure-of-arrays layout.
#[allow(clippy::needless_range_loop)]
impl<R: Real, const L: usize> Block<R, L> {
    /// The lanes at their starts, in the modes their sides give.
    #[inline(always)]
    fn start<B: BacklashLaw>(shared: &Shared<R>, lanes: &Lanes<R, L>) -> Self {
        let mut x = [[R::ZERO; L]; 3];
        let mut s = [R::ZERO; L];
        for l in 0..L {
            for i in 0..3 {
                x[i][l] = lanes.x0[l][i];
            }
            s[l] = initial_sign::<R, B>(&lanes.coeffs[l], lanes.x0[l]);
        }
        let window_starts = shared.transient_periods == 0;
        let tangent0 = |l: usize| Tangent::<R>::start(s[l] == R::ZERO, window_starts);
        let tangent: [Tangent<R>; L] = std::array::from_fn(tangent0);
        let mut basis = [[[R::ZERO; L]; 3]; 3];
        for (l, t) in tangent.iter().enumerate() {
            set_lane_basis(&mut basis, l, &t.basis);
        }
        let mut strobe = [PeriodDetector::<R>::default(); L];
        if window_starts {
            for (d, x0) in strobe.iter_mut().zip(&lanes.x0) {
                d.push(*x0);
            }
        }
        Self {
            x,
            s,
            tally: Tally::default(),
            strobe,
            tangent,
            basis,
        }
    }

    /// A step in which some lanes' plain steps end in an event: the lanes
    /// whose step holds take it together, masked; the others take their
    /// switched step from where they are, with [`switched_lanes`].
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn switch<B: BacklashLaw, const LYAP: bool>(
        &mut self,
        shared: &Shared<R>,
        c: &CoeffLanes<R, L>,
        h: &[R; L],
        plain: &PlainSteps<R, L>,
        holds: &[bool; L],
        at: StepAt<R>,
        records: Option<&mut [LaneRecord<R>; L]>,
    ) {
        let in_window = at.in_window;
        for i in 0..3 {
            blend_lanes(&mut self.x[i], holds, &plain.y[i]);
        }
        if in_window {
            let stuck = self.s.map(|s| s == R::ZERO);
            self.tally.whole_steps_if(holds, &stuck);
        }
        let mut sw = SwitchLanes {
            x: self.x,
            s: self.s,
            y: plain.y,
            k1: plain.stages[0],
            k23: plain.stages[1],
            k4: plain.stages[2],
            dt: *h,
            active: holds.map(|b| !b),
            ..SwitchLanes::default()
        };
        let cap = shared.event_cap;
        match records {
            None if !LYAP => {
                switched_lanes::<R, B, L>(c, &at.phase, h, &mut sw, cap, &mut [NoSink; L])
            }
            r => {
                let mut recs: [Option<LaneSink<R>>; L] = match r {
                    Some(r) => r.each_mut().map(|record| {
                        Some(LaneSink {
                            record,
                            step_in_period: R::from_f64(at.kp as f64),
                            steps_per_period: R::from_f64(shared.n as f64),
                            in_window,
                        })
                    }),
                    None => std::array::from_fn(|_| None),
                };
                let mut sinks: [_; L] = std::array::from_fn(|l| {
                    let b = lane_basis(&self.basis, l);
                    let tangent = LYAP.then(|| TangentSink::new(b, in_window));
                    (recs[l].take(), tangent)
                });
                switched_lanes::<R, B, L>(c, &at.phase, h, &mut sw, cap, &mut sinks);
                for l in (0..L).filter(|&l| !holds[l]) {
                    if let Some(t) = &sinks[l].1 {
                        t.finish(&mut self.tangent[l]);
                        set_lane_basis(&mut self.basis, l, &t.basis);
                    }
                }
            }
        }
        for l in (0..L).filter(|&l| !holds[l]) {
            let out = sw.outcome(l);
            for i in 0..3 {
                self.x[i][l] = out.x[i];
            }
            self.s[l] = out.s;
            if out.cap_hit {
                self.tally.flag(l, Flags::EVENT_CAP);
            }
            if in_window {
                out.tally(&mut self.tally, l);
            }
        }
    }

    /// Parks a diverged lane on its own start at once, so that a non-finite
    /// state never costs its block (or a GPU thread) an event cascade in
    /// every step.
    #[inline(always)]
    fn park_diverged<const LYAP: bool>(&mut self, lanes: &Lanes<R, L>) {
        let mut ran = [false; L];
        let mut any = false;
        for l in 0..L {
            ran[l] = runaway([self.x[0][l], self.x[1][l], self.x[2][l]]);
            any |= ran[l];
        }
        if !any {
            return;
        }
        self.tally.flag_lanes(&ran, Flags::DIVERGED);
        for i in 0..3 {
            update_lanes(
                &mut self.x[i],
                |l, x| if ran[l] { lanes.x0[l][i] } else { x },
            );
        }
        update_lanes(&mut self.s, |l, s| if ran[l] { R::ONE } else { s });
        if LYAP {
            for l in (0..L).filter(|&l| ran[l]) {
                self.tangent[l] = Tangent::default();
                set_lane_basis(&mut self.basis, l, &self.tangent[l].basis);
            }
        }
    }

    /// At stroboscopic time n T: each lane's state to its detector (in the
    /// window), and its tangent basis re-orthonormalised.
    #[inline(always)]
    fn at_strobe<const LYAP: bool>(&mut self, shared: &Shared<R>, n: u64) {
        for l in 0..L {
            let xl = [self.x[0][l], self.x[1][l], self.x[2][l]];
            if n >= shared.transient_periods && n < shared.total_periods {
                self.strobe[l].push(xl);
            }
            if LYAP {
                let t = &mut self.tangent[l];
                t.basis = lane_basis(&self.basis, l);
                let starts = n == shared.transient_periods;
                let stuck = self.s[l] == R::ZERO;
                t.reorthonormalise(n > shared.transient_periods, starts && !stuck);
                set_lane_basis(&mut self.basis, l, &t.basis);
                // A window that starts in stick starts with a rank-2 basis.
                t.collapses += (starts && stuck) as u32;
            }
        }
    }
}
