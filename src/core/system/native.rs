//! A model's hot tapes as machine code, compiled at run time: the stage of
//! a fixed step, the rules of the sides and the variational equations are
//! written out as Rust (one function per tape and number kind, each slot of
//! the tape one `let`, in the tape's order, with the operations of
//! `lane_math` as the interpreter takes them), compiled by this machine's
//! `rustc` into a shared library kept in a cache folder, and loaded. Each
//! value is computed by the same operations in the same order as on the
//! tapes' interpreter, so the results are the same bit for bit; where no
//! `rustc` is found, or it fails, the interpreter runs and says why.
//!
//! The cache key is the code, the compiler's version and the instruction
//! set it is compiled for, so that a library is never loaded on a machine
//! or with a model it was not made for. `SLIDEMAP_NATIVE=off` keeps the
//! interpreter; `SLIDEMAP_CACHE` names the cache folder.

use super::expr::{Cmp, Op, Scalar, Tape, Var};
pub use super::expr::{Flavour, BLOCK};
use std::collections::HashMap;
use std::ffi::{c_void, CString};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

/// One compiled tape's entry: (t, x, slots, out), each an array of the
/// flavour's numbers.
type Entry = unsafe extern "C" fn(*const c_void, *const c_void, *const c_void, *mut c_void);

/// A compiled RK4 step's entry: (t, dt, side, x, k1, slots, y, end, row),
/// row the step's phase in a forced model's table of phases (read by the
/// step that takes its forcing from the table, null for the other).
type StepEntry = unsafe extern "C" fn(
    *const c_void,
    *const c_void,
    *const u8,
    *const c_void,
    *const c_void,
    *const c_void,
    *mut c_void,
    *mut c_void,
    *const c_void,
);

/// What a compiled RK4 step reads: each lane's step of `dt` from (t, x)
/// on its side (`side`, as `Side as u8`), given the slopes `k1` at the
/// start and the stage tape's fixed slots; with `row` (the step's phase in
/// a table of phases) the values that move with t alone are read from it.
#[derive(Clone, Copy)]
pub struct StepIn<'a, T> {
    pub t: T,
    pub dt: T,
    pub side: &'a [u8],
    pub x: &'a [T],
    pub k1: &'a [T],
    pub slots: &'a [T],
    pub row: Option<&'a [T]>,
}

/// A compiled tape's entries, one per flavour it has; where it is a stage
/// tape, its RK4 step's, and on blocks the step that reads a table of
/// phases and the function that makes the table's rows (an [`Entry`] of
/// (t, dt, slots, row)); and its shape.
struct Compiled {
    entries: [Option<Entry>; 4],
    /// A rule tape's event location on a lane, an [`Entry`] of (the
    /// numbers t, piece, g0, g1 and the piece's x, k0, y, k1; the side and
    /// the rule's number as bytes; slots; u).
    locates: [Option<Entry>; 4],
    steps: [Option<StepEntry>; 4],
    tabled: [Option<StepEntry>; 4],
    times: [Option<Entry>; 4],
    shape: Shape,
}

/// What a compiled tape reads and writes, checked before every call.
#[derive(Debug, Clone, Copy)]
struct Shape {
    states: usize,
    split: usize,
    outputs: usize,
    /// The values per phase and offset of a table of phases.
    timed: usize,
}

/// A tape to compile: its name in the library and the flavours it runs on.
pub struct Hot<'a> {
    pub name: &'static str,
    pub tape: &'a Tape,
    pub flavours: &'a [Flavour],
    /// Whether it is a stage tape (f₋, f₊, h, K₋, K₊, ...) whose RK4 step
    /// is compiled too.
    pub rk4: bool,
    /// Whether it is a rule tape (h, or h, K₋, K₊) whose event location
    /// on a lane is compiled too.
    pub locate: bool,
}

/// A loaded library of compiled tapes.
pub struct Library {
    entries: Vec<Compiled>,
    /// The library file.
    pub path: PathBuf,
    /// What it took to have it ready: the compile, or only the load of a
    /// cached one.
    pub seconds: f64,
    pub cached: bool,
}

impl std::fmt::Debug for Library {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.debug_struct("Library")
            .field("path", &self.path)
            .field("tapes", &self.entries.len())
            .finish()
    }
}

impl Library {
    /// Runs compiled tape `k` where it has code for `T`; false where it has
    /// none (the caller then interprets the tape).
    #[inline(always)]
    pub fn run<T: Scalar>(&self, k: usize, t: T, x: &[T], slots: &[T], out: &mut [T]) -> bool {
        let Some(flavour) = T::FLAVOUR else {
            return false;
        };
        let Compiled { entries, shape, .. } = &self.entries[k];
        let Some(entry) = entries[flavour.index()] else {
            return false;
        };
        assert!(
            x.len() >= shape.states && slots.len() >= shape.split && out.len() >= shape.outputs,
            "a compiled tape called with arrays shorter than its own"
        );
        // SAFETY: `T::FLAVOUR` says T is the entry's number (a machine
        // float, or an array of BLOCK of them), and the lengths were
        // checked against what the entry reads and writes.
        unsafe {
            entry(
                (&t as *const T).cast(),
                x.as_ptr().cast(),
                slots.as_ptr().cast(),
                out.as_mut_ptr().cast(),
            );
        }
        true
    }

