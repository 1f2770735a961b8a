//! The fixed-step switched scheme for a model file, on the CPU: blocks of
//! lanes step together with RK4, each stage one pass of the model's stage
//! tape over the whole block (f₋, f₊, h, K₋ and K₊ with their common
//! subexpressions shared), the field of each lane's side blended from
//! them without branches. A lane whose step ends on the wrong side of its
//! rule (h changed sign, or K₋ or K₊ while sliding) goes on alone from the
//! block's step: the event is located on the step's cubic Hermite output
//! (with h alone, or h, K₋ and K₊ while sliding, evaluated there), the rule
//! applied there (a sliding entry lands on Σ), and the rest of the step
//! integrated on the new side, up to an event cap.

use super::{BackendError, Precision};
use crate::core::observe::{PERIOD_TOL, RUNAWAY};
use crate::core::progress::Progress;
use crate::core::real::Real;
use crate::core::system::basis::TangentBasis;
use crate::core::system::expr::Scalar;
use crate::core::system::lane_math::{self, hermite, off_field, side_field, Lane};
use crate::core::system::native::StepIn;
use crate::core::system::{sigma_rule, Scratch, Side, System, MAX_STATES, STAGE_EXTRA};
use rayon::prelude::*;

/// Lanes a block steps together.
pub const LANES: usize = crate::core::system::expr::BLOCK;

/// A batch of instances of one model.
#[derive(Debug, Clone)]
pub struct ModelJob<'a> {
    pub system: &'a System,
    /// One parameter set per instance.
    pub params: Vec<Vec<f64>>,
    /// The initial state of every instance, or one per instance.
    pub x0: Vec<Vec<f64>>,
    /// Each instance's fixed step: its period over the steps per period
    /// (forced), or the time step (autonomous).
    pub steps: Vec<f64>,
    /// Steps before the window, and in it.
    pub transient_steps: u64,
    pub window_steps: u64,
    /// A forced system's steps per period: its stroboscopic samples, and
    /// the period its time is taken modulo. 0 for an autonomous system,
    /// whose samples are its section's upward crossings.
    pub strobe_every: u64,
    pub event_cap: u32,
    /// The longest period looked for among the section points.
    pub period_max: u32,
    /// Whether to carry each instance's tangent basis and give its Lyapunov
    /// spectrum (every lane then steps alone, its tangent in f64).
    pub lyapunov: bool,
    pub precision: Precision,
}

/// The most steps per period for which a block keeps a table of its
/// phases (beyond, the table would outgrow the caches it is for).
const TABLE_PHASES: u64 = 1024;

/// The longest period a model's map may look for.
pub const PERIOD_SEARCH_MAX: u32 = 1024;

/// What one instance did over the window.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelOutcome {
    /// The share of the window on each side, in [`Side`] order.
    pub shares: [f64; 3],
    /// Switches of side in the window.
    pub switches: u32,
    /// The period of the section points, stroboscopic (forced) or
    /// Poincaré (autonomous): 1 to the job's `period_max`, or 0 for none
    /// found.
    pub period: u32,
    /// Whether the state ran away or stopped being finite.
    pub diverged: bool,
    /// The state at the end.
    pub end: Vec<f64>,
    /// The Lyapunov exponents over the window, largest first (with
    /// `lyapunov`); −∞ for a direction a sliding entry removed.
    pub exponents: Option<Vec<f64>>,
}

impl ModelOutcome {
    /// Which sides the window visited, as a bit set in [`Side`] order.
    pub fn visited(&self) -> u8 {
        self.shares
            .iter()
            .enumerate()
            .filter(|(_, &s)| s > 0.0)
            .fold(0, |m, (k, _)| m | 1 << k)
    }
}

