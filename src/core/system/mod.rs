//! The user's own Filippov system, as data: a model file (states,
//! parameters, the switching function h, the fields f₋ and f₊, auxiliary
//! expressions, the forcing period or a Poincaré section, and the words for
//! the regimes) read into one expression graph, from which everything an
//! integrator needs is derived exactly: ∇h and ∂h/∂t, the rates K₋ and K₊
//! across Σ, the sliding field, the Jacobians of the three fields, and the
//! saltation matrices of crossing and sliding.

pub mod basis;
pub mod expr;
pub mod file;
pub mod lane_math;
pub mod native;
pub mod parse;
pub mod wgsl;

use crate::core::model::Backlash;
use expr::{Graph, Id, Op, Tape, Var};
use file::{check_name, ModelFileError, Place, Raw, Written};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::{Arc, OnceLock};

pub use file::MAX_TEXT;

/// The most states a model may have (the reference integrator is
/// compiled for each size up to it).
pub const MAX_STATES: usize = 6;

/// The model files that ship with slidemap, by name: the paper's system
/// first (what runs when no model is given), then the three of the book's
/// "Your own system" pages.
pub const SHIPPED: [(&str, &str); 5] = [
    (
        "relative_rotation",
        include_str!("../../../models/relative_rotation.toml"),
    ),
    (
        "relative_rotation_deadzone",
        include_str!("../../../models/relative_rotation_deadzone.toml"),
    ),
    (
        "coulomb_oscillator",
        include_str!("../../../models/coulomb_oscillator.toml"),
    ),
    (
        "stribeck_belt",
        include_str!("../../../models/stribeck_belt.toml"),
    ),
    (
        "relay_feedback",
        include_str!("../../../models/relay_feedback.toml"),
    ),
];

/// 64-bit FNV-1a of some bytes, as 16 hex digits: tells texts and
/// configurations apart (it is not meant to resist forgery).
pub fn fnv_hex(bytes: &[u8]) -> String {
    let h = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    });
    format!("{h:016x}")
}

/// A state or a parameter: its name in expressions, the symbol figures
/// show, and its unit.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Quantity {
    pub name: String,
    pub symbol: String,
    pub unit: String,
}

impl Quantity {
    /// An axis label: the symbol, and the unit in parentheses where there
    /// is one.
    pub fn label(&self) -> String {
        if self.unit.is_empty() {
            self.symbol.clone()
        } else {
            format!("{} ({})", self.symbol, self.unit)
        }
    }
}

/// A parameter, with its default and the bounds it must keep.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Parameter {
    #[serde(flatten)]
    pub quantity: Quantity,
    pub default: f64,
    pub min: Option<f64>,
    pub max: Option<f64>,
    /// Whether it must be above `min` (not equal to it).
    pub positive: bool,
}

/// The three pieces of a Filippov system, and the regimes they name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// h < 0, the field f₋.
    Minus,
    /// h > 0, the field f₊.
    Plus,
    /// On Σ, with the sliding field.
    Sliding,
}

impl Side {
    pub const ALL: [Side; 3] = [Side::Minus, Side::Plus, Side::Sliding];

    fn index(self) -> usize {
        self as usize
    }

    /// The side of a point off Σ.
    pub fn of(h: f64) -> Side {
        if h < 0.0 {
            Side::Minus
        } else {
            Side::Plus
        }
    }
}

/// The Filippov rule on Σ from the rates K₋ = ∇h·f₋ + ∂h/∂t and
/// K₊ = ∇h·f₊ + ∂h/∂t: both fields point at Σ (K₋ > 0 > K₊) and the
/// state slides; both point the same way and it crosses to that side.
/// Where both point away (K₋ < 0 < K₊, a repelling Σ that none of the
/// shipped models has) it leaves to the side whose field leaves faster.
pub fn sigma_rule(k_minus: f64, k_plus: f64) -> Side {
    if k_minus > 0.0 && k_plus < 0.0 {
        Side::Sliding
    } else if k_minus <= 0.0 && k_plus <= 0.0 {
        Side::Minus
    } else if k_plus >= -k_minus {
        Side::Plus
    } else {
        Side::Minus
    }
}

/// The words a model uses for its regimes (figures, tables, Python and the
/// page show them).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Regimes {
    pub minus: String,
    pub plus: String,
    pub sliding: String,
}

impl Regimes {
    pub fn of(&self, side: Side) -> &str {
        match side {
            Side::Minus => &self.minus,
            Side::Plus => &self.plus,
            Side::Sliding => &self.sliding,
        }
    }
}

/// How a model keeps time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Clock {
    /// A periodic forcing: the stroboscopic map samples once a period.
    Forced { period: Id },
    /// No forcing: the Poincaré map samples where `section` crosses zero
    /// upwards.
    Autonomous { section: Id },
}

/// The graph's nodes for everything derived from the model.
#[derive(Debug, Clone)]
pub struct Derived {
    pub h: Id,
    /// ∂h/∂t.
    pub h_t: Id,
    /// ∇h, one entry a state.
    pub grad_h: Vec<Id>,
    /// The fields, in [`Side`] order: f₋, f₊ and the sliding field
    /// f_s = f₋ + λ (f₊ − f₋), λ = K₋ / (K₋ − K₊).
    pub fields: [Vec<Id>; 3],
    pub k_minus: Id,
    pub k_plus: Id,
    /// The Jacobians ∂f/∂x of the three fields, row by row.
    pub jacobians: [Vec<Id>; 3],
    /// An autonomous system's section function, or 0 for a forced one.
    pub section: Id,
}

impl Derived {
    /// What one stage of a fixed step evaluates: f₋, f₊ (n values each),
    /// then h, K₋, K₊ and the section function ([`STAGE_EXTRA`] values).
    pub fn stage_roots(&self) -> Vec<Id> {
        [
            &self.fields[0][..],
            &self.fields[1][..],
            &[self.h, self.k_minus, self.k_plus, self.section][..],
        ]
        .concat()
    }
}

/// The values of a stage after the two fields: h, K₋, K₊, the section.
pub const STAGE_EXTRA: usize = 4;

/// A Filippov system read from a model file, with its derived quantities
/// and the tapes that evaluate them.
#[derive(Debug, Clone)]
pub struct System {
    /// The short name: the file's stem (or what the caller names it).
    pub id: String,
    /// The model's title.
    pub name: String,
    /// Where the model comes from (a citation).
    pub source: String,
    /// The file's text, as read (records keep it).
    pub text: String,
    /// [`fnv_hex`] of the text.
    pub hash: String,
    pub states: Vec<Quantity>,
    /// The initial state a run starts from unless told otherwise.
    pub start: Vec<f64>,
    pub params: Vec<Parameter>,
    pub regimes: Regimes,
    pub clock: Clock,
    pub graph: Graph,
    pub derived: Derived,
    tapes: Tapes,
}