    /// Runs the compiled RK4 step of stage tape `k` where it has one for
    /// `T` (see `emit_rk4` for what it reads and writes): the end state
    /// into `y` and the stage there into `end`; false where it has none.
    #[inline(always)]
    pub fn rk4<T: Scalar>(&self, k: usize, step: StepIn<T>, y: &mut [T], end: &mut [T]) -> bool {
        let Some(flavour) = T::FLAVOUR else {
            return false;
        };
        let Compiled {
            steps,
            tabled,
            shape,
            ..
        } = &self.entries[k];
        let n = shape.states;
        let StepIn {
            t,
            dt,
            side,
            x,
            k1,
            slots,
            row,
        } = step;
        assert!(
            side.len() >= flavour.width()
                && x.len() >= n
                && k1.len() >= n
                && y.len() >= n
                && slots.len() >= shape.split
                && end.len() >= shape.outputs
                && row.is_none_or(|r| r.len() >= 2 * shape.timed),
            "a compiled step called with arrays shorter than its own"
        );
        let entries = if row.is_some() { tabled } else { steps };
        let Some(entry) = entries[flavour.index()] else {
            return false;
        };
        // SAFETY: as in `run`: T is the entry's number, and every array is
        // at least as long as what the entry reads or writes (the step
        // without a table does not read its row).
        unsafe {
            entry(
                (&t as *const T).cast(),
                (&dt as *const T).cast(),
                side.as_ptr(),
                x.as_ptr().cast(),
                k1.as_ptr().cast(),
                slots.as_ptr().cast(),
                y.as_mut_ptr().cast(),
                end.as_mut_ptr().cast(),
                row.map_or(std::ptr::null(), |r| r.as_ptr().cast()),
            );
        }
        true
    }

    /// The first u in (0, 1] where rule `which` of side `side` (as
    /// `lane_math::breach` numbers them) is breached on a piece's Hermite
    /// cubic, by `lane_math::illinois` on rule tape `k` compiled with it:
    /// `args` holds t, the piece, the breach at its start and end, then its
    /// x, k0, y and k1. None where the tape has no such code for `T`.
    pub fn locate<T: Scalar>(
        &self,
        k: usize,
        args: &[T],
        codes: [u8; 2],
        slots: &[T],
    ) -> Option<T> {
        let flavour = T::FLAVOUR?;
        let c = &self.entries[k];
        let entry = c.locates[flavour.index()]?;
        assert!(
            args.len() >= 4 + 4 * c.shape.states && slots.len() >= c.shape.split,
            "a compiled location called with arrays shorter than its own"
        );
        let mut u = [args[0]];
        // SAFETY: as in `run`: T is the entry's number, and every array is
        // at least as long as what the entry reads or writes.
        unsafe {
            entry(
                args.as_ptr().cast(),
                codes.as_ptr().cast(),
                slots.as_ptr().cast(),
                u.as_mut_ptr().cast(),
            );
        }
        Some(u[0])
    }

    /// The values per phase and offset of stage tape `k`'s table of
    /// phases, where it has code to make one for `T` (else None).
    pub fn timed<T: Scalar>(&self, k: usize) -> Option<usize> {
        let c = &self.entries[k];
        T::FLAVOUR
            .filter(|f| c.times[f.index()].is_some())
            .map(|_| c.shape.timed)
    }

    /// Stage tape `k`'s table row at step start `t` with step `dt`: its
    /// values that move with t alone at t + dt/2, then at t + dt; false
    /// where it has no code for `T`.
    pub fn times<T: Scalar>(&self, k: usize, t: T, dt: T, slots: &[T], row: &mut [T]) -> bool {
        let Some(flavour) = T::FLAVOUR else {
            return false;
        };
        let c = &self.entries[k];
        let Some(entry) = c.times[flavour.index()] else {
            return false;
        };
        assert!(slots.len() >= c.shape.split && row.len() >= 2 * c.shape.timed);
        // SAFETY: as in `run`; the entry reads dt where others read x.
        unsafe {
            entry(
                (&t as *const T).cast(),
                (&dt as *const T).cast(),
                slots.as_ptr().cast(),
                row.as_mut_ptr().cast(),
            );
        }
        true
    }
}

/// The Rust text of the tapes, with the shared arithmetic in front.
pub fn source(states: usize, hot: &[Hot]) -> String {
    let mut s = String::from(
        "#![allow(warnings)]\n// Compiled by slidemap from a model's tapes.\n\
         use std::ffi::c_void;\n",
    );
    s.push_str(
        &include_str!("lane_math.rs")
            .lines()
            .filter(|l| !l.starts_with("//!"))
            .collect::<Vec<_>>()
            .join("\n"),
    );
    s.push('\n');
    for h in hot {
        for &f in h.flavours {
            emit(&mut s, h.name, h.tape, states, f);
            if h.locate && f.width() == 1 {
                emit_locate(&mut s, h.name, h.tape, states, f);
            }
            if h.rk4 {
                emit_rk4(&mut s, h.name, h.tape, states, f, false);
                if f.width() > 1 {
                    emit_rk4(&mut s, h.name, h.tape, states, f, true);
                    emit_times(&mut s, h.name, h.tape, f);
                }
            }
        }
    }
    s
}