impl ModelJob<'_> {
    /// The job of instances `cells` alone, in that order: it copies their
    /// own values only (a map's tiles are each a subset of its job).
    pub fn subset(&self, cells: &[usize]) -> Self {
        let x0 = if self.x0.len() > 1 {
            cells.iter().map(|&k| self.x0[k].clone()).collect()
        } else {
            self.x0.clone()
        };
        Self {
            system: self.system,
            params: cells.iter().map(|&k| self.params[k].clone()).collect(),
            x0,
            steps: cells.iter().map(|&k| self.steps[k]).collect(),
            transient_steps: self.transient_steps,
            window_steps: self.window_steps,
            strobe_every: self.strobe_every,
            event_cap: self.event_cap,
            period_max: self.period_max,
            lyapunov: self.lyapunov,
            precision: self.precision,
        }
    }

    /// The initial state of instance `i`.
    pub(crate) fn start(&self, i: usize) -> &[f64] {
        &self.x0[if self.x0.len() == 1 { 0 } else { i }]
    }

    /// The side instance `i` starts on: that of h, or on Σ the rule with
    /// a tangency decided a millionth of a period (or time unit) ahead,
    /// as the reference decides it.
    pub(crate) fn start_side(&self, i: usize) -> Side {
        let mut s = Scratch::new();
        let (x, p) = (self.start(i), &self.params[i]);
        let [h, _, _] = self.system.switching(0.0, x, p, &mut s);
        if h != 0.0 {
            return Side::of(h);
        }
        let probe = 1e-6 * self.steps[i] * self.strobe_every.max(1) as f64;
        self.system.rule_at(0.0, x, p, probe, &mut s)
    }

    /// Integrates every instance.
    pub fn run(&self, progress: &dyn Progress) -> Result<Vec<ModelOutcome>, BackendError> {
        if self.params.is_empty() {
            return Err(BackendError::NoInstances);
        }
        self.compile();
        match self.precision {
            Precision::F32 => self.run_in::<f32>(progress),
            Precision::F64 => self.run_in::<f64>(progress),
        }
    }

    /// The model's hot tapes as machine code for this CPU's SIMD copy,
    /// where this machine can compile them (once per model and machine:
    /// the library is cached), else interpreted, to the same results: which
    /// of the two, in words.
    pub fn compile(&self) -> String {
        match self.system.compile(super::cpu::simd_features()) {
            Ok(lib) if lib.cached => "compiled tapes (cached)".into(),
            Ok(lib) => format!("compiled tapes ({:.2} s)", lib.seconds),
            Err(why) => format!("interpreted tapes ({why})"),
        }
    }

    fn run_in<R: Real + Scalar + Lane>(
        &self,
        progress: &dyn Progress,
    ) -> Result<Vec<ModelOutcome>, BackendError> {
        let count = self.params.len();
        let blocks: Vec<usize> = (0..count.div_ceil(LANES)).collect();
        let steps = self.transient_steps + self.window_steps;
        progress.begin("integrating", count as u64 * steps);
        let out: Vec<Vec<ModelOutcome>> = blocks
            .par_iter()
            .map(|&b| {
                if progress.cancelled() {
                    return Vec::new();
                }
                let lanes: Vec<usize> = (b * LANES..((b + 1) * LANES).min(count)).collect();
                let r = super::cpu::with_simd(
                    #[inline(always)]
                    || self.block::<R>(&lanes),
                );
                progress.advance(lanes.len() as u64 * steps);
                r
            })
            .collect();
        progress.end();
        if progress.cancelled() {
            return Err(BackendError::Cancelled);
        }
        Ok(out.into_iter().flatten().collect())
    }

    /// One block: `lanes` are instance indices (the last block may be short;
    /// its spare lanes repeat the last instance and are dropped).
    #[inline(always)]
    fn block<R: Real + Scalar + Lane>(&self, lanes: &[usize]) -> Vec<ModelOutcome> {
        let sys = self.system;
        let n = sys.dimension();
        let np = sys.params.len();
        let lane = |l: usize| lanes[l.min(lanes.len() - 1)];
        let r = R::from_f64;
        let p: Vec<[R; LANES]> = (0..np)
            .map(|j| std::array::from_fn(|l| r(self.params[lane(l)][j])))
            .collect();
        let x0 = |l: usize| self.start(lane(l));
        let mut x: Vec<[R; LANES]> = (0..n)
            .map(|i| std::array::from_fn(|l| r(x0(l)[i])))
            .collect();
        let dt64: [f64; LANES] = std::array::from_fn(|l| self.steps[lane(l)]);
        let h: [R; LANES] = dt64.map(r);
        let width = 2 * n + STAGE_EXTRA;
        let mut slots = Vec::new();
        // The stage at each lane's step start, and at its end.
        let mut stage = vec![[R::ZERO; LANES]; width];
        let mut next = stage.clone();
        // Each lane's side, from where it starts.
        let t0 = [R::ZERO; LANES];
        sys.stage_fixed(&p, &mut slots);
        sys.stage_moving(t0, &x, &mut slots, &mut stage);
        let mut side: [Side; LANES] = std::array::from_fn(|l| self.start_side(lane(l)));
        // Each lane's tally, lane by lane in arrays (a kept step adds to
        // them without branches).
        let mut shares = [[0.0f64; LANES]; 3];
        let mut switches = [0u32; LANES];
        let mut diverged = [false; LANES];
        let mut strobes: [Strobes; LANES] = std::array::from_fn(|_| Strobes::default());
        let h64: [f64; LANES] = h.map(|v| v.to_f64());
        // Each lane's fixed slots, made when it first goes alone.
        let mut fixed: [Option<LaneFixed<R>>; LANES] = std::array::from_fn(|_| None);
        // Each lane's tangent basis, the identity at the start, its
        // direction across Σ removed where the lane starts sliding.
        // The bases are kept direction by direction in lane arrays (n² of
        // them, column by column); a lane alone takes its own out and puts
        // it back.
        let mut w = vec![[0.0; LANES]; n * n];
        let mut tangents: Vec<(TangentBasis, Variational)> = Vec::new();
        if self.lyapunov {
            for (l, row) in (0..LANES).map(|l| (l, self.initial_tangent(lane(l)))) {
                for (v, r) in w.iter_mut().zip(row) {
                    v[l] = r;
                }
                let mut slots: Variational = Default::default();
                for (side, slots) in Side::ALL.into_iter().zip(&mut slots) {
                    sys.variational_fixed(side, &self.params[lane(l)], slots);
                }
                tangents.push((TangentBasis::new(n, true), slots));
            }
        }
        let basis_of = |w: &[[f64; LANES]], l: usize| -> LaneTangent {
            let mut c = [0.0; MAX_STATES * MAX_STATES];
            for (c, v) in c.iter_mut().zip(w) {
                *c = v[l];
            }
            c
        };
        let put_basis = |w: &mut [[f64; LANES]], l: usize, c: &LaneTangent| {
            for (v, c) in w.iter_mut().zip(c) {
                v[l] = *c;
            }
        };
        let mut x64 = vec![[0.0; LANES]; n];
        // The variational tapes' slots over the block, for the lanes that
        // keep their rule over a step (their parameters in f64, where the
        // tangent is integrated).
        let mut block_tangent = self.lyapunov.then(|| {
            let p64: Vec<[f64; LANES]> = (0..np)
                .map(|j| std::array::from_fn(|l| self.params[lane(l)][j]))
                .collect();
            BlockTangent::new(sys, &p64)
        });
        let renormalise_every = self.renormalise_every();
        let mut k1 = vec![[R::ZERO; LANES]; n];
        blend(&stage, &side, n, &mut k1);
        let total = self.transient_steps + self.window_steps;
        // A forced model's table of phases: what its stage computes from t
        // alone (its forcing), at every phase a step starts from, made once
        // for the block where the run is long against its period.
        let table = (!autonomous_of(self)
            && self.strobe_every <= TABLE_PHASES
            && total >= 2 * self.strobe_every)
            .then(|| {
                let starts = (0..self.strobe_every)
                    .map(|phase| std::array::from_fn(|l| r(phase as f64 * dt64[l])));
                sys.stage_table(starts, h, &slots)
            })
            .flatten();
        let mut scratch = [k1.clone(), k1.clone(), k1.clone()];
        let mut y = x.clone();
        // An autonomous model's section at each lane's step start.
        let autonomous = autonomous_of(self);
        let mut section: [R; LANES] = stage[2 * n + 3];
        let mut start = x.clone();
        for step in 0..total {
            let in_window = step >= self.transient_steps;
            // A forced model's time within its period (its fields have the
            // period), so that f32 keeps the forcing's phase.
            let phase = if autonomous {
                step
            } else {
                step % self.strobe_every
            };
            let mut t = [R::ZERO; LANES];
            for l in 0..LANES {
                t[l] = r(phase as f64 * dt64[l]);
            }
            // An autonomous model's step start, for its section crossings.
            if autonomous {
                start.clone_from(&x);
            }
            let t1: [R; LANES] = std::array::from_fn(|l| t[l] + h[l]);
            let row = table.as_ref().map(|(w, tab)| {
                let at = phase as usize * 2 * w;
                &tab[at..at + 2 * w]
            });
            block_rk4(
                sys,
                &mut slots,
                &mut scratch,
                &t,
                &h,
                &side,
                &x,
                &k1,
                &mut y,
                &mut next,
                row,
            );
            // Which lanes kept their side's rule over the step, without
            // branches over the block.
            let mut kept = [true; LANES];
            for (l, k) in kept.iter_mut().enumerate() {
                let (hv, km, kp) = (next[2 * n][l], next[2 * n + 1][l], next[2 * n + 2][l]);
                let minus = (side[l] == Side::Minus) & (hv <= R::ZERO);
                let plus = (side[l] == Side::Plus) & (hv >= R::ZERO);
                let sliding = (side[l] == Side::Sliding) & (km >= R::ZERO) & (kp <= R::ZERO);
                *k &= minus | plus | sliding;
            }
            for l in 0..LANES {
                kept[l] &= !diverged[l];
            }
            if in_window {
                for (k, share) in shares.iter_mut().enumerate() {
                    for l in 0..LANES {
                        let on = kept[l] & (side[l] as usize == k);
                        share[l] += if on { h64[l] } else { 0.0 };
                    }
                }
            }
            if let Some(tangent) = block_tangent.as_mut() {
                for (a, b) in x64.iter_mut().zip(&x) {
                    *a = b.map(|v| v.to_f64());
                }
                let t64 = t.map(|v| v.to_f64());
                tangent.step(sys, &t64, &h64, &x64, &side, &kept, &mut w);
            }
            for l in 0..LANES {
                if kept[l] | diverged[l] {
                    continue;
                }
                // The lane alone, through its events.
                let fixed = fixed[l].get_or_insert_with(|| LaneFixed::new(sys, &p, l));
                let mut xl = [R::ZERO; MAX_STATES];
                for i in 0..n {
                    xl[i] = x[i][l];
                }
                let step_in = LaneStep {
                    sys,
                    cap: self.event_cap,
                    real: std::marker::PhantomData,
                    p64: &self.params[lane(l)],
                };
                // The whole step on the lane's side, and the stage at its
                // start, as the block took them.
                let column = |stage: &[[R; LANES]]| -> LaneStage<R> {
                    let mut c = [R::ZERO; 2 * MAX_STATES + STAGE_EXTRA];
                    for (v, s) in c.iter_mut().zip(stage) {
                        *v = s[l];
                    }
                    c
                };
                let end = column(&next);
                let mut whole = Piece {
                    y: xl,
                    k_start: xl,
                    k_end: step_in.field(&end, side[l]),
                    end,
                };
                for i in 0..n {
                    whole.y[i] = y[i][l];
                    whole.k_start[i] = k1[i][l];
                }
                let mut count = Count {
                    shares: [shares[0][l], shares[1][l], shares[2][l]],
                    switches: switches[l],
                };
                let mut lane_w = tangents.get(l).map(|_| basis_of(&w, l));
                let (xe, to, at_end) = step_in.with_events(
                    t[l],
                    h[l],
                    xl,
                    side[l],
                    Some(whole),
                    Some(column(&stage)),
                    fixed,
                    &mut count,
                    in_window,
                    tangents
                        .get_mut(l)
                        .zip(lane_w.as_mut())
                        .map(|((_, v), w)| Tangent { w, slots: v }),
                );
                if let Some(c) = &lane_w {
                    put_basis(&mut w, l, c);
                }
                for (k, share) in shares.iter_mut().enumerate() {
                    share[l] = count.shares[k];
                }
                switches[l] = count.switches;
                // Its next first stage, as the block would have made it,
                // where the lane did not simply take the block's step.
                let same = |i: usize| xe[i].to_f64().to_bits() == y[i][l].to_f64().to_bits();
                if to != side[l] || !(0..n).all(same) {
                    let s = match at_end {
                        Some((te, s)) if te.to_f64().to_bits() == t1[l].to_f64().to_bits() => s,
                        _ => step_in.stage(t1[l], &xe, &mut fixed.stage),
                    };
                    for (v, s) in next.iter_mut().zip(s) {
                        v[l] = s;
                    }
                }
                for i in 0..n {
                    y[i][l] = xe[i];
                }
                side[l] = to;
            }
            if (step + 1) % renormalise_every == 0 {
                for (l, (basis, _)) in tangents.iter_mut().enumerate() {
                    if diverged[l] {
                        continue;
                    }
                    let dt = self.steps[lane(l)];
                    let t_w0 = self.transient_steps as f64 * dt;
                    let mut c = basis_of(&w, l);
                    basis.reorthonormalise(
                        &mut c[..n * n],
                        (step + 1) as f64 * dt,
                        t_w0,
                        side[l] == Side::Sliding,
                    );
                    put_basis(&mut w, l, &c);
                }
            }
            // Every lane is at its step's end in y (the lanes that went
            // alone put theirs there), but a diverged lane stays where it
            // diverged.
            if diverged.iter().any(|&d| d) {
                for (xi, yi) in x.iter().zip(&mut y) {
                    for l in 0..LANES {
                        yi[l] = if diverged[l] { xi[l] } else { yi[l] };
                    }
                }
            }
            std::mem::swap(&mut x, &mut y);
            // Every lane's next first slopes (a diverged lane's, which
            // stays where it diverged, are not read).
            blend(&next, &side, n, &mut k1);
            let mut wild = [false; LANES];
            for v in &x {
                for l in 0..LANES {
                    wild[l] |= !v[l].is_finite() | (Real::abs(v[l]).to_f64() >= RUNAWAY);
                }
            }
            for l in 0..LANES {
                diverged[l] |= wild[l];
            }
            if !autonomous && in_window && (step + 1) % self.strobe_every == 0 {
                for (l, points) in strobes.iter_mut().enumerate() {
                    points.strobe(x.iter().map(|v| v[l].to_f64()).collect(), self.period_max);
                }
            }
            for (l, points) in strobes
                .iter_mut()
                .enumerate()
                .filter(|_| autonomous && in_window)
            {
                // An upward crossing of the section, placed on the step's
                // chord.
                let (before, after) = (section[l].to_f64(), next[2 * n + 3][l].to_f64());
                if before <= 0.0 && after > 0.0 {
                    let u = before / (before - after);
                    points.strobe(
                        (0..n)
                            .map(|i| {
                                start[i][l].to_f64() + u * (x[i][l].to_f64() - start[i][l].to_f64())
                            })
                            .collect(),
                        self.period_max,
                    );
                }
            }
            section = next[2 * n + 3];
            std::mem::swap(&mut stage, &mut next);
        }
        let window: Vec<f64> = (0..LANES)
            .map(|l| self.window_steps as f64 * self.steps[lane(l)])
            .collect();
        strobes
            .into_iter()
            .enumerate()
            .take(lanes.len())
            .map(|(l, mut points)| ModelOutcome {
                shares: std::array::from_fn(|k| {
                    if window[l] > 0.0 {
                        shares[k][l] / window[l]
                    } else {
                        0.0
                    }
                }),
                switches: switches[l],
                period: points.period(self.period_max),
                diverged: diverged[l],
                end: x.iter().map(|v| v[l].to_f64()).collect(),
                exponents: tangents.get(l).map(|(b, _)| b.exponents(window[l])),
            })
            .collect()
    }
}