#[derive(Debug, Clone)]
struct Tapes {
    fields: [Tape; 3],
    jacobians: [Tape; 3],
    /// Each side's field then its Jacobian (n + n² values), for the
    /// variational equations.
    variational: [Tape; 3],
    /// (h, K₋, K₊).
    switching: Tape,
    /// h alone.
    level: Tape,
    /// Whether h is affine in t and x jointly (∇h and ∂h/∂t depend on the
    /// parameters alone): then h along a piece's Hermite cubic is the
    /// cubic of h's own values and rates at the piece's ends.
    level_affine: bool,
    /// (∇h, ∂h/∂t).
    gradient: Tape,
    /// The period (forced) or the section (autonomous).
    clock: Tape,
    /// What one stage of a fixed step needs: f₋, f₊, h, K₋, K₊.
    stage: Tape,
    /// The hot tapes compiled ([`System::compile`]), once asked for.
    native: OnceLock<Result<Arc<native::Library>, String>>,
}

/// The compiled tapes' places in a [`native::Library`].
const HOT_STAGE: usize = 0;
const HOT_LEVEL: usize = 1;
const HOT_SWITCHING: usize = 2;
const HOT_VARIATIONAL: usize = 3;

/// Scratch space for evaluating a system's tapes.
pub type Scratch = Vec<f64>;