/// One tape in one flavour, as a function named `<name>_<flavour>`.
fn emit(s: &mut String, name: &str, tape: &Tape, states: usize, f: Flavour) {
    let (r, w) = (f.real(), f.width());
    let split = tape.split();
    let _ = writeln!(
        s,
        "#[no_mangle]\npub unsafe extern \"C\" fn {name}_{tag}(t: *const c_void, x: *const c_void, \
         s: *const c_void, out: *mut c_void) {{\n\
         let t = &*(t as *const [{r}; {w}]);\n\
         let x = &*(x as *const [[{r}; {w}]; {states}]);\n\
         let s = &*(s as *const [[{r}; {w}]; {split}]);\n\
         let out = &mut *(out as *mut [[{r}; {w}]; {n}]);\n\
         for l in 0..{w} {{",
        tag = f.tag(),
        n = tape.output_slots().len(),
    );
    load_fixed(s, tape, r);
    let outs = body(s, tape, r, "v", &|i| format!("x[{i}][l]"), "t[l]", &|_| {
        Given::No
    });
    for (o, v) in outs.iter().enumerate() {
        let _ = writeln!(s, "out[{o}][l] = {v};");
    }
    s.push_str("}\n}\n");
}

/// The RK4 step of a stage tape in one flavour, as `<name>_rk4_<flavour>`:
/// each lane's step of dt[l] from (t[l], x) on its side (given the slopes
/// k1 at the start), its end state into y and the stage there into end,
/// with the operations, in their order, of the ensemble's RK4 on the
/// interpreted stage (`ensemble::model`): x + c k, the stage at t + c, the
/// field of the lane's side, x + dt/6 (k1 + 2 (k2 + k3) + k4).
fn emit_rk4(s: &mut String, name: &str, tape: &Tape, n: usize, f: Flavour, tabled: bool) {
    let (r, w) = (f.real(), f.width());
    let split = tape.split();
    let width = tape.output_slots().len();
    let timed = Timed::of(tape);
    let count = timed.frontier.len();
    let kind = if tabled { "rk4t" } else { "rk4" };
    let _ = writeln!(
        s,
        "#[no_mangle]\npub unsafe extern \"C\" fn {name}_{kind}_{tag}(t: *const c_void, dt: *const c_void, \
         side: *const u8, x: *const c_void, k1: *const c_void, s: *const c_void, y: *mut c_void, \
         end: *mut c_void, tab: *const c_void) {{\n\
         let t = &*(t as *const [{r}; {w}]);\n\
         let dt = &*(dt as *const [{r}; {w}]);\n\
         let side = &*(side as *const [u8; {w}]);\n\
         let x = &*(x as *const [[{r}; {w}]; {n}]);\n\
         let k1 = &*(k1 as *const [[{r}; {w}]; {n}]);\n\
         let s = &*(s as *const [[{r}; {w}]; {split}]);\n\
         let y = &mut *(y as *mut [[{r}; {w}]; {n}]);\n\
         let end = &mut *(end as *mut [[{r}; {w}]; {width}]);",
        tag = f.tag(),
    );
    if tabled {
        let _ = writeln!(
            s,
            "let tab = &*(tab as *const [[{r}; {w}]; {}]);",
            2 * count
        );
    }
    // With a table, the slots that move with t alone are read from it: at
    // t + dt/2 (the second and third stages) and at t + dt (the fourth and
    // the end).
    let given = |offset: usize| {
        let timed = &timed;
        move |k: usize| match timed.frontier.iter().position(|&f| f == k) {
            _ if !tabled => Given::No,
            Some(j) => Given::From(format!("tab[{}][l]", offset * count + j)),
            None if timed.only[k] => Given::Unused,
            None => Given::No,
        }
    };
    // The loop over the lanes, with the sliding field where a lane of the
    // block slides, or without it (`off_field`: the same values on the
    // other sides, without the sliding field's division).
    let lanes = |s: &mut String, sliding: bool| {
        let _ = writeln!(
            s,
            "for l in 0..{w} {{\nlet side = side[l];\nlet ts = t[l];\nlet h = dt[l];\nlet half = h * 0.5;"
        );
        load_fixed(s, tape, r);
        for i in 0..n {
            let _ = writeln!(s, "let x_{i} = x[{i}][l];\nlet k1_{i} = k1[{i}][l];");
        }
        // The field of the lane's side from a stage's outputs.
        let field = |s: &mut String, outs: &[String], k: &str| {
            let (km, kp) = (&outs[2 * n + 1], &outs[2 * n + 2]);
            for i in 0..n {
                let (minus, plus) = (&outs[i], &outs[n + i]);
                let _ = if sliding {
                    writeln!(
                        s,
                        "let {k}_{i}: {r} = side_field({minus}, {plus}, {km}, {kp}, side);"
                    )
                } else {
                    writeln!(s, "let {k}_{i}: {r} = off_field({minus}, {plus}, side);")
                };
            }
        };
        for (stage, (c, from)) in [("half", "k1"), ("half", "k2"), ("h", "k3")]
            .iter()
            .enumerate()
        {
            for i in 0..n {
                let _ = writeln!(s, "let y{stage}_{i}: {r} = x_{i} + {c} * {from}_{i};");
            }
            let _ = writeln!(s, "let t{stage}: {r} = ts + {c};");
            let outs = body(
                s,
                tape,
                r,
                &format!("a{stage}_"),
                &|i| format!("y{stage}_{i}"),
                &format!("t{stage}"),
                &given(stage / 2),
            );
            field(s, &outs, &format!("k{}", stage + 2));
        }
        let _ = writeln!(s, "let sixth = (1.0f64 / 6.0) as {r};");
        for i in 0..n {
            let _ = writeln!(
                s,
                "let ye_{i}: {r} = x_{i} + h * sixth * (k1_{i} + 2.0 * (k2_{i} + k3_{i}) + k4_{i});\n\
                 y[{i}][l] = ye_{i};"
            );
        }
        let _ = writeln!(s, "let te: {r} = ts + h;");
        let outs = body(s, tape, r, "e_", &|i| format!("ye_{i}"), "te", &given(1));
        for (o, v) in outs.iter().enumerate() {
            let _ = writeln!(s, "end[{o}][l] = {v};");
        }
        s.push_str("}\n");
    };
    s.push_str("if side.iter().any(|&s| s == 2) {\n");
    lanes(s, true);
    s.push_str("} else {\n");
    lanes(s, false);
    s.push_str("}\n}\n");
}