impl ModelJob<'_> {
    /// Instance `i`'s tangent basis at the start, column by column: the
    /// identity, its direction across Σ removed where it starts sliding.
    pub fn initial_tangent(&self, i: usize) -> Vec<f64> {
        let n = self.system.dimension();
        let mut w: Vec<f64> = (0..n * n)
            .map(|k| if k % (n + 1) == 0 { 1.0 } else { 0.0 })
            .collect();
        if self.start_side(i) == Side::Sliding {
            let s = self.system.saltation(
                Side::Minus,
                Side::Sliding,
                0.0,
                self.start(i),
                &self.params[i],
                &mut Scratch::new(),
            );
            salt(&s, n, &mut w);
        }
        w
    }

    /// The steps between re-orthonormalisations of a tangent basis: a
    /// period (forced), or about one unit of time (autonomous).
    pub fn renormalise_every(&self) -> u64 {
        if autonomous_of(self) {
            (1.0 / self.steps[0]).round().max(1.0) as u64
        } else {
            self.strobe_every
        }
    }
}

/// Whether a job's model is autonomous (it has no steps per period).
fn autonomous_of(job: &ModelJob) -> bool {
    job.strobe_every == 0
}

/// An RK4 step of each lane of a block from (t, x) on its side, given the
/// slopes `k1` there: the end state into `y`, the stage there into `end`.
/// Compiled as one step where the tapes are (reading what moves with t
/// alone from `row` of the block's table of phases, where it has one),
/// else stage by stage with the same operations (`scratch` holds k2, k3
/// and k4).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn block_rk4<R: Real + Scalar>(
    sys: &System,
    slots: &mut Vec<[R; LANES]>,
    scratch: &mut [Vec<[R; LANES]>; 3],
    t: &[R; LANES],
    h: &[R; LANES],
    side: &[Side; LANES],
    x: &[[R; LANES]],
    k1: &[[R; LANES]],
    y: &mut [[R; LANES]],
    end: &mut [[R; LANES]],
    row: Option<&[[R; LANES]]>,
) {
    let codes = side.map(|s| s as u8);
    let step = StepIn {
        t: *t,
        dt: *h,
        side: &codes,
        x,
        k1,
        slots,
        row,
    };
    if sys.stage_rk4(step, y, end) {
        return;
    }
    let n = x.len();
    let [k2, k3, k4] = scratch;
    let half: [R; LANES] = std::array::from_fn(|l| h[l] * R::HALF);
    let mut block = Block {
        sys,
        x,
        t,
        side,
        y,
        slots,
        stage: end,
    };
    block.at(k1, &half, &half, k2);
    block.at(k2, &half, &half, k3);
    block.at(k3, h, h, k4);
    let sixth = R::from_f64(1.0 / 6.0);
    for i in 0..n {
        y[i] = std::array::from_fn(|l| {
            x[i][l] + h[l] * sixth * (k1[i][l] + R::TWO * (k2[i][l] + k3[i][l]) + k4[i][l])
        });
    }
    let t1: [R; LANES] = std::array::from_fn(|l| t[l] + h[l]);
    sys.stage_moving(t1, y, slots, end);
}

/// What an RK4 stage over a block reads and writes.
struct Block<'a, R> {
    sys: &'a System,
    x: &'a [[R; LANES]],
    t: &'a [R; LANES],
    side: &'a [Side; LANES],
    y: &'a mut [[R; LANES]],
    slots: &'a mut Vec<[R; LANES]>,
    stage: &'a mut [[R; LANES]],
}