impl System {
    /// Reads a model file.
    pub fn from_file(path: &Path) -> Result<System, ModelFileError> {
        let origin = path.display().to_string();
        let unreadable = |message: String| ModelFileError {
            origin: origin.clone(),
            line: 1,
            column: 1,
            message,
        };
        let meta =
            std::fs::metadata(path).map_err(|e| unreadable(format!("cannot read it: {e}")))?;
        if meta.len() > MAX_TEXT as u64 {
            return Err(unreadable(format!(
                "the model file is {} bytes; a model file may be at most {MAX_TEXT} bytes (is this a model file?)",
                meta.len()
            )));
        }
        let bytes = std::fs::read(path).map_err(|e| unreadable(format!("cannot read it: {e}")))?;
        let id = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "model".into());
        Self::parse(&id, &origin, &bytes)
    }

    /// A shipped model by name (see [`SHIPPED`]).
    pub fn shipped(name: &str) -> Option<System> {
        SHIPPED.iter().find(|(n, _)| *n == name).map(|(n, text)| {
            Self::parse(n, &format!("models/{n}.toml"), text.as_bytes())
                .expect("the shipped models are valid")
        })
    }

    /// The paper's system, the model that runs when none is given.
    pub fn paper() -> System {
        Self::shipped(SHIPPED[0].0).expect("the paper's model ships")
    }

    /// The built-in engine's backlash law when this model is one of the
    /// paper's two shipped files, unchanged: slidemap carries those two
    /// compiled (the built-in engine, its Taylor reference and its shader),
    /// and the front ends run them there, so that the paper's map keeps its
    /// bits and its speed. Any other text, a copy with one comment more
    /// included, runs on the run-time path. The unit tests check that the
    /// built-in fields, rates and Jacobians are these files'.
    pub fn compiled(&self) -> Option<Backlash> {
        [Backlash::Cubic, Backlash::Deadzone]
            .into_iter()
            .zip(&SHIPPED)
            .find(|(_, (_, text))| self.text == *text)
            .map(|(backlash, _)| backlash)
    }

    /// The shipped file of the built-in engine's backlash law `b` (the
    /// inverse of [`System::compiled`]).
    pub fn built_in(b: Backlash) -> System {
        let k = match b {
            Backlash::Cubic => 0,
            Backlash::Deadzone => 1,
        };
        Self::shipped(SHIPPED[k].0).expect("the paper's files ship")
    }

    /// Reads a model from its text; `origin` names it in errors.
    pub fn parse(id: &str, origin: &str, bytes: &[u8]) -> Result<System, ModelFileError> {
        let (text, raw) = file::read(origin, bytes)?;
        let place = Place {
            origin,
            text: &text,
        };
        let system = build(&place, raw)?;
        Ok(System {
            id: id.to_string(),
            hash: fnv_hex(text.as_bytes()),
            text: text.clone(),
            ..system
        })
    }

    pub fn dimension(&self) -> usize {
        self.states.len()
    }

    /// The floating-point operations of one evaluation of one side's
    /// field, counted on the stage tape the WGSL and the CPU code are
    /// generated from ([`expr::Tape::flops`]): the side that takes fewer,
    /// so that a share of peak made from it is not overstated.
    pub fn field_flops(&self) -> expr::Flops {
        let n = self.dimension();
        let side = |j: usize| self.tapes.stage.flops(j * n..(j + 1) * n);
        let (minus, plus) = (side(0), side(1));
        if minus.arithmetic <= plus.arithmetic {
            minus
        } else {
            plus
        }
    }

    /// The parameters' defaults, in order.
    pub fn defaults(&self) -> Vec<f64> {
        self.params.iter().map(|p| p.default).collect()
    }

    /// The index of a parameter.
    pub fn param_index(&self, name: &str) -> Option<usize> {
        self.params.iter().position(|p| p.quantity.name == name)
    }

    /// The index of a state.
    pub fn state_index(&self, name: &str) -> Option<usize> {
        self.states.iter().position(|q| q.name == name)
    }

    /// Checks a parameter value against its declared bounds; the message
    /// names the parameter and the value.
    pub fn check(&self, index: usize, value: f64) -> Result<(), String> {
        let p = &self.params[index];
        let name = &p.quantity.name;
        if !value.is_finite() {
            return Err(format!("parameter {name} = {value} is not a finite number"));
        }
        if let Some(min) = p.min {
            if value < min || (p.positive && value == min) {
                let op = if p.positive { ">" } else { ">=" };
                return Err(format!(
                    "parameter {name} = {value} is out of range: must be {op} {min}"
                ));
            }
        }
        if let Some(max) = p.max {
            if value > max {
                return Err(format!(
                    "parameter {name} = {value} is out of range: must be <= {max}"
                ));
            }
        }
        Ok(())
    }

    /// The forcing period at parameters `p`, or None for an autonomous system.
    pub fn period(&self, p: &[f64], s: &mut Scratch) -> Option<f64> {
        match self.clock {
            Clock::Forced { .. } => {
                let mut out = [0.0];
                self.tapes.clock.eval(0.0, &[], p, s, &mut out);
                Some(out[0])
            }
            Clock::Autonomous { .. } => None,
        }
    }

    /// The Poincaré section's function at (t, x) (autonomous systems).
    pub fn section(&self, t: f64, x: &[f64], p: &[f64], s: &mut Scratch) -> f64 {
        let mut out = [0.0];
        self.tapes.clock.eval(t, x, p, s, &mut out);
        out[0]
    }

    /// The field of `side` at (t, x).
    pub fn field(
        &self,
        side: Side,
        t: f64,
        x: &[f64],
        p: &[f64],
        s: &mut Scratch,
        out: &mut [f64],
    ) {
        self.tapes.fields[side.index()].eval(t, x, p, s, out);
    }

    /// The Jacobian ∂f/∂x of `side`'s field at (t, x), row by row (n² values).
    pub fn jacobian(
        &self,
        side: Side,
        t: f64,
        x: &[f64],
        p: &[f64],
        s: &mut Scratch,
        out: &mut [f64],
    ) {
        self.tapes.jacobians[side.index()].eval(t, x, p, s, out);
    }

    /// (h, K₋, K₊) at (t, x).
    pub fn switching(&self, t: f64, x: &[f64], p: &[f64], s: &mut Scratch) -> [f64; 3] {
        let mut out = [0.0; 3];
        self.tapes.switching.eval(t, x, p, s, &mut out);
        out
    }

    /// What the variational equations of `side` read, on any [`Scalar`]:
    /// its field then its Jacobian, row by row (n + n² values). First what
    /// depends on the parameters alone ...
    pub fn variational_fixed<T: expr::Scalar>(&self, side: Side, p: &[T], slots: &mut Vec<T>) {
        self.tapes.variational[side.index()].eval_fixed_lanes(p, slots);
    }

    /// ... then the values at (t, x) into `out`, with the slots of
    /// [`System::variational_fixed`].
    pub fn variational_moving<T: expr::Scalar>(
        &self,
        side: Side,
        t: T,
        x: &[T],
        slots: &mut [T],
        out: &mut [T],
    ) {
        let k = HOT_VARIATIONAL + side.index();
        self.moving(k, &self.tapes.variational[side.index()], t, x, slots, out);
    }

    /// What the rule of a side reads, on any [`Scalar`]: h alone off Σ,
    /// (h, K₋, K₊) while sliding. First what depends on the parameters
    /// alone ...
    pub fn rule_fixed<T: expr::Scalar>(&self, sliding: bool, p: &[T], slots: &mut Vec<T>) {
        self.rule_tape(sliding).eval_fixed_lanes(p, slots);
    }

    /// ... then the values at (t, x) into `out` (1 or 3 of them), with the
    /// slots of [`System::rule_fixed`].
    pub fn rule_moving<T: expr::Scalar>(
        &self,
        sliding: bool,
        t: T,
        x: &[T],
        slots: &mut [T],
        out: &mut [T],
    ) {
        let k = if sliding { HOT_SWITCHING } else { HOT_LEVEL };
        self.moving(k, self.rule_tape(sliding), t, x, slots, out);
    }

    /// The first u in (0, 1] where rule `which` of `side` is breached on a
    /// piece's Hermite cubic (see [`native::Library::locate`] for `args`),
    /// with the slots of [`System::rule_fixed`], where the compiled tapes
    /// have the location for `T`; None where they have not, and the caller
    /// locates it with the same operations.
    pub fn rule_locate<T: expr::Scalar>(
        &self,
        side: Side,
        which: u8,
        args: &[T],
        slots: &[T],
    ) -> Option<T> {
        let k = if side == Side::Sliding {
            HOT_SWITCHING
        } else {
            HOT_LEVEL
        };
        self.library()?.locate(k, args, [side as u8, which], slots)
    }

    /// Whether h is affine in t and x jointly, so that its value along a
    /// piece's Hermite cubic is the cubic through its values and rates (K
    /// of the piece's side) at the piece's ends: the cubic interpolates
    /// every polynomial of degree 3 or less exactly.
    pub fn level_is_affine(&self) -> bool {
        self.tapes.level_affine
    }

    fn rule_tape(&self, sliding: bool) -> &Tape {
        if sliding {
            &self.tapes.switching
        } else {
            &self.tapes.level
        }
    }

    /// ∇h into `grad` (n values), and ∂h/∂t as the result.
    pub fn gradient(&self, t: f64, x: &[f64], p: &[f64], s: &mut Scratch, grad: &mut [f64]) -> f64 {
        let n = self.dimension();
        let mut out = vec![0.0; n + 1];
        self.tapes.gradient.eval(t, x, p, s, &mut out);
        grad.copy_from_slice(&out[..n]);
        out[n]
    }

    /// What a fixed step needs at one stage, on any [`Scalar`] (a block of
    /// lanes included), in two parts: f₋ and f₊ (n values each), then h,
    /// K₋, K₊ and the section ([`Derived::stage_roots`]). First what
    /// depends on the parameters alone, once per run ...
    pub fn stage_fixed<T: expr::Scalar>(&self, p: &[T], slots: &mut Vec<T>) {
        self.tapes.stage.eval_fixed_lanes(p, slots);
    }

    /// ... and the rest at each (t, x), with the slots of [`System::stage_fixed`].
    #[inline(always)]
    pub fn stage_moving<T: expr::Scalar>(&self, t: T, x: &[T], slots: &mut [T], out: &mut [T]) {
        self.moving(HOT_STAGE, &self.tapes.stage, t, x, slots, out);
    }

    /// An RK4 step ([`native::StepIn`]), given the slots of
    /// [`System::stage_fixed`] and, where there is one, the step's row of
    /// [`System::stage_table`]: the end state into `y` and the stage there
    /// into `end`, where the compiled tapes have the step for `T`; false
    /// (nothing written) where they have not, and the caller takes the
    /// step stage by stage, with the same operations.
    #[inline(always)]
    pub fn stage_rk4<T: expr::Scalar>(
        &self,
        step: native::StepIn<T>,
        y: &mut [T],
        end: &mut [T],
    ) -> bool {
        self.library()
            .is_some_and(|lib| lib.rk4(HOT_STAGE, step, y, end))
    }

    /// The compiled tapes, where [`System::compile`] made them.
    fn library(&self) -> Option<&native::Library> {
        self.tapes.native.get().and_then(|lib| lib.as_deref().ok())
    }

    /// A forced model's table of phases for a block's steps: the values of
    /// the stage that move with t alone, at each step start t of
    /// `starts` with its step dt, at t + dt/2 and t + dt (2 w values a
    /// phase, w the width this gives back), for [`System::stage_rk4`] to
    /// read instead of computing them; None where the compiled tapes have
    /// no such code for `T`, or the stage has no such values.
    pub fn stage_table<T: expr::Scalar>(
        &self,
        starts: impl Iterator<Item = T>,
        dt: T,
        slots: &[T],
    ) -> Option<(usize, Vec<T>)> {
        let lib = self.library()?;
        let w = lib.timed::<T>(HOT_STAGE).filter(|&w| w > 0)?;
        let mut table = Vec::new();
        for t in starts {
            let at = table.len();
            table.resize(at + 2 * w, dt);
            lib.times(HOT_STAGE, t, dt, slots, &mut table[at..]);
        }
        Some((w, table))
    }

    /// The moving part of `tape` (compiled tape `k` of the library, where
    /// [`System::compile`] made one with code for `T`; else interpreted),
    /// with sin and cos as on a block of lanes on every number.
    #[inline(always)]
    fn moving<T: expr::Scalar>(
        &self,
        k: usize,
        tape: &Tape,
        t: T,
        x: &[T],
        slots: &mut [T],
        out: &mut [T],
    ) {
        if !self
            .library()
            .is_some_and(|lib| lib.run(k, t, x, slots, out))
        {
            tape.eval_moving_lanes(t, x, slots, out);
        }
    }

    /// The hot tapes (the stage, the rules and the variational equations)
    /// compiled to machine code for the CPU features `features`, once: from
    /// then on [`System::stage_moving`], [`System::rule_moving`] and
    /// [`System::variational_moving`] run the compiled code, with the same
    /// results bit for bit. An error (no rustc) says why the tapes stay
    /// interpreted.
    pub fn compile(&self, features: &str) -> Result<&native::Library, &str> {
        use native::{Flavour, Hot};
        let lanes = [Flavour::Lane32, Flavour::Lane64];
        self.tapes
            .native
            .get_or_init(|| {
                if native::turned_off() {
                    return Err("SLIDEMAP_NATIVE=off".into());
                }
                let t = &self.tapes;
                let mut hot = vec![
                    Hot {
                        name: "stage",
                        tape: &t.stage,
                        flavours: &Flavour::ALL,
                        rk4: true,
                        locate: false,
                    },
                    Hot {
                        name: "level",
                        tape: &t.level,
                        flavours: &lanes,
                        rk4: false,
                        locate: true,
                    },
                    Hot {
                        name: "switching",
                        tape: &t.switching,
                        flavours: &lanes,
                        rk4: false,
                        locate: true,
                    },
                ];
                for (tape, name) in
                    t.variational
                        .iter()
                        .zip(["var_minus", "var_plus", "var_sliding"])
                {
                    hot.push(Hot {
                        name,
                        tape,
                        flavours: &[Flavour::Lane64, Flavour::Block64],
                        rk4: false,
                        locate: false,
                    });
                }
                native::build(self.dimension(), &hot, features)
            })
            .as_deref()
            .map_err(|e| e.as_str())
    }

    /// Keeps the tapes interpreted: a later [`System::compile`] compiles
    /// nothing (for a comparison of the two).
    pub fn keep_interpreted(&self) {
        let _ = self
            .tapes
            .native
            .set(Err("kept interpreted by the caller".into()));
    }

    /// The operations of one stage, and how many of them move with t or x.
    pub fn stage_size(&self) -> (usize, usize) {
        (self.tapes.stage.len(), self.tapes.stage.moving())
    }

    /// ∇h then ∂h/∂t (n + 1 values), on any [`Scalar`].
    pub fn gradient_in<T: expr::Scalar>(
        &self,
        t: T,
        x: &[T],
        p: &[T],
        slots: &mut Vec<T>,
        out: &mut [T],
    ) {
        self.tapes.gradient.eval(t, x, p, slots, out);
    }

    /// The Filippov rule at a point (t, x) on Σ, with a tangency decided by
    /// where the flow goes: where K₋ or K₊ is zero to rounding (a grazing
    /// start, or one whose rate vanishes to second order, as a forced mass
    /// at rest at its forcing's peak), the rates are taken again a moment
    /// `probe` later, along the field the plain rule chose, and the rule
    /// applied there. Otherwise it is [`sigma_rule`].
    pub fn rule_at(&self, t: f64, x: &[f64], p: &[f64], probe: f64, s: &mut Scratch) -> Side {
        let [_, km, kp] = self.switching(t, x, p, s);
        let side = sigma_rule(km, kp);
        let tiny = 1e-12 * (1.0 + km.abs().max(kp.abs()));
        if km.abs() > tiny && kp.abs() > tiny {
            return side;
        }
        let n = self.dimension();
        let mut f = vec![0.0; n];
        self.field(side, t, x, p, s, &mut f);
        let ahead: Vec<f64> = x.iter().zip(&f).map(|(xi, fi)| xi + probe * fi).collect();
        let [_, km, kp] = self.switching(t + probe, &ahead, p, s);
        sigma_rule(km, kp)
    }

    /// The saltation matrix (n², row by row) of a switch at (t, x) on Σ from
    /// the field of `before` to that of `after`:
    /// S = I + (f_after − f_before) ∇hᵀ / (∇h·f_before + ∂h/∂t).
    /// A crossing, a sliding entry and a sliding exit are the three cases;
    /// at a sliding exit the two fields agree (K of the side left is zero)
    /// and S is the identity.
    pub fn saltation(
        &self,
        before: Side,
        after: Side,
        t: f64,
        x: &[f64],
        p: &[f64],
        s: &mut Scratch,
    ) -> Vec<f64> {
        let n = self.dimension();
        let mut out: Vec<f64> = (0..n * n)
            .map(|k| if k % (n + 1) == 0 { 1.0 } else { 0.0 })
            .collect();
        if before == Side::Sliding || before == after {
            return out;
        }
        let (mut fb, mut fa, mut grad) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        self.field(before, t, x, p, s, &mut fb);
        self.field(after, t, x, p, s, &mut fa);
        let h_t = self.gradient(t, x, p, s, &mut grad);
        let rate: f64 = grad.iter().zip(&fb).map(|(g, f)| g * f).sum::<f64>() + h_t;
        for i in 0..n {
            for j in 0..n {
                out[i * n + j] += (fa[i] - fb[i]) * grad[j] / rate;
            }
        }
        out
    }
}