/// A rule tape's event location on a lane, as `<name>_locate_<flavour>`:
/// `lane_math::illinois` on the breach of the rule (`lane_math::breach`)
/// along the piece's Hermite cubic (`lane_math::hermite`), the tape
/// written out inside, with the operations the ensemble takes them in.
fn emit_locate(s: &mut String, name: &str, tape: &Tape, n: usize, f: Flavour) {
    let r = f.real();
    let split = tape.split();
    let _ = writeln!(
        s,
        "#[no_mangle]\npub unsafe extern \"C\" fn {name}_locate_{tag}(a: *const c_void, c: *const c_void, \
         s: *const c_void, out: *mut c_void) {{\n\
         let a = &*(a as *const [{r}; {args}]);\n\
         let c = &*(c as *const [u8; 2]);\n\
         let s = &*(s as *const [[{r}; 1]; {split}]);\n\
         let out = &mut *(out as *mut [{r}; 1]);\n\
         let l = 0;",
        tag = f.tag(),
        args = 4 + 4 * n,
    );
    load_fixed(s, tape, r);
    let _ = writeln!(
        s,
        "let (t, piece, g0, g1) = (a[0], a[1], a[2], a[3]);\n\
         let (x, k0, y, k1) = (&a[4..{n1}], &a[{n1}..{n2}], &a[{n2}..{n3}], &a[{n3}..{n4}]);\n\
         let g = |u: {r}| -> {r} {{\n\
         let mut xh = [0.0 as {r}; {n}];\n\
         hermite(u, piece, x, k0, y, k1, &mut xh);\n\
         let tt = t + u * piece;",
        n1 = 4 + n,
        n2 = 4 + 2 * n,
        n3 = 4 + 3 * n,
        n4 = 4 + 4 * n,
    );
    let outs = body(s, tape, r, "v", &|i| format!("xh[{i}]"), "tt", &|_| {
        Given::No
    });
    let (h, km, kp) = match &outs[..] {
        [h, km, kp] => (h, km, kp),
        [h] => (h, h, h),
        _ => unreachable!("a rule tape gives h, or h, K₋ and K₊"),
    };
    let _ = writeln!(
        s,
        "breach(c[0], c[1], {h}, {km}, {kp})\n}};\nout[0] = illinois(g, g0, g1);\n}}"
    );
}

/// The slots of a tape that move with t alone (not with x): a forced
/// model's forcing, which a block's steps can take from a table of its
/// phases.
struct Timed {
    /// Whether each slot moves with t alone.
    only: Vec<bool>,
    /// Those of them that a slot moving with x, or an output, reads.
    frontier: Vec<usize>,
}

impl Timed {
    fn of(tape: &Tape) -> Timed {
        let (ops, split) = (tape.ops(), tape.split());
        let mut only = vec![false; ops.len()];
        for (k, op) in ops.iter().enumerate().skip(split) {
            only[k] = match op {
                Op::Var(Var::Time) => true,
                Op::Var(_) => false,
                op => op
                    .children()
                    .all(|c| (c as usize) < split || only[c as usize]),
            };
        }
        let mut read = vec![false; ops.len()];
        for (k, op) in ops.iter().enumerate().skip(split) {
            if !only[k] {
                for c in op.children() {
                    read[c as usize] = true;
                }
            }
        }
        for &o in tape.output_slots() {
            read[o as usize] = true;
        }
        let frontier = (split..ops.len()).filter(|&k| only[k] && read[k]).collect();
        Timed { only, frontier }
    }
}