impl<R: Real + Scalar> Block<'_, R> {
    /// The field of each lane's side at x + c k, at t + dt, into `out`.
    #[inline(always)]
    fn at(&mut self, k: &[[R; LANES]], c: &[R; LANES], dt: &[R; LANES], out: &mut [[R; LANES]]) {
        let n = self.x.len();
        for ((y, x), k) in self.y.iter_mut().zip(self.x).zip(k) {
            for l in 0..LANES {
                y[l] = x[l] + c[l] * k[l];
            }
        }
        let mut ts = *self.t;
        for l in 0..LANES {
            ts[l] += dt[l];
        }
        self.sys.stage_moving(ts, self.y, self.slots, self.stage);
        blend(self.stage, self.side, n, out);
    }
}

/// The field of each lane's side from a stage's outputs ([`side_field`];
/// [`off_field`], without the sliding field's division, where no lane of
/// the block slides, as the compiled step takes it).
#[inline(always)]
fn blend<R: Real, const L: usize>(
    stage: &[[R; L]],
    side: &[Side; L],
    n: usize,
    out: &mut [[R; L]],
) {
    let (km, kp) = (&stage[2 * n + 1], &stage[2 * n + 2]);
    let sliding = side.contains(&Side::Sliding);
    for i in 0..n {
        out[i] = std::array::from_fn(|l| {
            let (minus, plus, code) = (stage[i][l], stage[n + i][l], side[l] as u8);
            if sliding {
                side_field(minus, plus, km[l], kp[l], code)
            } else {
                off_field(minus, plus, code)
            }
        });
    }
}

/// A lane's tangent basis, column by column, in f64.
type LaneTangent = [f64; MAX_STATES * MAX_STATES];

/// A lane's (or a block's) slots of each side's variational tape, their
/// parameters' part taken once ([`System::variational_fixed`]): the moving
/// part writes only beyond it, so they serve every step.
type Variational<T = f64> = [Vec<T>; 3];

/// The tangent bases `w` (n² lane arrays, column by column) of the lanes
/// `on` over a step of `dt` from (t, x) on each lane's side: RK4 on the
/// state and its variational equations together, in f64, each side's
/// tape run over the block where a lane is on it, with the operations of
/// [`LaneStep::tangent_step`] lane by lane, so that a lane's basis is the
/// same whether its block or the lane alone moved it.
struct BlockTangent {
    /// Each side's slots over the block.
    slots: Variational<[f64; LANES]>,
    /// The field and Jacobian of each lane's side, and one side's.
    fj: Vec<[f64; LANES]>,
    out: Vec<[f64; LANES]>,
    /// The stages' fields (3 of n) and J v (4 of n²), and a stage's point.
    f: Vec<[f64; LANES]>,
    g: Vec<[f64; LANES]>,
    ya: Vec<[f64; LANES]>,
    va: Vec<[f64; LANES]>,
    w0: Vec<[f64; LANES]>,
}

impl BlockTangent {
    fn new(sys: &System, p64: &[[f64; LANES]]) -> Self {
        let n = sys.dimension();
        let mut slots: Variational<[f64; LANES]> = Default::default();
        for (side, slots) in Side::ALL.into_iter().zip(&mut slots) {
            sys.variational_fixed(side, p64, slots);
        }
        let z = |k: usize| vec![[0.0; LANES]; k];
        BlockTangent {
            slots,
            fj: z(n + n * n),
            out: z(n + n * n),
            f: z(4 * n),
            g: z(4 * n * n),
            ya: z(n),
            va: z(n * n),
            w0: z(n * n),
        }
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn step(
        &mut self,
        sys: &System,
        t: &[f64; LANES],
        dt: &[f64; LANES],
        x: &[[f64; LANES]],
        side: &[Side; LANES],
        on: &[bool; LANES],
        w: &mut [[f64; LANES]],
    ) {
        let n = x.len();
        let nn = n * n;
        let BlockTangent {
            slots,
            fj,
            out,
            f,
            g,
            ya,
            va,
            w0,
        } = self;
        w0.copy_from_slice(w);
        let half: [f64; LANES] = std::array::from_fn(|l| dt[l] / 2.0);
        let at_half: [f64; LANES] = std::array::from_fn(|l| t[l] + half[l]);
        let at_end: [f64; LANES] = std::array::from_fn(|l| t[l] + dt[l]);
        for stage in 0..4 {
            // The stage's point: x + c f and w0 + c g of the stage before.
            let (at, y, v) = if stage == 0 {
                (t, x, &w0[..])
            } else {
                let c = if stage == 3 { dt } else { &half };
                let (fp, gp) = (
                    &f[(stage - 1) * n..stage * n],
                    &g[(stage - 1) * nn..stage * nn],
                );
                ahead(x, fp, c, ya);
                ahead(w0, gp, c, va);
                (
                    if stage == 3 { &at_end } else { &at_half },
                    &ya[..],
                    &va[..],
                )
            };
            for s in Side::ALL {
                let mask = lane_mask(|l| on[l] & (side[l] == s));
                if mask.iter().all(|&m| m == 0) {
                    continue;
                }
                sys.variational_moving(s, *at, y, &mut slots[s as usize], out);
                for (a, b) in fj.iter_mut().zip(out.iter()) {
                    pick(&mask, b, a);
                }
            }
            let (fy, jac) = fj.split_at(n);
            f[stage * n..(stage + 1) * n].copy_from_slice(fy);
            let gs = &mut g[stage * nn..(stage + 1) * nn];
            for k in 0..n {
                for i in 0..n {
                    let acc = &mut gs[k * n + i];
                    *acc = std::array::from_fn(|l| jac[i * n][l] * v[k * n][l]);
                    for j in 1..n {
                        for l in 0..LANES {
                            acc[l] += jac[i * n + j][l] * v[k * n + j][l];
                        }
                    }
                }
            }
        }
        let g = |k: usize, q: usize| &g[k * nn + q];
        let mask = lane_mask(|l| on[l]);
        for q in 0..nn {
            let (g1, g2, g3, g4) = (g(0, q), g(1, q), g(2, q), g(3, q));
            let moved: [f64; LANES] = std::array::from_fn(|l| {
                w0[q][l] + dt[l] / 6.0 * (g1[l] + 2.0 * (g2[l] + g3[l]) + g4[l])
            });
            pick(&mask, &moved, &mut w[q]);
        }
    }
}

/// A lane mask of all ones where `on` holds, else zeros.
#[inline(always)]
fn lane_mask(on: impl Fn(usize) -> bool) -> [u64; LANES] {
    std::array::from_fn(|l| if on(l) { u64::MAX } else { 0 })
}

/// `from` into `to` on the lanes of `mask`, by their bits (a select the
/// compiler vectorises, which it does not do for one on an enum's lanes).
#[inline(always)]
fn pick(mask: &[u64; LANES], from: &[f64; LANES], to: &mut [f64; LANES]) {
    for l in 0..LANES {
        to[l] = f64::from_bits((from[l].to_bits() & mask[l]) | (to[l].to_bits() & !mask[l]));
    }
}

/// a + c k over a block, into out.
#[inline(always)]
fn ahead(a: &[[f64; LANES]], k: &[[f64; LANES]], c: &[f64; LANES], out: &mut [[f64; LANES]]) {
    for ((o, a), k) in out.iter_mut().zip(a).zip(k) {
        for l in 0..LANES {
            o[l] = a[l] + c[l] * k[l];
        }
    }
}

/// What a lane's step carries of its tangent basis: the basis and the
/// slots of its variational tapes.
struct Tangent<'a> {
    w: &'a mut LaneTangent,
    slots: &'a mut Variational,
}

/// Every column of a tangent basis times the matrix `s` (n², row by row).
fn salt(s: &[f64], n: usize, w: &mut [f64]) {
    for k in 0..n {
        let c: Vec<f64> = w[k * n..(k + 1) * n].to_vec();
        for i in 0..n {
            w[k * n + i] = (0..n).map(|j| s[i * n + j] * c[j]).sum();
        }
    }
}

/// A lane's state, and one stage's outputs, in fixed arrays (a model has
/// at most `MAX_STATES` states): the event path allocates nothing.
type LaneState<R> = [R; MAX_STATES];
type LaneStage<R> = [R; 2 * MAX_STATES + STAGE_EXTRA];