/// The model as written, lowered into one graph and derived.
fn build(place: &Place, raw: Raw) -> Result<System, ModelFileError> {
    let Raw {
        name,
        source,
        switching,
        time,
        states,
        params,
        aux,
        field,
        regimes,
    } = raw;
    if states.get_ref().is_empty() {
        return Err(place.error(
            states.span().start,
            "the model declares no state ([[state]] with a name)",
        ));
    }
    if states.get_ref().len() > MAX_STATES {
        return Err(place.error(
            states.span().start,
            format!(
                "the model has {} states; slidemap integrates models of 1 to {MAX_STATES} states",
                states.get_ref().len()
            ),
        ));
    }
    // Every name once, and none of them reserved.
    let mut kinds: HashMap<String, &'static str> = HashMap::new();
    let mut claim = |place: &Place, n: &toml::Spanned<String>, kind: &'static str| {
        check_name(place, n)?;
        if let Some(first) = kinds.insert(n.get_ref().clone(), kind) {
            return Err(place.error(
                n.span().start,
                format!(
                    "{kind} '{}' is named like a {first}; every name must be different",
                    n.get_ref()
                ),
            ));
        }
        Ok(())
    };
    for s in states.get_ref() {
        claim(place, &s.name, "state")?;
        if let Some(d) = &s.default {
            return Err(place.error(d.span().start, "a state has a `start`, not a `default`"));
        }
    }
    for p in &params {
        claim(place, &p.name, "parameter")?;
        if let Some(s) = &p.start {
            return Err(place.error(s.span().start, "a parameter has a `default`, not a `start`"));
        }
    }
    for a in aux.keys() {
        claim(place, a, "auxiliary expression")?;
    }

    let mut graph = Graph::new();
    let mut names: HashMap<String, Id> = HashMap::new();
    let quantity = |q: &file::RawQuantity| Quantity {
        name: q.name.get_ref().clone(),
        symbol: q.symbol.clone().unwrap_or_else(|| q.name.get_ref().clone()),
        unit: q.unit.clone(),
    };
    let mut state_list = Vec::new();
    let mut start = Vec::new();
    for (i, s) in states.get_ref().iter().enumerate() {
        names.insert(s.name.get_ref().clone(), graph.var(Var::State(i as u16)));
        state_list.push(quantity(s));
        start.push(s.start.as_ref().map_or(0.0, |v| *v.get_ref()));
    }
    let mut param_list = Vec::new();
    for (i, p) in params.iter().enumerate() {
        names.insert(p.name.get_ref().clone(), graph.var(Var::Param(i as u16)));
        let Some(default) = &p.default else {
            return Err(place.error(
                p.name.span().start,
                format!("parameter '{}' has no `default`", p.name.get_ref()),
            ));
        };
        let param = Parameter {
            quantity: quantity(p),
            default: *default.get_ref(),
            min: p.min,
            max: p.max,
            positive: p.positive,
        };
        param_list.push(param);
    }
    names.insert("t".into(), graph.var(Var::Time));
    names.insert("pi".into(), graph.constant(std::f64::consts::PI));

    // The auxiliary expressions, each after those it reads.
    let written: BTreeMap<String, (toml::Spanned<String>, Written)> = aux
        .into_iter()
        .map(|(k, v)| Ok((k.get_ref().clone(), (k, place.expression(&v)?))))
        .collect::<Result<_, ModelFileError>>()?;
    for name in aux_order(place, &written)? {
        let (_, w) = &written[&name];
        let id = lower(place, &mut graph, &names, w)?;
        names.insert(name, id);
    }

    let h = lower(place, &mut graph, &names, &place.expression(&switching)?)?;
    let n = state_list.len();
    let field_span = field.span();
    let field = field.into_inner();
    let side = |f: Option<toml::Spanned<Vec<toml::Spanned<String>>>>,
                symbol: &str,
                key: &str,
                graph: &mut Graph| {
        let Some(f) = f else {
            return Err(place.error(
                field_span.start,
                format!("the model has no {symbol}: add `{key} = [...]` under [field], one expression a state"),
            ));
        };
        if f.get_ref().len() != n {
            return Err(place.error(
                f.span().start,
                format!(
                    "{symbol} has {} component{}, but the model has {n} state{}",
                    f.get_ref().len(),
                    if f.get_ref().len() == 1 { "" } else { "s" },
                    if n == 1 { "" } else { "s" }
                ),
            ));
        }
        f.get_ref()
            .iter()
            .map(|e| lower(place, graph, &names, &place.expression(e)?))
            .collect::<Result<Vec<Id>, _>>()
    };
    let f_minus = side(field.minus, "f₋", "minus", &mut graph)?;
    let f_plus = side(field.plus, "f₊", "plus", &mut graph)?;

    let clock = match time {
        None => Clock::Autonomous { section: h },
        Some(file::RawTime {
            period: Some(p),
            section: None,
        }) => {
            let period = lower(place, &mut graph, &names, &place.expression(&p)?)?;
            let moves = (0..n).any(|i| graph.depends_on(period, Var::State(i as u16)))
                || graph.depends_on(period, Var::Time);
            if moves {
                return Err(place.error(
                    p.span().start,
                    "the period may depend on the parameters only",
                ));
            }
            Clock::Forced { period }
        }
        Some(file::RawTime {
            period: None,
            section: None,
        }) => Clock::Autonomous { section: h },
        Some(file::RawTime {
            period: None,
            section: Some(s),
        }) => {
            let section = lower(place, &mut graph, &names, &place.expression(&s)?)?;
            if graph.depends_on(section, Var::Time) {
                return Err(place.error(
                    s.span().start,
                    "an autonomous system's section may not depend on t",
                ));
            }
            Clock::Autonomous { section }
        }
        Some(file::RawTime {
            period: Some(_),
            section: Some(s),
        }) => return Err(place.error(
            s.span().start,
            "give [time] a `period` (a forced system) or a `section` (an autonomous one), not both",
        )),
    };
    if let Clock::Autonomous { .. } = clock {
        let forced = (0..n).any(|i| {
            graph.depends_on(f_minus[i], Var::Time) || graph.depends_on(f_plus[i], Var::Time)
        }) || graph.depends_on(h, Var::Time);
        if forced {
            return Err(place.error(
                field_span.start,
                "the fields or h depend on t, but [time] gives no `period`: a forced system needs its period",
            ));
        }
    }

    let section = match clock {
        Clock::Forced { .. } => graph.constant(0.0),
        Clock::Autonomous { section } => section,
    };
    let derived = derive(&mut graph, h, f_minus, f_plus, section);
    let tapes = tapes(&graph, &derived, clock);
    let regimes = regimes.unwrap_or(file::RawRegimes {
        minus: None,
        plus: None,
        sliding: None,
    });
    let regimes = Regimes {
        minus: regimes.minus.unwrap_or_else(|| "minus side".into()),
        plus: regimes.plus.unwrap_or_else(|| "plus side".into()),
        sliding: regimes.sliding.unwrap_or_else(|| "sliding".into()),
    };
    Ok(System {
        id: String::new(),
        name,
        source,
        text: String::new(),
        hash: String::new(),
        states: state_list,
        start,
        params: param_list,
        regimes,
        clock,
        graph,
        derived,
        tapes,
    })
}