/// How many values a stage tape's table of phases holds per phase and
/// offset: its slots that move with t alone and that the rest reads.
pub fn timed_width(tape: &Tape) -> usize {
    Timed::of(tape).frontier.len()
}

/// A stage tape's table row, as `<name>_times_<flavour>(t, dt, s, out)`:
/// each lane's slots that move with t alone, at t + dt/2 and at t + dt,
/// with the operations of the step (`emit_rk4`).
fn emit_times(s: &mut String, name: &str, tape: &Tape, f: Flavour) {
    let (r, w) = (f.real(), f.width());
    let split = tape.split();
    let timed = Timed::of(tape);
    let count = timed.frontier.len();
    let _ = writeln!(
        s,
        "#[no_mangle]\npub unsafe extern \"C\" fn {name}_times_{tag}(t: *const c_void, dt: *const c_void, \
         s: *const c_void, out: *mut c_void) {{\n\
         let t = &*(t as *const [{r}; {w}]);\n\
         let dt = &*(dt as *const [{r}; {w}]);\n\
         let s = &*(s as *const [[{r}; {w}]; {split}]);\n\
         let out = &mut *(out as *mut [[{r}; {w}]; {n}]);\n\
         for l in 0..{w} {{\n\
         let ts = t[l];\n\
         let h = dt[l];\n\
         let half = h * 0.5;",
        tag = f.tag(),
        n = 2 * count,
    );
    load_fixed(s, tape, r);
    let only = |k: usize| {
        if timed.only[k] {
            Given::No
        } else {
            Given::Unused
        }
    };
    for (offset, c) in ["half", "h"].iter().enumerate() {
        let _ = writeln!(s, "let tt{offset}: {r} = ts + {c};");
        let prefix = format!("b{offset}_");
        body(
            s,
            tape,
            r,
            &prefix,
            &|_| unreachable!("a slot that moves with t alone reads no state"),
            &format!("tt{offset}"),
            &only,
        );
        for (j, &k) in timed.frontier.iter().enumerate() {
            let _ = writeln!(s, "out[{}][l] = {prefix}{k};", offset * count + j);
        }
    }
    s.push_str("}\n}\n");
}

/// The fixed slots a tape's moving part or outputs read, each as `v<slot>`
/// from `s`.
fn load_fixed(s: &mut String, tape: &Tape, r: &str) {
    let split = tape.split();
    let mut read = vec![false; split];
    for op in &tape.ops()[split..] {
        for c in op.children() {
            if (c as usize) < split {
                read[c as usize] = true;
            }
        }
    }
    for &o in tape.output_slots() {
        if (o as usize) < split {
            read[o as usize] = true;
        }
    }
    for (k, _) in read.iter().enumerate().filter(|(_, &r)| r) {
        let _ = writeln!(s, "let v{k}: {r} = s[{k}][l];");
    }
}

/// What [`body`] does with a moving slot.
enum Given {
    /// Computes it.
    No,
    /// Takes it from this expression.
    From(String),
    /// Leaves it out (nothing the code emitted reads it).
    Unused,
}

/// A tape's moving slots as one `let` each, named `<prefix><slot>` (a
/// fixed slot is `v<slot>`), state i read as `state(i)` and the time as
/// `time`, except those `given` computes otherwise: the names of its
/// outputs.
fn body(
    s: &mut String,
    tape: &Tape,
    r: &str,
    prefix: &str,
    state: &dyn Fn(usize) -> String,
    time: &str,
    given: &dyn Fn(usize) -> Given,
) -> Vec<String> {
    let split = tape.split();
    let v = |c: u32| {
        if (c as usize) < split {
            format!("v{c}")
        } else {
            format!("{prefix}{c}")
        }
    };
    for (k, &op) in tape.ops().iter().enumerate().skip(split) {
        match given(k) {
            Given::No => {}
            Given::From(e) => {
                let _ = writeln!(s, "let {}: {r} = {e};", v(k as u32));
                continue;
            }
            Given::Unused => continue,
        }
        let e = match op {
            Op::Const(bits) => format!("f64::from_bits({bits:#x}) as {r}"),
            Op::Var(Var::State(i)) => state(i as usize),
            Op::Var(Var::Time) => time.into(),
            // Parameters never move: their nodes are all fixed slots.
            Op::Var(Var::Param(_)) => unreachable!("a parameter among a tape's moving slots"),
            Op::Neg(a) => format!("-{}", v(a)),
            Op::Add(a, b) => format!("{} + {}", v(a), v(b)),
            Op::Sub(a, b) => format!("{} - {}", v(a), v(b)),
            Op::Mul(a, b) => format!("{} * {}", v(a), v(b)),
            Op::Div(a, b) => format!("{} / {}", v(a), v(b)),
            Op::Powi(a, n) => format!("powi({}, {n}, 1.0)", v(a)),
            Op::Abs(a) => format!("{}.abs()", v(a)),
            Op::Sign(a) => format!("sign({} as f64) as {r}", v(a)),
            Op::Sqrt(a) => format!("{}.sqrt()", v(a)),
            Op::Exp(a) => format!("{}.exp()", v(a)),
            // The lanes' own sin and cos, on a lone lane too, as the
            // interpreter takes them for the ensemble.
            Op::Sin(a) => format!("sin_cos({} as f64).0 as {r}", v(a)),
            Op::Cos(a) => format!("sin_cos({} as f64).1 as {r}", v(a)),
            Op::Min(a, b) => format!("{}.min({})", v(a), v(b)),
            Op::Max(a, b) => format!("{}.max({})", v(a), v(b)),
            Op::MulAdd {
                a,
                b,
                c,
                neg_product,
                neg_addend,
            } => format!(
                "({}{}).mul_add({}, {}{})",
                if neg_product { "-" } else { "" },
                v(a),
                v(b),
                if neg_addend { "-" } else { "" },
                v(c)
            ),
            Op::Select {
                cmp,
                a,
                b,
                then,
                otherwise,
            } => format!(
                "if ({} as f64) {} ({} as f64) {{ {} }} else {{ {} }}",
                v(a),
                match cmp {
                    Cmp::Lt => "<",
                    Cmp::Le => "<=",
                },
                v(b),
                v(then),
                v(otherwise)
            ),
        };
        let _ = writeln!(s, "let {}: {r} = {e};", v(k as u32));
    }
    tape.output_slots().iter().map(|&o| v(o)).collect()
}