/// An RK4 step of one lane: its end state, the slopes at both ends (for
/// the Hermite cubic), and the stage at its end.
struct Piece<R> {
    y: LaneState<R>,
    k_start: LaneState<R>,
    k_end: LaneState<R>,
    end: LaneStage<R>,
}

/// What a lane's step through its events adds to its tally over the
/// window: time on each side, and switches of side.
#[derive(Debug, Clone, Copy, Default)]
struct Count {
    shares: [f64; 3],
    switches: u32,
}

/// A lane's last `period_max` + 1 section points.
#[derive(Debug, Clone, Default)]
struct Strobes(std::collections::VecDeque<Vec<f64>>);

impl Strobes {
    fn strobe(&mut self, x: Vec<f64>, period_max: u32) {
        if self.0.len() > period_max as usize {
            self.0.pop_front();
        }
        self.0.push_back(x);
    }

    fn period(&mut self, period_max: u32) -> u32 {
        period_of(self.0.make_contiguous(), period_max)
    }
}

/// The smallest m such that the last of a window's section points (in
/// time order) repeats the one m points before it, to PERIOD_TOL
/// relative; 0 for none up to `period_max`.
pub(crate) fn period_of(points: &[Vec<f64>], period_max: u32) -> u32 {
    let Some(last) = points.last() else {
        return 0;
    };
    let k = points.len() - 1;
    (1..=(period_max as usize).min(k))
        .find(|&m| {
            let other = &points[k - m];
            last.iter()
                .zip(other)
                .all(|(a, b)| (a - b).abs() <= PERIOD_TOL * (1.0 + a.abs().max(b.abs())))
        })
        .map_or(0, |m| m as u32)
}

/// The first u in (0, 1] where the breach of an affine h (see
/// [`System::level_is_affine`]) turns positive on a piece of length
/// `piece`, from its values g0 ≤ 0 < g1 and rates r0, r1 (per unit time)
/// at the piece's ends: h along the piece's Hermite cubic is the cubic of
/// these four, so no tape is evaluated.
fn affine_locate<R: Lane>(piece: R, g0: R, r0: R, g1: R, r1: R) -> R {
    let at = |u: R| {
        let mut g = [R::of(0.0)];
        hermite(u, piece, &[g0], &[r0], &[g1], &[r1], &mut g);
        g[0]
    };
    lane_math::illinois(at, g0, g1)
}

/// A stage known at a time: a piece's end computed it there.
type Known<R> = (R, LaneStage<R>);

/// One lane's step through its events, in the working precision.
struct LaneStep<'a, R> {
    sys: &'a System,
    cap: u32,
    real: std::marker::PhantomData<R>,
    /// With a tangent basis: the lane's parameters in f64, where the
    /// tangent is integrated.
    p64: &'a [f64],
}

/// A lane's slots of the stage and rule tapes, their parameters' part
/// taken once: the moving parts write only beyond it, so they serve every
/// step of the lane.
struct LaneFixed<R> {
    /// The lane's parameters.
    p: Vec<R>,
    stage: Vec<R>,
    /// Off Σ (h alone), and while sliding (h, K₋, K₊).
    rule: [Vec<R>; 2],
    /// The slots of ∇h's tape, for a landing on Σ.
    gradient: Vec<R>,
}

impl<R: Real + Scalar> LaneFixed<R> {
    fn new(sys: &System, p: &[[R; LANES]], l: usize) -> Self {
        let pl: Vec<R> = p.iter().map(|v| v[l]).collect();
        let mut stage = Vec::new();
        sys.stage_fixed(&pl, &mut stage);
        let mut rule = [Vec::new(), Vec::new()];
        for (sliding, slots) in rule.iter_mut().enumerate() {
            sys.rule_fixed(sliding == 1, &pl, slots);
        }
        LaneFixed {
            p: pl,
            stage,
            rule,
            gradient: Vec::new(),
        }
    }
}