/// An expression lowered into the graph, with unknown names refused at
/// their place.
fn lower(
    place: &Place,
    graph: &mut Graph,
    names: &HashMap<String, Id>,
    w: &Written,
) -> Result<Id, ModelFileError> {
    let mut used = Vec::new();
    w.ast.names(&mut used);
    for (n, span) in used {
        if !names.contains_key(&n) {
            return Err(place.error(
                w.base + span.start,
                format!("unknown symbol '{n}' (not a state, parameter or auxiliary expression of this model, nor t or pi)"),
            ));
        }
    }
    w.ast
        .lower(graph, &|n| names.get(n).copied())
        .map_err(|e| place.expr_error(w.base, e))
}

/// The auxiliary expressions in an order where each comes after those it
/// reads; a cycle is refused, named from its first member.
fn aux_order(
    place: &Place,
    written: &BTreeMap<String, (toml::Spanned<String>, Written)>,
) -> Result<Vec<String>, ModelFileError> {
    let reads: BTreeMap<&str, Vec<String>> = written
        .iter()
        .map(|(k, (_, w))| {
            let mut used = Vec::new();
            w.ast.names(&mut used);
            let deps = used
                .into_iter()
                .map(|(n, _)| n)
                .filter(|n| written.contains_key(n))
                .collect();
            (k.as_str(), deps)
        })
        .collect();
    // Depth-first, with the path kept to name a cycle.
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        Open,
        Done,
    }
    let mut mark: BTreeMap<&str, Mark> = reads.keys().map(|k| (*k, Mark::New)).collect();
    let mut order = Vec::new();
    for &root in reads.keys() {
        if mark[root] != Mark::New {
            continue;
        }
        let mut path: Vec<(&str, usize)> = vec![(root, 0)];
        mark.insert(root, Mark::Open);
        while let Some(&mut (node, ref mut next)) = path.last_mut() {
            if let Some(dep) = reads[node].get(*next) {
                *next += 1;
                match mark[dep.as_str()] {
                    Mark::Done => {}
                    Mark::Open => {
                        let from = path
                            .iter()
                            .position(|(n, _)| *n == dep.as_str())
                            .expect("an open node is on the path");
                        let mut cycle: Vec<&str> = path[from..].iter().map(|(n, _)| *n).collect();
                        cycle.push(dep);
                        let (key, _) = &written[dep];
                        return Err(place.error(
                            key.span().start,
                            format!(
                                "the auxiliary expressions form a cycle: {}",
                                cycle.join(" → ")
                            ),
                        ));
                    }
                    Mark::New => {
                        mark.insert(dep, Mark::Open);
                        path.push((dep, 0));
                    }
                }
            } else {
                mark.insert(node, Mark::Done);
                order.push(node.to_string());
                path.pop();
            }
        }
    }
    Ok(order)
}