/// Whether the run-time compiled path is turned off (`SLIDEMAP_NATIVE=off`).
pub fn turned_off() -> bool {
    std::env::var("SLIDEMAP_NATIVE").is_ok_and(|v| v == "off" || v == "0")
}

/// The compiler: `$RUSTC`, `rustc` on the PATH, or rustup's.
fn rustc() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("RUSTC").filter(|p| !p.is_empty()) {
        return Some(PathBuf::from(p));
    }
    let on_path = std::env::var_os("PATH")
        .map(|p| {
            std::env::split_paths(&p)
                .map(|d| d.join("rustc"))
                .collect::<Vec<_>>()
        })
        .unwrap_or_default();
    let cargo_home = std::env::var_os("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| Path::new(&h).join(".cargo")));
    on_path
        .into_iter()
        .chain(cargo_home.map(|c| c.join("bin").join("rustc")))
        .find(|p| p.is_file())
}

/// The compiler's own description (`rustc -vV`), once per process.
fn rustc_version(rustc: &Path) -> Result<String, String> {
    static SEEN: OnceLock<Mutex<HashMap<PathBuf, Result<String, String>>>> = OnceLock::new();
    let mut seen = SEEN.get_or_init(Default::default).lock().unwrap();
    seen.entry(rustc.to_path_buf())
        .or_insert_with(|| {
            let out = std::process::Command::new(rustc)
                .arg("-vV")
                .output()
                .map_err(|e| format!("{} could not be run: {e}", rustc.display()))?;
            if !out.status.success() {
                return Err(format!("{} -vV failed", rustc.display()));
            }
            Ok(String::from_utf8_lossy(&out.stdout).into_owned())
        })
        .clone()
}

/// The cache folder: `$SLIDEMAP_CACHE`, `$XDG_CACHE_HOME/slidemap`,
/// `~/.cache/slidemap`, or one in the temporary folder.
fn cache_dir() -> PathBuf {
    let var = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    var("SLIDEMAP_CACHE")
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("slidemap")))
        .or_else(|| var("HOME").map(|d| d.join(".cache").join("slidemap")))
        .unwrap_or_else(|| std::env::temp_dir().join("slidemap-cache"))
}

/// The libraries loaded by this process, by file: each is loaded once and
/// stays loaded (its functions are called for as long as the process
/// runs).
fn loaded() -> &'static Mutex<HashMap<PathBuf, Arc<Library>>> {
    static LOADED: OnceLock<Mutex<HashMap<PathBuf, Arc<Library>>>> = OnceLock::new();
    LOADED.get_or_init(Default::default)
}