impl<R: Real + Scalar + Lane> LaneStep<'_, R> {
    /// f₋, f₊, h, K₋, K₊ at (t, x), given `slots` prepared by
    /// [`System::stage_fixed`] at this lane's parameters.
    fn stage(&self, t: R, x: &LaneState<R>, slots: &mut [R]) -> LaneStage<R> {
        let n = self.sys.dimension();
        let mut out = [R::ZERO; 2 * MAX_STATES + STAGE_EXTRA];
        self.sys
            .stage_moving(t, &x[..n], slots, &mut out[..2 * n + STAGE_EXTRA]);
        out
    }

    /// The field of `side` from a stage's outputs.
    fn field(&self, s: &LaneStage<R>, side: Side) -> LaneState<R> {
        let n = self.sys.dimension();
        let mut out = [R::ZERO; MAX_STATES];
        for i in 0..n {
            out[i] = match side {
                Side::Sliding => side_field(s[i], s[n + i], s[2 * n + 1], s[2 * n + 2], 2),
                _ => off_field(s[i], s[n + i], side as u8),
            };
        }
        out
    }

    /// An RK4 step of `dt` on `side`.
    /// (Compiled as one step where the tapes are, else stage by stage with
    /// the same operations, as a block takes its step.)
    /// `at` is the stage at (t, x) where it is known.
    fn rk4(
        &self,
        t: R,
        dt: R,
        x: &LaneState<R>,
        side: Side,
        at: Option<&LaneStage<R>>,
        slots: &mut [R],
    ) -> Piece<R> {
        let n = self.sys.dimension();
        let k1 = self.field(
            &at.copied().unwrap_or_else(|| self.stage(t, x, slots)),
            side,
        );
        let mut y = *x;
        let mut end = [R::ZERO; 2 * MAX_STATES + STAGE_EXTRA];
        let width = 2 * n + STAGE_EXTRA;
        let step = StepIn {
            t,
            dt,
            side: &[side as u8],
            x: &x[..n],
            k1: &k1[..n],
            slots,
            row: None,
        };
        let compiled = self.sys.stage_rk4(step, &mut y[..n], &mut end[..width]);
        if !compiled {
            let shift = |k: &LaneState<R>, c: R| -> LaneState<R> {
                let mut y = *x;
                for i in 0..n {
                    y[i] = x[i] + c * k[i];
                }
                y
            };
            let half = dt * R::HALF;
            let k2 = self.field(&self.stage(t + half, &shift(&k1, half), slots), side);
            let k3 = self.field(&self.stage(t + half, &shift(&k2, half), slots), side);
            let k4 = self.field(&self.stage(t + dt, &shift(&k3, dt), slots), side);
            let sixth = R::from_f64(1.0 / 6.0);
            for i in 0..n {
                y[i] = x[i] + dt * sixth * (k1[i] + R::TWO * (k2[i] + k3[i]) + k4[i]);
            }
            end = self.stage(t + dt, &y, slots);
        }
        Piece {
            y,
            k_start: k1,
            k_end: self.field(&end, side),
            end,
        }
    }

    /// How far past its rule a stage is on `side`, as functions that are
    /// negative while the rule holds: h on the minus side, −h on the plus
    /// side; while sliding −K₋ (exit to the minus side) and K₊ (to plus).
    fn breaches(&self, s: &LaneStage<R>, side: Side) -> [R; 2] {
        let n = self.sys.dimension();
        let (hv, km, kp) = (s[2 * n], s[2 * n + 1], s[2 * n + 2]);
        match side {
            Side::Minus => [hv, -R::ONE],
            Side::Plus => [-hv, -R::ONE],
            Side::Sliding => [-km, kp],
        }
    }

    /// The rate of the breach off Σ (h on the minus side, −h on the plus
    /// side) along the side's field, from a stage: K₋, or −K₊.
    fn rate(&self, s: &LaneStage<R>, side: Side) -> R {
        let n = self.sys.dimension();
        match side {
            Side::Minus => s[2 * n + 1],
            _ => -s[2 * n + 2],
        }
    }

    /// One step of `dt` from (t, x) on `side`, through up to `cap` events.
    /// `first` is the whole step on `side` and `start` the stage at (t, x)
    /// where the block already has them. A piece that leaves the finite
    /// numbers (its stages ran past Σ into a pole of its side's
    /// expression) is taken in halves, down to 1/1024 of the step.
    /// Gives the state and side at the step's end, and the time and stage
    /// there where a piece's end computed it (a stage is taken once at a
    /// point, where a piece's end has it).
    #[allow(clippy::too_many_arguments)]
    fn with_events(
        &self,
        mut t: R,
        dt: R,
        mut x: LaneState<R>,
        mut side: Side,
        mut first: Option<Piece<R>>,
        mut start: Option<LaneStage<R>>,
        fixed: &mut LaneFixed<R>,
        tally: &mut Count,
        in_window: bool,
        mut tangent: Option<Tangent>,
    ) -> (LaneState<R>, Side, Option<Known<R>>) {
        let LaneFixed {
            p,
            stage: slots,
            rule,
            gradient,
        } = fixed;
        let n = self.sys.dimension();
        let smallest = dt * R::from_f64(1.0 / 1024.0);
        let (mut remaining, mut piece, mut events) = (dt, dt, 0);
        // The stage at (t, x), where a piece's end computed it. (The
        // block's stage at the step's start is at the end of its last
        // step, whose time may differ from t in the last place: it serves
        // the breach at the start alone.)
        let mut known: Option<LaneStage<R>> = None;
        while remaining > R::ZERO {
            let Piece {
                y,
                k_start: k0,
                k_end: k1,
                end,
            } = match first.take() {
                Some(whole) => whole,
                None => self.rk4(t, piece, &x, side, known.as_ref(), slots),
            };
            if y[..n].iter().any(|v| !v.is_finite()) && piece > smallest {
                piece = piece * R::HALF;
                continue;
            }
            let breach = self.breaches(&end, side);
            if events == self.cap || breach.iter().all(|&b| b <= R::ZERO) {
                if in_window {
                    tally.shares[side as usize] += piece.to_f64();
                }
                if let Some(w) = tangent.as_mut() {
                    self.tangent_step(t, piece, &x, side, w);
                }
                (t, x, remaining) = (t + piece, y, remaining - piece);
                known = Some(end);
                piece = remaining;
                continue;
            }
            events += 1;
            // The first breach on the piece's Hermite cubic: compiled,
            // or with the same operations here.
            let s0 = match start.take() {
                Some(s) => s,
                None => *known.get_or_insert_with(|| self.stage(t, &x, slots)),
            };
            let at_start = self.breaches(&s0, side);
            let sliding = side == Side::Sliding;
            let mut args = [R::ZERO; 4 + 4 * MAX_STATES];
            (args[0], args[1]) = (t, piece);
            for (k, v) in [&x, &k0, &y, &k1].into_iter().enumerate() {
                args[4 + k * n..4 + (k + 1) * n].copy_from_slice(&v[..n]);
            }
            let mut first = (R::ONE, 0);
            for (which, &b) in breach.iter().enumerate() {
                if b <= R::ZERO {
                    continue;
                }
                (args[2], args[3]) = (at_start[which], b);
                let slots = &mut rule[sliding as usize];
                let affine = !sliding && self.sys.level_is_affine();
                let located = if affine {
                    let (r0, r1) = (self.rate(&s0, side), self.rate(&end, side));
                    Some(affine_locate(piece, at_start[0], r0, b, r1))
                } else {
                    self.sys.rule_locate(side, which as u8, &args, slots)
                };
                let u = match located {
                    Some(u) => u,
                    None => {
                        // Only h, or while sliding (h, K₋, K₊), on the cubic.
                        let at = |u: R| {
                            let mut xh = [R::ZERO; MAX_STATES];
                            hermite(u, piece, &x[..n], &k0[..n], &y[..n], &k1[..n], &mut xh[..n]);
                            let mut s = [R::ZERO; 3];
                            let k = if sliding { 3 } else { 1 };
                            let tt = t + u * piece;
                            self.sys
                                .rule_moving(sliding, tt, &xh[..n], slots, &mut s[..k]);
                            lane_math::breach(side as u8, which as u8, s[0], s[1], s[2])
                        };
                        lane_math::illinois(at, at_start[which], b)
                    }
                };
                if u < first.0 {
                    first = (u, which);
                }
            }
            let (u, which) = first;
            let part = u * piece;
            let Piece { y: xe, end: s, .. } = self.rk4(t, part, &x, side, known.as_ref(), slots);
            // A piece whose cubic put the event far from where the partial
            // step lands (its stages ran far past Σ, where the side's
            // expression need not mean anything) is taken in halves.
            let landed = self.breaches(&s, side)[which];
            let near =
                R::from_f64(0.01) * Real::abs(at_start[which]) + R::EPSILON * R::from_f64(64.0);
            let far = Real::abs(landed) > near || !landed.is_finite();
            if far && piece > smallest {
                piece = piece * R::HALF;
                events -= 1;
                continue;
            }
            let to = match side {
                Side::Sliding if which == 0 => Side::Minus,
                Side::Sliding => Side::Plus,
                _ => sigma_rule(s[2 * n + 1].to_f64(), s[2 * n + 2].to_f64()),
            };
            if in_window {
                tally.shares[side as usize] += part.to_f64();
                tally.switches += (to != side) as u32;
            }
            if let Some(w) = tangent.as_mut() {
                self.tangent_step(t, part, &x, side, w);
                let at: Vec<f64> = xe[..n].iter().map(|v| v.to_f64()).collect();
                let s = self.sys.saltation(
                    side,
                    to,
                    (t + part).to_f64(),
                    &at,
                    self.p64,
                    &mut Vec::new(),
                );
                salt(&s, n, w.w);
            }
            x = xe;
            known = Some(s);
            if to == Side::Sliding && side != Side::Sliding {
                self.land_on_sigma(t + part, &mut x, s[2 * n], p, gradient);
                known = None;
            }
            side = to;
            (t, remaining) = (t + part, remaining - part);
            piece = remaining;
        }
        (x, side, known.map(|s| (t, s)))
    }

    /// The tangent basis over a step of `dt` from (t, x) on `side`: RK4 on
    /// the state and its variational equations together, in f64, the
    /// field and its Jacobian from one tape (its parameters' part taken
    /// once), in fixed arrays.
    fn tangent_step(&self, t: R, dt: R, x: &LaneState<R>, side: Side, tangent: &mut Tangent) {
        const N2: usize = MAX_STATES * MAX_STATES;
        let sys = self.sys;
        let n = sys.dimension();
        let (t, dt) = (t.to_f64(), dt.to_f64());
        let mut x0 = [0.0; MAX_STATES];
        for i in 0..n {
            x0[i] = x[i].to_f64();
        }
        let Tangent { w, slots } = tangent;
        let slots = &mut slots[side as usize];
        let nn = n * n;
        let mut fj = [0.0; MAX_STATES + N2];
        // (f, J v) at (t, y, v), into f and g.
        let mut rate = |t: f64, y: &[f64], v: &[f64], f: &mut [f64], g: &mut [f64]| {
            sys.variational_moving(side, t, y, slots, &mut fj[..n + nn]);
            let (fy, jac) = fj.split_at(n);
            f[..n].copy_from_slice(fy);
            // The sums in the order the block takes them.
            for k in 0..n {
                for i in 0..n {
                    let mut acc = jac[i * n] * v[k * n];
                    for j in 1..n {
                        acc += jac[i * n + j] * v[k * n + j];
                    }
                    g[k * n + i] = acc;
                }
            }
        };
        // a + c k, into out.
        fn ahead(a: &[f64], k: &[f64], c: f64, out: &mut [f64]) {
            for ((o, &a), &k) in out.iter_mut().zip(a).zip(k) {
                *o = a + c * k;
            }
        }
        let w0 = &mut [0.0; N2][..nn];
        w0.copy_from_slice(&w[..nn]);
        let x0 = &x0[..n];
        let (mut f, mut g) = ([[0.0; MAX_STATES]; 3], [[0.0; N2]; 4]);
        let (mut ya, mut va) = ([0.0; MAX_STATES], [0.0; N2]);
        let half = dt / 2.0;
        rate(t, x0, w0, &mut f[0], &mut g[0]);
        ahead(x0, &f[0][..n], half, &mut ya[..n]);
        ahead(w0, &g[0][..nn], half, &mut va[..nn]);
        rate(t + half, &ya[..n], &va[..nn], &mut f[1], &mut g[1]);
        ahead(x0, &f[1][..n], half, &mut ya[..n]);
        ahead(w0, &g[1][..nn], half, &mut va[..nn]);
        rate(t + half, &ya[..n], &va[..nn], &mut f[2], &mut g[2]);
        ahead(x0, &f[2][..n], dt, &mut ya[..n]);
        ahead(w0, &g[2][..nn], dt, &mut va[..nn]);
        let mut unused = [0.0; MAX_STATES];
        rate(t + dt, &ya[..n], &va[..nn], &mut unused, &mut g[3]);
        for q in 0..nn {
            w[q] = w0[q] + dt / 6.0 * (g[0][q] + 2.0 * (g[1][q] + g[2][q]) + g[3][q]);
        }
    }

    /// One Newton step along ∇h onto Σ.
    fn land_on_sigma(&self, t: R, x: &mut LaneState<R>, h: R, p: &[R], slots: &mut Vec<R>) {
        let n = self.sys.dimension();
        let mut g = [R::ZERO; MAX_STATES + 1];
        self.sys.gradient_in(t, &x[..n], p, slots, &mut g[..n + 1]);
        let norm2 = g[..n].iter().fold(R::ZERO, |a, &v| a + v * v);
        if norm2 > R::ZERO {
            for i in 0..n {
                x[i] -= h * g[i] / norm2;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::system::SHIPPED;

    /// Every shipped model twice: its tapes compiled for this CPU, and
    /// kept interpreted.
    fn shipped_pairs() -> Vec<(System, System)> {
        SHIPPED
            .iter()
            .map(|(name, _)| {
                let interpreted = System::shipped(name).unwrap();
                let compiled = interpreted.clone();
                interpreted.keep_interpreted();
                compiled
                    .compile(crate::ensemble::cpu::simd_features())
                    .unwrap_or_else(|why| panic!("{name}'s tapes did not compile: {why}"));
                (compiled, interpreted)
            })
            .collect()
    }

    /// Where h is affine in t and x, its breach located on the cubic of
    /// its own values and rates is the breach located by evaluating h's
    /// tape along the piece's Hermite state (the shipped models' h are
    /// all affine; x² − 1 is not).
    #[test]
    fn an_affine_switching_function_is_located_on_its_own_cubic() {
        let curved = System::parse(
            "curved",
            "curved.toml",
            "name = \"c\"\nswitching = \"x*x - 1\"\n[[state]]\nname = \"x\"\n\
             [field]\nminus = [\"1\"]\nplus = [\"-1\"]\n"
                .as_bytes(),
        )
        .unwrap();
        assert!(!curved.level_is_affine());
        let mut seed = 5u64;
        let mut next = || uniform(&mut seed);
        for (name, _) in SHIPPED {
            let sys = System::shipped(name).unwrap();
            assert!(sys.level_is_affine(), "{name}");
            let n = sys.dimension();
            let p: Vec<f64> = sys.params.iter().map(|q| q.default).collect();
            let mut slots = Vec::new();
            sys.rule_fixed(false, &p, &mut slots);
            let (mut grad, mut scratch) = (vec![0.0; n], Vec::new());
            let mut checked = 0;
            while checked < 20 {
                let draw = |next: &mut dyn FnMut() -> f64| -> Vec<f64> {
                    (0..n).map(|_| 4.0 * next() - 2.0).collect()
                };
                let (mut x, k0, mut y, k1) = (
                    draw(&mut next),
                    draw(&mut next),
                    draw(&mut next),
                    draw(&mut next),
                );
                let (t, piece) = (3.0 * next(), 0.05 + 0.1 * next());
                let h = |t: f64, x: &[f64], slots: &mut Vec<f64>| {
                    let mut out = [0.0];
                    sys.rule_moving(false, t, x, slots, &mut out);
                    out[0]
                };
                // The ends moved along ∇h to h = −a and h = b: a piece
                // that crosses Σ.
                let (a, b) = (next(), next());
                for (z, tz, target) in [(&mut x, t, -a), (&mut y, t + piece, b)] {
                    let gap = target - h(tz, z, &mut slots);
                    sys.gradient(tz, z, &p, &mut scratch, &mut grad);
                    let norm2: f64 = grad.iter().map(|g| g * g).sum();
                    for (zi, gi) in z.iter_mut().zip(&grad) {
                        *zi += gap * gi / norm2;
                    }
                }
                let (g0, g1) = (h(t, &x, &mut slots), h(t + piece, &y, &mut slots));
                if !(g0 <= 0.0 && g1 > 0.0) {
                    continue;
                }
                // The rates along k0 and k1: ∇h·k + ∂h/∂t.
                let mut rate = |t: f64, x: &[f64], k: &[f64]| {
                    let h_t = sys.gradient(t, x, &p, &mut scratch, &mut grad);
                    grad.iter().zip(k).map(|(g, k)| g * k).sum::<f64>() + h_t
                };
                let (r0, r1) = (rate(t, &x, &k0), rate(t + piece, &y, &k1));
                let cubic = affine_locate(piece, g0, r0, g1, r1);
                let on_tape = lane_math::illinois(
                    |u: f64| {
                        let mut xh = vec![0.0; n];
                        hermite(u, piece, &x, &k0, &y, &k1, &mut xh);
                        h(t + u * piece, &xh, &mut slots)
                    },
                    g0,
                    g1,
                );
                assert!(
                    (cubic - on_tape).abs() <= 1e-12,
                    "{name}: {cubic} on the cubic, {on_tape} on the tape"
                );
                checked += 1;
            }
        }
    }

    /// A uniform number in [0, 1) from a 64-bit LCG.
    fn uniform(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The compiled RK4 step gives the bits of the step taken stage by
    /// stage through the interpreted tapes, on a block (with the forcing
    /// from a table of phases, and without) and on a lone lane, in f32 and
    /// f64, for every shipped model, every lane on its own point and side,
    /// on a block with sliding lanes and on one without.
    #[test]
    fn the_compiled_step_is_the_interpreted_step_bit_for_bit() {
        fn check<R: Real + Scalar + Lane + std::fmt::Debug>(
            compiled: &System,
            interpreted: &System,
        ) {
            let n = compiled.dimension();
            let width = 2 * n + STAGE_EXTRA;
            let mut seed = 11u64;
            let mut next = || uniform(&mut seed);
            let p: Vec<[R; LANES]> = compiled
                .params
                .iter()
                .map(|q| std::array::from_fn(|_| R::from_f64(q.default * (0.5 + next()))))
                .collect();
            let x: Vec<[R; LANES]> = (0..n)
                .map(|_| std::array::from_fn(|_| R::from_f64(6.0 * next() - 3.0)))
                .collect();
            let k1: Vec<[R; LANES]> = (0..n)
                .map(|_| std::array::from_fn(|_| R::from_f64(2.0 * next() - 1.0)))
                .collect();
            let t: [R; LANES] = std::array::from_fn(|_| R::from_f64(10.0 * next()));
            let h: [R; LANES] = std::array::from_fn(|_| R::from_f64(0.05 * next()));
            // Blocks with sliding lanes, and without (the compiled step's
            // loop without the sliding field).
            for sides in [3, 2] {
                let side: [Side; LANES] = std::array::from_fn(|l| Side::ALL[l % sides]);
                let mut outs = Vec::new();
                // The compiled step with its forcing from a table of phases (of
                // one phase: this t), without one, and the interpreted step.
                for (sys, tabled) in [(compiled, true), (compiled, false), (interpreted, false)] {
                    let mut slots = Vec::new();
                    sys.stage_fixed(&p, &mut slots);
                    let table = sys
                        .stage_table(std::iter::once(t), h, &slots)
                        .filter(|_| tabled);
                    if tabled && matches!(compiled.clock, crate::core::system::Clock::Forced { .. })
                    {
                        assert!(table.is_some(), "{}: no table of phases", compiled.id);
                    }
                    let mut scratch = [k1.clone(), k1.clone(), k1.clone()];
                    let (mut y, mut end) = (x.clone(), vec![[R::ZERO; LANES]; width]);
                    block_rk4(
                        sys,
                        &mut slots,
                        &mut scratch,
                        &t,
                        &h,
                        &side,
                        &x,
                        &k1,
                        &mut y,
                        &mut end,
                        table.as_ref().map(|(_, row)| &row[..]),
                    );
                    // Lane 5 alone.
                    let lane = LaneStep::<R> {
                        sys,
                        cap: 1,
                        real: std::marker::PhantomData,
                        p64: &[],
                    };
                    let mut fixed = LaneFixed::new(sys, &p, 5);
                    let mut xl = [R::ZERO; MAX_STATES];
                    for i in 0..n {
                        xl[i] = x[i][5];
                    }
                    let piece = lane.rk4(t[5], h[5], &xl, side[5], None, &mut fixed.stage);
                    outs.push(format!("{y:?} {end:?} {:?} {:?}", piece.y, piece.end));
                }
                assert_eq!(outs[0], outs[2], "{}, tabled, {sides} sides", compiled.id);
                assert_eq!(outs[1], outs[2], "{}, {sides} sides", compiled.id);
            }
        }
        for (compiled, interpreted) in shipped_pairs() {
            check::<f32>(&compiled, &interpreted);
            check::<f64>(&compiled, &interpreted);
        }
    }

    /// The compiled location of an event on a piece's Hermite cubic gives
    /// the u that the Illinois method finds through the interpreted rule
    /// tapes, bit for bit, off Σ and while sliding, in f32 and f64, for
    /// every shipped model.
    #[test]
    fn the_compiled_location_is_the_interpreted_one_bit_for_bit() {
        fn check<R: Real + Scalar + Lane>(compiled: &System, interpreted: &System, seed: &mut u64) {
            let n = compiled.dimension();
            let p: Vec<R> = compiled
                .params
                .iter()
                .map(|q| R::from_f64(q.default * (0.5 + uniform(seed))))
                .collect();
            let mut located = 0;
            for _ in 0..2000 {
                let mut args = vec![R::ZERO; 4 + 4 * n];
                args[0] = R::from_f64(10.0 * uniform(seed));
                args[1] = R::from_f64(0.1 * uniform(seed));
                // x, k0, y and k1 wide enough that Σ of every model lies
                // between some of them (the paper's at x₃ = 10).
                for v in &mut args[4..] {
                    *v = R::from_f64(24.0 * uniform(seed) - 12.0);
                }
                let round = uniform(seed);
                let side = Side::ALL[(round * 3.0) as usize];
                let which = (uniform(seed) < 0.5) as u8 * (side == Side::Sliding) as u8;
                let sliding = side == Side::Sliding;
                let mut slots = Vec::new();
                interpreted.rule_fixed(sliding, &p, &mut slots);
                let (t, piece) = (args[0], args[1]);
                let a = args.clone();
                let mut g = |u: R| {
                    let mut xh = vec![R::ZERO; n];
                    hermite(
                        u,
                        piece,
                        &a[4..4 + n],
                        &a[4 + n..4 + 2 * n],
                        &a[4 + 2 * n..4 + 3 * n],
                        &a[4 + 3 * n..],
                        &mut xh,
                    );
                    let mut s = [R::ZERO; 3];
                    let k = if sliding { 3 } else { 1 };
                    interpreted.rule_moving(sliding, t + u * piece, &xh, &mut slots, &mut s[..k]);
                    lane_math::breach(side as u8, which, s[0], s[1], s[2])
                };
                let (g0, g1) = (g(R::ZERO), g(R::ONE));
                if !(g0 <= R::ZERO && g1 > R::ZERO) {
                    continue;
                }
                (args[2], args[3]) = (g0, g1);
                let by_hand = lane_math::illinois(g, g0, g1);
                let mut slots = Vec::new();
                compiled.rule_fixed(sliding, &p, &mut slots);
                let u = compiled
                    .rule_locate(side, which, &args, &slots)
                    .expect("a compiled location");
                assert_eq!(
                    u.to_f64().to_bits(),
                    by_hand.to_f64().to_bits(),
                    "{}",
                    compiled.id
                );
                located += 1;
            }
            assert!(
                located >= 20,
                "{}: only {located} pieces crossed",
                compiled.id
            );
        }
        let mut seed = 3u64;
        for (compiled, interpreted) in shipped_pairs() {
            check::<f32>(&compiled, &interpreted, &mut seed);
            check::<f64>(&compiled, &interpreted, &mut seed);
        }
    }

    /// A block's tangent step moves each lane's basis to the bits the
    /// lane's own step gives it, on every side, compiled and interpreted,
    /// and leaves the lanes it is not given alone.
    #[test]
    fn a_blocks_tangent_step_is_each_lanes_own() {
        let mut seed = 5u64;
        let mut next = || uniform(&mut seed);
        for (compiled, interpreted) in shipped_pairs() {
            let name = &compiled.id;
            let n = compiled.dimension();
            let p: Vec<Vec<f64>> = (0..LANES)
                .map(|_| {
                    compiled
                        .params
                        .iter()
                        .map(|q| q.default * (0.5 + next()))
                        .collect()
                })
                .collect();
            let p64: Vec<[f64; LANES]> = (0..p[0].len())
                .map(|j| std::array::from_fn(|l| p[l][j]))
                .collect();
            let x: Vec<[f64; LANES]> = (0..n)
                .map(|_| std::array::from_fn(|_| 4.0 * next() - 2.0))
                .collect();
            let w0: Vec<[f64; LANES]> = (0..n * n)
                .map(|_| std::array::from_fn(|_| 2.0 * next() - 1.0))
                .collect();
            let t: [f64; LANES] = std::array::from_fn(|_| 10.0 * next());
            let dt: [f64; LANES] = std::array::from_fn(|_| 0.02 * next());
            let side: [Side; LANES] = std::array::from_fn(|l| Side::ALL[l % 3]);
            let on: [bool; LANES] = std::array::from_fn(|l| l % 7 != 3);
            for sys in [&compiled, &interpreted] {
                let mut w = w0.clone();
                BlockTangent::new(sys, &p64).step(sys, &t, &dt, &x, &side, &on, &mut w);
                let lane = LaneStep::<f64> {
                    sys,
                    cap: 1,
                    real: std::marker::PhantomData,
                    p64: &[],
                };
                for l in 0..LANES {
                    let mut own = [0.0; MAX_STATES * MAX_STATES];
                    for q in 0..n * n {
                        own[q] = w0[q][l];
                    }
                    if on[l] {
                        let mut slots: Variational = Default::default();
                        for (s, slots) in Side::ALL.into_iter().zip(&mut slots) {
                            sys.variational_fixed(s, &p[l], slots);
                        }
                        let mut xl = [0.0; MAX_STATES];
                        for i in 0..n {
                            xl[i] = x[i][l];
                        }
                        let tangent = Tangent {
                            w: &mut own,
                            slots: &mut slots,
                        };
                        lane.tangent_step(t[l], dt[l], &xl, side[l], &mut { tangent });
                    }
                    for q in 0..n * n {
                        assert_eq!(w[q][l].to_bits(), own[q].to_bits(), "{name}, lane {l}, {q}");
                    }
                }
            }
        }
    }
}