/// Everything derived from h, f₋ and f₊, as nodes of the graph. Each
/// field is first taken as it is on its own side (see [`Graph::on_side`]).
fn derive(graph: &mut Graph, h: Id, f_minus: Vec<Id>, f_plus: Vec<Id>, section: Id) -> Derived {
    let n = f_minus.len();
    let f_minus: Vec<Id> = f_minus.iter().map(|&f| graph.on_side(f, h, -1.0)).collect();
    let f_plus: Vec<Id> = f_plus.iter().map(|&f| graph.on_side(f, h, 1.0)).collect();
    let grad_h: Vec<Id> = (0..n)
        .map(|i| graph.derivative(h, Var::State(i as u16)))
        .collect();
    let h_t = graph.derivative(h, Var::Time);
    let rate = |graph: &mut Graph, f: &[Id]| {
        let terms: Vec<Id> = grad_h
            .iter()
            .zip(f)
            .map(|(&g, &fi)| graph.mul(g, fi))
            .collect();
        let dot = graph.sum(terms);
        graph.add(dot, h_t)
    };
    let k_minus = rate(graph, &f_minus);
    let k_plus = rate(graph, &f_plus);
    // The Filippov convex combination f₋ + λ (f₊ − f₋), λ = K₋ / (K₋ − K₊):
    // a component the two sides share is that component itself.
    let gap = graph.sub(k_minus, k_plus);
    let lambda = graph.div(k_minus, gap);
    let sliding: Vec<Id> = (0..n)
        .map(|i| {
            if f_minus[i] == f_plus[i] {
                return f_minus[i];
            }
            let jump = graph.sub(f_plus[i], f_minus[i]);
            let towards = graph.mul(lambda, jump);
            graph.add(f_minus[i], towards)
        })
        .collect();
    let fields = [f_minus, f_plus, sliding];
    let jacobians = std::array::from_fn(|s| {
        let f = fields[s].clone();
        f.iter()
            .flat_map(|&fi| (0..n).map(move |j| (fi, j)))
            .map(|(fi, j)| graph.derivative(fi, Var::State(j as u16)))
            .collect()
    });
    Derived {
        h,
        h_t,
        grad_h,
        fields,
        k_minus,
        k_plus,
        jacobians,
        section,
    }
}