/// Compiles (or finds in the cache) and loads the library of `hot`, whose
/// code is built for the CPU features `features` (rustc's
/// `-C target-feature` list, empty for the baseline).
pub fn build(states: usize, hot: &[Hot], features: &str) -> Result<Arc<Library>, String> {
    let began = Instant::now();
    let rustc = rustc().ok_or("no rustc was found (on the PATH, $RUSTC or ~/.cargo/bin)")?;
    let version = rustc_version(&rustc)?;
    // The code with what else it was built from: the key hashes it, and a
    // cached library is taken only where the text kept beside it is this.
    let code = format!(
        "{}\n/* {}\ntarget features: {features} */\n",
        source(states, hot),
        version.trim()
    );
    let key = super::fnv_hex(code.as_bytes());
    let dir = cache_dir();
    let path = dir.join(format!("native-{key}.{}", std::env::consts::DLL_EXTENSION));
    if let Some(lib) = loaded().lock().unwrap().get(&path) {
        return Ok(lib.clone());
    }
    let kept = path.with_extension("rs");
    let cached = path.is_file() && std::fs::read_to_string(&kept).is_ok_and(|k| k == code);
    if !cached {
        std::fs::create_dir_all(&dir)
            .map_err(|e| format!("the cache folder {} could not be made: {e}", dir.display()))?;
        // Written under names of this process's own, then renamed, so that
        // two processes compiling the same model do not meet half-way.
        let own = format!("{}-{:?}", std::process::id(), std::thread::current().id());
        let own: String = own.chars().filter(|c| c.is_ascii_alphanumeric()).collect();
        let src = dir.join(format!("native-{key}-{own}.rs"));
        let tmp = dir.join(format!("native-{key}-{own}.tmp"));
        std::fs::write(&src, &code)
            .map_err(|e| format!("{} could not be written: {e}", src.display()))?;
        let mut cmd = std::process::Command::new(&rustc);
        cmd.args([
            "--edition",
            "2021",
            "--crate-type",
            "cdylib",
            "-C",
            "opt-level=3",
        ])
        .args([
            "-C",
            "panic=abort",
            "-C",
            "debuginfo=0",
            "-C",
            "codegen-units=1",
        ]);
        if !features.is_empty() {
            let list: Vec<String> = features.split(',').map(|f| format!("+{f}")).collect();
            cmd.arg("-C")
                .arg(format!("target-feature={}", list.join(",")));
        }
        let out = cmd
            .arg("-o")
            .arg(&tmp)
            .arg(&src)
            .output()
            .map_err(|e| format!("{} could not be run: {e}", rustc.display()))?;
        if !out.status.success() {
            let _ = std::fs::remove_file(&src);
            let _ = std::fs::remove_file(&tmp);
            let why = String::from_utf8_lossy(&out.stderr);
            let first = why
                .lines()
                .find(|l| l.contains("error"))
                .unwrap_or("no message");
            return Err(format!("rustc failed on the model's code: {first}"));
        }
        std::fs::rename(&tmp, &path)
            .map_err(|e| format!("{} could not be kept: {e}", path.display()))?;
        // The source beside it, for a reader who wants to see the code:
        // renamed into place as the library is (a rename replaces a link
        // there; it never writes through it).
        if std::fs::rename(&src, &kept).is_err() {
            let _ = std::fs::remove_file(&src);
        }
    }
    let entries = load(&path, states, hot)?;
    let lib = Arc::new(Library {
        entries,
        path: path.clone(),
        seconds: began.elapsed().as_secs_f64(),
        cached,
    });
    loaded().lock().unwrap().insert(path, lib.clone());
    Ok(lib)
}

/// Opens the library and finds each tape's functions.
fn load(path: &Path, states: usize, hot: &[Hot]) -> Result<Vec<Compiled>, String> {
    let name = CString::new(path.as_os_str().as_encoded_bytes())
        .map_err(|_| format!("{} has a NUL in its name", path.display()))?;
    // SAFETY: dlopen on a library this module compiled from its own text;
    // it is never closed, so the functions found in it stay valid.
    let handle = unsafe { libc::dlopen(name.as_ptr(), libc::RTLD_NOW | libc::RTLD_LOCAL) };
    if handle.is_null() {
        return Err(format!("{} could not be loaded", path.display()));
    }
    let find = |symbol: String| {
        let symbol = CString::new(symbol).unwrap();
        let found = unsafe { libc::dlsym(handle, symbol.as_ptr()) };
        if found.is_null() {
            Err(format!("{} lacks {symbol:?}", path.display()))
        } else {
            Ok(found)
        }
    };
    hot.iter()
        .map(|h| {
            let (mut entries, mut steps, mut tabled, mut times, mut locates) =
                ([None; 4], [None; 4], [None; 4], [None; 4], [None; 4]);
            for &f in h.flavours {
                let found = find(format!("{}_{}", h.name, f.tag()))?;
                // SAFETY: the symbol is a function this module emitted
                // with the `Entry` signature.
                entries[f.index()] =
                    Some(unsafe { std::mem::transmute::<*mut c_void, Entry>(found) });
                if h.rk4 {
                    let found = find(format!("{}_rk4_{}", h.name, f.tag()))?;
                    // SAFETY: emitted with the `StepEntry` signature.
                    steps[f.index()] =
                        Some(unsafe { std::mem::transmute::<*mut c_void, StepEntry>(found) });
                }
                if h.locate && f.width() == 1 {
                    let found = find(format!("{}_locate_{}", h.name, f.tag()))?;
                    // SAFETY: emitted with the `Entry` signature.
                    locates[f.index()] =
                        Some(unsafe { std::mem::transmute::<*mut c_void, Entry>(found) });
                }
                if h.rk4 && f.width() > 1 {
                    let found = find(format!("{}_rk4t_{}", h.name, f.tag()))?;
                    // SAFETY: emitted with the `StepEntry` signature.
                    tabled[f.index()] =
                        Some(unsafe { std::mem::transmute::<*mut c_void, StepEntry>(found) });
                    let found = find(format!("{}_times_{}", h.name, f.tag()))?;
                    // SAFETY: emitted with the `Entry` signature.
                    times[f.index()] =
                        Some(unsafe { std::mem::transmute::<*mut c_void, Entry>(found) });
                }
            }
            let shape = Shape {
                states,
                split: h.tape.split(),
                outputs: h.tape.output_slots().len(),
                timed: if h.rk4 { timed_width(h.tape) } else { 0 },
            };
            Ok(Compiled {
                entries,
                locates,
                steps,
                tabled,
                times,
                shape,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::expr::Scalar;
    use super::super::{Side, System, SHIPPED};
    use super::BLOCK;

    /// A uniform number in [lo, hi) from a 64-bit LCG.
    fn uniform(seed: &mut u64, lo: f64, hi: f64) -> f64 {
        *seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        lo + (hi - lo) * ((*seed >> 11) as f64 / (1u64 << 53) as f64)
    }

    /// Every compiled tape of every shipped model gives the interpreter's
    /// values bit for bit (Debug prints the shortest text that reads back
    /// to the same bits), on lanes and blocks, in f32 and f64, compiled for
    /// the baseline instruction set (the maps' test takes this CPU's).
    #[test]
    fn compiled_tapes_give_the_interpreters_bits() {
        fn same<T: Scalar + std::fmt::Debug>(
            a: &System,
            b: &System,
            t: T,
            x: &[T],
            p: &[T],
            what: &str,
        ) {
            let n = a.dimension();
            let width = 2 * n + super::super::STAGE_EXTRA;
            let (mut sa, mut sb) = (Vec::new(), Vec::new());
            a.stage_fixed(p, &mut sa);
            b.stage_fixed(p, &mut sb);
            let (mut oa, mut ob) = (vec![t; width], vec![t; width]);
            a.stage_moving(t, x, &mut sa, &mut oa);
            b.stage_moving(t, x, &mut sb, &mut ob);
            assert_eq!(format!("{oa:?}"), format!("{ob:?}"), "{what}: stage");
            for sliding in [false, true] {
                let (mut ra, mut rb) = (Vec::new(), Vec::new());
                a.rule_fixed(sliding, p, &mut ra);
                b.rule_fixed(sliding, p, &mut rb);
                let (mut oa, mut ob) = (vec![t; 3], vec![t; 3]);
                let k = if sliding { 3 } else { 1 };
                a.rule_moving(sliding, t, x, &mut ra, &mut oa[..k]);
                b.rule_moving(sliding, t, x, &mut rb, &mut ob[..k]);
                assert_eq!(format!("{oa:?}"), format!("{ob:?}"), "{what}: rule");
            }
            for side in Side::ALL {
                let (mut va, mut vb) = (Vec::new(), Vec::new());
                a.variational_fixed(side, p, &mut va);
                b.variational_fixed(side, p, &mut vb);
                let (mut oa, mut ob) = (vec![t; n + n * n], vec![t; n + n * n]);
                a.variational_moving(side, t, x, &mut va, &mut oa);
                b.variational_moving(side, t, x, &mut vb, &mut ob);
                assert_eq!(format!("{oa:?}"), format!("{ob:?}"), "{what}: {side:?}");
            }
        }
        let mut seed = 7u64;
        for (name, _) in SHIPPED {
            let interpreted = System::shipped(name).unwrap();
            let compiled = interpreted.clone();
            interpreted.keep_interpreted();
            compiled
                .compile("")
                .unwrap_or_else(|why| panic!("{name}'s tapes did not compile: {why}"));
            let n = compiled.dimension();
            for round in 0..20 {
                let what = format!("{name}, point {round}");
                let t = uniform(&mut seed, 0.0, 10.0);
                let x: Vec<f64> = (0..n).map(|_| uniform(&mut seed, -3.0, 3.0)).collect();
                let p: Vec<f64> = compiled
                    .params
                    .iter()
                    .map(|q| q.default * uniform(&mut seed, 0.5, 1.5))
                    .collect();
                same(&compiled, &interpreted, t, &x, &p, &what);
                let f = |v: &[f64]| v.iter().map(|&v| v as f32).collect::<Vec<f32>>();
                same(&compiled, &interpreted, t as f32, &f(&x), &f(&p), &what);
                // A block: every lane its own point.
                let lanes = |v: f64, spread: f64, seed: &mut u64| -> [f64; BLOCK] {
                    std::array::from_fn(|_| v + uniform(seed, -spread, spread))
                };
                let tb = lanes(t, 1.0, &mut seed);
                let xb: Vec<[f64; BLOCK]> = x.iter().map(|&v| lanes(v, 0.5, &mut seed)).collect();
                let pb: Vec<[f64; BLOCK]> = p.iter().map(|&v| [v; BLOCK]).collect();
                same(&compiled, &interpreted, tb, &xb, &pb, &what);
                let g = |b: &[f64; BLOCK]| b.map(|v| v as f32);
                let xf: Vec<[f32; BLOCK]> = xb.iter().map(g).collect();
                let pf: Vec<[f32; BLOCK]> = pb.iter().map(g).collect();
                same(&compiled, &interpreted, g(&tb), &xf, &pf, &what);
            }
        }
    }
}