fn tapes(graph: &Graph, d: &Derived, clock: Clock) -> Tapes {
    let mut gradient = d.grad_h.clone();
    gradient.push(d.h_t);
    Tapes {
        fields: std::array::from_fn(|s| graph.tape(&d.fields[s])),
        jacobians: std::array::from_fn(|s| graph.tape(&d.jacobians[s])),
        variational: std::array::from_fn(|s| {
            graph.tape(&[&d.fields[s][..], &d.jacobians[s][..]].concat())
        }),
        switching: graph.tape(&[d.h, d.k_minus, d.k_plus]),
        level: graph.tape(&[d.h]),
        level_affine: !graph
            .reachable(&gradient)
            .iter()
            .any(|&g| matches!(graph.op(g), Op::Var(Var::State(_) | Var::Time))),
        stage: graph.tape(&d.stage_roots()),
        gradient: graph.tape(&gradient),
        clock: graph.tape(&[match clock {
            Clock::Forced { period } => period,
            Clock::Autonomous { section } => section,
        }]),
        native: OnceLock::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::expr::{Cmp, Scalar};
    use super::*;

    /// A forward-mode dual number a + b ε, ε² = 0: evaluating the fields'
    /// tapes on duals gives their derivatives independently of the
    /// symbolic ones.
    #[derive(Debug, Clone, Copy)]
    struct Dual(f64, f64);

    impl Scalar for Dual {
        fn constant(v: f64) -> Self {
            Dual(v, 0.0)
        }
        fn add(self, o: Self) -> Self {
            Dual(self.0 + o.0, self.1 + o.1)
        }
        fn sub(self, o: Self) -> Self {
            Dual(self.0 - o.0, self.1 - o.1)
        }
        fn mul(self, o: Self) -> Self {
            Dual(self.0 * o.0, self.1 * o.0 + self.0 * o.1)
        }
        fn div(self, o: Self) -> Self {
            Dual(self.0 / o.0, (self.1 * o.0 - self.0 * o.1) / (o.0 * o.0))
        }
        fn mul_add(self, b: Self, c: Self) -> Self {
            self.mul(b).add(c)
        }
        fn neg(self) -> Self {
            Dual(-self.0, -self.1)
        }
        fn powi(self, n: i32) -> Self {
            Dual(self.0.powi(n), n as f64 * self.0.powi(n - 1) * self.1)
        }
        fn abs(self) -> Self {
            if self.0 < 0.0 {
                self.neg()
            } else {
                self
            }
        }
        fn sign(self) -> Self {
            Dual(expr::sign(self.0), 0.0)
        }
        fn sqrt(self) -> Self {
            let s = self.0.sqrt();
            Dual(s, self.1 / (2.0 * s))
        }
        fn exp(self) -> Self {
            let e = self.0.exp();
            Dual(e, e * self.1)
        }
        fn sin(self) -> Self {
            Dual(self.0.sin(), self.0.cos() * self.1)
        }
        fn cos(self) -> Self {
            Dual(self.0.cos(), -self.0.sin() * self.1)
        }
        fn min(self, o: Self) -> Self {
            self.select(Cmp::Le, o, self, o)
        }
        fn max(self, o: Self) -> Self {
            o.select(Cmp::Le, self, self, o)
        }
        fn select(self, cmp: Cmp, o: Self, then: Self, otherwise: Self) -> Self {
            if cmp.holds(self.0, o.0) {
                then
            } else {
                otherwise
            }
        }
    }

    /// Points to check a model at: its start, and states spread around it
    /// with a few parameter sets, away from the kinks of abs/min/max.
    fn points(sys: &System) -> Vec<(f64, Vec<f64>, Vec<f64>)> {
        let n = sys.dimension();
        let p = sys.defaults();
        (0..6)
            .map(|k| {
                let x: Vec<f64> = (0..n)
                    .map(|i| {
                        sys.start[i]
                            + 0.37 * (k as f64 + 1.0) * ((i + k) as f64 * 1.7).sin()
                            + 0.1 * k as f64
                    })
                    .collect();
                let p: Vec<f64> = p.iter().map(|v| v * (1.0 + 0.05 * k as f64)).collect();
                (0.3 + 0.45 * k as f64, x, p)
            })
            .collect()
    }

    fn close(a: f64, b: f64, what: &str) {
        assert!(
            (a - b).abs() <= 1e-11 * (1.0 + a.abs().max(b.abs())),
            "{what}: {a} vs {b}"
        );
    }

    #[test]
    fn every_shipped_model_reads() {
        for (name, _) in SHIPPED {
            let sys = System::shipped(name).unwrap();
            assert_eq!(sys.id, name);
            assert!(!sys.states.is_empty());
            assert_eq!(sys.hash.len(), 16);
        }
        let relay = System::shipped("relay_feedback").unwrap();
        assert!(matches!(relay.clock, Clock::Autonomous { .. }));
        assert_eq!(relay.start, vec![0.0, -0.001, -0.02]);
        let paper = System::paper();
        let mut s = Scratch::new();
        let period = paper.period(&paper.defaults(), &mut s).unwrap();
        close(period, std::f64::consts::TAU / 10.0, "period");
    }

    /// The paper's two files are what the built-in engine computes: at
    /// points on both sides, and for the dead zone inside and outside its
    /// kinks, the files' fields, rates and Jacobians equal the built-in
    /// model's (its K-rates are the x3-rates, K of the file over Rl), and
    /// only those two texts are taken as compiled.
    #[test]
    fn a_fields_flops_are_counted_on_its_moving_operations() {
        // Model A's f₊: (x2, -2 zeta x2 - x1 + a cos(omega t) - F). With
        // -2 zeta fixed, one side's moving work is (-2 zeta) x2, - x1,
        // omega t, cos, a cos(..), + and - F: 6 operations and one cosine
        // (the first component reads a state and does nothing).
        let a = System::shipped("coulomb_oscillator").unwrap();
        let flops = a.field_flops();
        assert_eq!((flops.arithmetic, flops.special), (6, 1), "{flops:?}");
        // Both sides share all but the friction term: as many each.
        let n = a.dimension();
        assert_eq!(a.tapes.stage.flops(0..n), a.tapes.stage.flops(n..2 * n));
        // Both together share all of it but the last operation.
        assert_eq!(a.tapes.stage.flops(0..2 * n).arithmetic, 7);
    }

    #[test]
    fn the_paper_files_are_the_built_in_model() {
        use crate::core::model::{self as builtin, Jacobian, Mode, Params};
        for (name, text) in &SHIPPED[..2] {
            let sys = System::shipped(name).unwrap();
            let backlash = sys.compiled().expect("a paper file is compiled");
            let mut s = Scratch::new();
            let mut points = points(&sys);
            points.push((0.1, vec![0.4, -0.3, 9.7], sys.defaults()));
            points.push((2.0, vec![-1.6, 0.8, 10.4], sys.defaults()));
            for (t, x, p) in points {
                let params = Params::from_array(p.clone().try_into().unwrap());
                let c = params.coeffs::<f64>();
                let x3 = [x[0], x[1], x[2]];
                let forcing = (params.omega * t).sin();
                for (side, mode) in [
                    (Side::Minus, Mode::Omega1),
                    (Side::Plus, Mode::Omega2),
                    (Side::Sliding, Mode::Stick),
                ] {
                    let mut f = vec![0.0; 3];
                    sys.field(side, t, &x, &p, &mut s, &mut f);
                    let b = builtin::field_dyn(&c, backlash, x3, mode, forcing);
                    for i in 0..3 {
                        close(f[i], b[i], &format!("{name} {side:?} f[{i}]"));
                    }
                    let mut jac = vec![0.0; 9];
                    sys.jacobian(side, t, &x, &p, &mut s, &mut jac);
                    let sign = mode.friction_sign::<f64>();
                    let j = Jacobian::at(&c, x3, sign, builtin::dg_dyn(backlash, x[0]));
                    for col in 0..3 {
                        let mut e = [0.0; 3];
                        e[col] = 1.0;
                        let b = j.apply(&c, e);
                        for row in 0..3 {
                            close(
                                jac[row * 3 + col],
                                b[row],
                                &format!("{name} {side:?} J[{row}][{col}]"),
                            );
                        }
                    }
                }
                let [h, k_minus, k_plus] = sys.switching(t, &x, &p, &mut s);
                let (k1, k2) = builtin::k_rates_dyn(&c, backlash, x3);
                close(h, builtin::slip(&c, x[2]), &format!("{name} h"));
                close(k_minus, params.rl * k1, &format!("{name} K-"));
                close(k_plus, params.rl * k2, &format!("{name} K+"));
            }
            let copy = System::parse(
                "copy",
                "copy.toml",
                format!("{text}\n# a copy\n").as_bytes(),
            )
            .unwrap();
            assert_eq!(
                copy.compiled(),
                None,
                "{name}: a changed text runs at run time"
            );
        }
        for (name, _) in &SHIPPED[2..] {
            assert_eq!(System::shipped(name).unwrap().compiled(), None, "{name}");
        }
    }

    /// The symbolic Jacobians, ∇h, ∂h/∂t and K± against dual numbers, at
    /// points on and off Σ, for every shipped model.
    #[test]
    fn derivatives_match_dual_numbers() {
        for (name, _) in SHIPPED {
            let sys = System::shipped(name).unwrap();
            let n = sys.dimension();
            let mut s = Scratch::new();
            let mut ds = Vec::new();
            for (t, x, p) in points(&sys) {
                let pd: Vec<Dual> = p.iter().map(|&v| Dual(v, 0.0)).collect();
                for side in Side::ALL {
                    let mut jac = vec![0.0; n * n];
                    sys.jacobian(side, t, &x, &p, &mut s, &mut jac);
                    for j in 0..n {
                        let xd: Vec<Dual> =
                            (0..n).map(|i| Dual(x[i], (i == j) as u8 as f64)).collect();
                        let mut f = vec![Dual(0.0, 0.0); n];
                        sys.tapes.fields[side.index()].eval(
                            Dual(t, 0.0),
                            &xd,
                            &pd,
                            &mut ds,
                            &mut f,
                        );
                        for i in 0..n {
                            close(
                                jac[i * n + j],
                                f[i].1,
                                &format!("{name} {side:?} J[{i}][{j}]"),
                            );
                        }
                    }
                }
                // ∇h and ∂h/∂t from duals of the switching tape, and K± as their
                // products with the fields.
                let mut grad = vec![0.0; n];
                let h_t = sys.gradient(t, &x, &p, &mut s, &mut grad);
                for (j, symbolic) in grad.iter().chain([&h_t]).enumerate() {
                    let xd: Vec<Dual> = (0..n).map(|i| Dual(x[i], (i == j) as u8 as f64)).collect();
                    let td = Dual(t, (j == n) as u8 as f64);
                    let mut out = [Dual(0.0, 0.0); 3];
                    sys.tapes.switching.eval(td, &xd, &pd, &mut ds, &mut out);
                    close(*symbolic, out[0].1, &format!("{name} dh/d{j}"));
                }
                let [_, k_minus, k_plus] = sys.switching(t, &x, &p, &mut s);
                for (side, k) in [(Side::Minus, k_minus), (Side::Plus, k_plus)] {
                    let mut f = vec![0.0; n];
                    sys.field(side, t, &x, &p, &mut s, &mut f);
                    let dot: f64 = grad.iter().zip(&f).map(|(g, f)| g * f).sum::<f64>() + h_t;
                    close(k, dot, &format!("{name} K {side:?}"));
                }
            }
        }
    }

    /// The sliding field keeps h still: ∇h·f_s + ∂h/∂t = 0, and it is the
    /// convex combination of f₋ and f₊ that does so.
    #[test]
    fn the_sliding_field_stays_on_sigma() {
        for (name, _) in SHIPPED {
            let sys = System::shipped(name).unwrap();
            let n = sys.dimension();
            let mut s = Scratch::new();
            for (t, x, p) in points(&sys) {
                let (mut fs, mut fm, mut fp, mut grad) =
                    (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
                sys.field(Side::Sliding, t, &x, &p, &mut s, &mut fs);
                sys.field(Side::Minus, t, &x, &p, &mut s, &mut fm);
                sys.field(Side::Plus, t, &x, &p, &mut s, &mut fp);
                let h_t = sys.gradient(t, &x, &p, &mut s, &mut grad);
                let rate: f64 = grad.iter().zip(&fs).map(|(g, f)| g * f).sum::<f64>() + h_t;
                let scale: f64 = grad
                    .iter()
                    .zip(&fm)
                    .map(|(g, f)| (g * f).abs())
                    .sum::<f64>()
                    + h_t.abs();
                assert!(rate.abs() <= 1e-12 * (1.0 + scale), "{name}: {rate}");
                let [_, km, kp] = sys.switching(t, &x, &p, &mut s);
                let lambda = km / (km - kp);
                for i in 0..n {
                    close(
                        fs[i],
                        (1.0 - lambda) * fm[i] + lambda * fp[i],
                        &format!("{name} fs[{i}]"),
                    );
                }
            }
        }
    }

    /// A crossing's saltation matrix maps the field before onto the field
    /// after (S f₋ = f₊), and a sliding entry's maps every perturbation
    /// onto Σ's tangent plane (∇h·S δ = 0 where h does not move with t).
    #[test]
    fn saltation_matrices_keep_their_identities() {
        for (name, _) in SHIPPED {
            let sys = System::shipped(name).unwrap();
            let n = sys.dimension();
            let mut s = Scratch::new();
            for (t, x, p) in points(&sys) {
                let (mut fm, mut fp, mut grad) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
                sys.field(Side::Minus, t, &x, &p, &mut s, &mut fm);
                sys.field(Side::Plus, t, &x, &p, &mut s, &mut fp);
                let h_t = sys.gradient(t, &x, &p, &mut s, &mut grad);
                let cross = sys.saltation(Side::Minus, Side::Plus, t, &x, &p, &mut s);
                for i in 0..n {
                    let sf: f64 = (0..n).map(|j| cross[i * n + j] * fm[j]).sum();
                    // With ∂h/∂t ≠ 0, S f₋ = f₊ + (f₊ − f₋) ∂h/∂t / K₋.
                    let km: f64 = grad.iter().zip(&fm).map(|(g, f)| g * f).sum::<f64>() + h_t;
                    close(
                        sf,
                        fp[i] - (fp[i] - fm[i]) * h_t / km,
                        &format!("{name} S f₋"),
                    );
                }
                if h_t == 0.0 {
                    let entry = sys.saltation(Side::Minus, Side::Sliding, t, &x, &p, &mut s);
                    for j in 0..n {
                        let normal: f64 = (0..n).map(|i| grad[i] * entry[i * n + j]).sum();
                        let scale: f64 = grad.iter().map(|g| g.abs()).sum();
                        assert!(normal.abs() <= 1e-11 * scale, "{name} ∇h·S e{j} = {normal}");
                    }
                }
                let exit = sys.saltation(Side::Sliding, Side::Plus, t, &x, &p, &mut s);
                assert!(exit
                    .iter()
                    .enumerate()
                    .all(|(k, &v)| v == if k % (n + 1) == 0 { 1.0 } else { 0.0 }));
            }
        }
    }

    fn refusal(text: &str) -> String {
        System::parse("bad", "bad.toml", text.as_bytes())
            .unwrap_err()
            .to_string()
    }

    const GOOD: &str = r#"name = "t"
switching = "x"
[[state]]
name = "x"
[[parameter]]
name = "k"
default = 1.0
[field]
minus = ["1 - k*x"]
plus = ["-1"]
"#;

    #[test]
    fn a_minimal_model_reads() {
        let sys = System::parse("ok", "ok.toml", GOOD.as_bytes()).unwrap();
        assert_eq!(sys.regimes.of(Side::Sliding), "sliding");
        let mut s = Scratch::new();
        let mut f = [0.0];
        sys.field(Side::Sliding, 0.0, &[0.0], &[1.0], &mut s, &mut f);
        assert_eq!(f[0], 0.0);
    }

    /// Every bad model is refused with its line and column and a message
    /// that names what is wrong.
    #[test]
    fn bad_models_say_where_and_what() {
        let cases: Vec<(String, &str)> = vec![
            (
                GOOD.replace("1 - k*x", "1 - q*x"),
                "bad.toml:9:15: unknown symbol 'q'",
            ),
            (
                GOOD.replace("plus = [\"-1\"]", "plus = [\"-1\", \"2\"]"),
                "bad.toml:10:8: f₊ has 2 components, but the model has 1 state",
            ),
            (
                GOOD.replace("name = \"k\"", "name = \"x\""),
                "bad.toml:6:8: parameter 'x' is named like a state",
            ),
            (
                GOOD.replace("minus = [\"1 - k*x\"]\n", ""),
                "bad.toml:8:1: the model has no f₋",
            ),
            (
                format!("{GOOD}[aux]\na = \"b + 1\"\nb = \"c\"\nc = \"a*x\"\n"),
                "bad.toml:12:1: the auxiliary expressions form a cycle: a → b → c → a",
            ),
            (
                GOOD.replace("1 - k*x", "1 - k/0"),
                "bad.toml:9:17: division by zero",
            ),
            (
                GOOD.replace("name = \"k\"", "name = \"loop\""),
                "bad.toml:6:8: 'loop' is a reserved word",
            ),
            (
                GOOD.replace("name = \"k\"", "name = \"fn\""),
                "'fn' is a reserved word",
            ),
            (
                GOOD.replace("name = \"k\"", "name = \"match\""),
                "'match' is a reserved word",
            ),
            (
                GOOD.replace("name = \"x\"", "name = \"sin\"")
                    .replace("switching = \"x\"", "switching = \"sin\""),
                "'sin' is a reserved word",
            ),
            (
                GOOD.replace(
                    "1 - k*x",
                    &format!("{}x{}", "(".repeat(3000), ")".repeat(3000)),
                ),
                "nests deeper than 200",
            ),
            (
                GOOD.replace("1 - k*x", "1 - k*x +"),
                "bad.toml:9:20: expected a number, a name or '('",
            ),
            (
                GOOD.replace("default = 1.0", "deflaut = 1.0"),
                "bad.toml:7:1: unknown field `deflaut`",
            ),
            (
                GOOD.replace("switching = \"x\"", "switching = \"x*t\""),
                "the fields or h depend on t, but [time] gives no `period`",
            ),
        ];
        for (text, want) in cases {
            let got = refusal(&text);
            assert!(got.contains(want), "want {want:?}, got {got:?}");
        }
        let mut bytes = GOOD.as_bytes().to_vec();
        bytes.splice(2..2, [0xff, 0xfe]);
        let got = System::parse("bad", "bad.toml", &bytes)
            .unwrap_err()
            .to_string();
        assert!(
            got.starts_with(
                "bad.toml:1:3: the model file is not UTF-8 text (byte 0xff at offset 2)"
            ),
            "{got}"
        );
        let big = format!("{GOOD}#{}\n", "x".repeat(3 << 20));
        let got = refusal(&big);
        assert!(got.contains("may be at most 1048576 bytes"), "{got}");
    }
}
