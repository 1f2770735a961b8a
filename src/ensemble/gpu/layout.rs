//! Everything the host and `shaders/sweep.wgsl` share, generated from one
//! place: the uniform [`Config`], the bindings, the per-instance records of
//! the field table ([`Coeffs`], `Instance`, `Lane`, `LaneRecord`) as
//! WGSL structs with load and store functions over field-major storage, and
//! the constants. The shader file holds only the algorithm; this module
//! writes the prelude it is compiled with.

use crate::core::fields::{self, Field, Fields, Kind, Visit};
use crate::core::model::{Backlash, Coeffs, Params, CUBIC_A, CUBIC_B};
use crate::core::observe::{Flags, PeriodDetector, Tally, PERIOD_MAX, PERIOD_TOL, RUNAWAY};
use crate::core::real::Real;
use crate::core::spectrum::{Tangent, COLLAPSE_ULPS, GRAZING_ULPS, OCTAVE, RESCALES};
use crate::ensemble::record::{LaneRecord, SIGMA_HITS, STICK_INTERVALS};
use crate::ensemble::scheme::{EventFn, PhaseTable, DENSE_ITERATIONS, DEPARTURE_PROBES};
use crate::ensemble::Precision;
use std::fmt::Write as _;

/// Declares the uniform block: u32 fields only, so its WGSL struct has the
/// same offsets as the `repr(C)` one (the naga layout test checks it).
macro_rules! uniform {
    ($(#[$m:meta])* pub struct $name:ident { $( $(#[$fm:meta])* $field:ident ),* $(,)? }) => {
        $(#[$m])*
        #[repr(C)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
        pub struct $name {
            $( $(#[$fm])* pub $field: u32, )*
        }

        impl $name {
            /// Each field's name and byte offset.
            pub const FIELDS: &'static [(&'static str, usize)] =
                &[$( (stringify!($field), std::mem::offset_of!($name, $field)), )*];
        }
    };
}

uniform! {
    /// The uniform block of one chunk.
    pub struct Config {
        n_instances,
        steps_per_period,
        total_steps,
        transient_steps,
        transient_periods,
        total_periods,
        steps_per_dispatch,
        event_cap,
        /// The step the current dispatch starts at (the host copies it in
        /// before each dispatch): every lane of a chunk takes the same
        /// steps, so the step loop and the phase row's index are uniform,
        /// which lets a GPU read the row once for a subgroup.
        first_step,
    }
}

/// What an instance needs besides its coefficients: the step h = T / N and
/// its initial state (a diverged instance restarts from it).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Instance<R> {
    pub h: R,
    pub x0: [R; 3],
}

impl<R: Real> Fields<R> for Instance<R> {
    fn visit(&mut self, _: usize, v: &mut impl Visit<R>) {
        v.real("h", &mut self.h);
        v.vec3("x0", &mut self.x0);
    }
}

/// The state a GPU thread keeps between dispatches (the tangent state is
/// only touched by kernels built with the Lyapunov spectrum).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Lane<R: Real> {
    pub x: [R; 3],
    /// The mode as a friction sign.
    pub s: R,
    /// Steps taken so far.
    pub step: u32,
    pub tally: Tally<R>,
    pub strobe: PeriodDetector<R>,
    pub tangent: Tangent<R>,
}

impl<R: Real> Fields<R> for Lane<R> {
    fn visit(&mut self, l: usize, v: &mut impl Visit<R>) {
        v.vec3("x", &mut self.x);
        v.real("s", &mut self.s);
        v.count("step", &mut self.step);
        self.tally.visit(l, v);
        self.strobe.visit(l, v);
        self.tangent.visit(l, v);
    }
}

/// Which kernel to build: its precision, backlash law, whether it keeps
/// the 1-D diagram record and the tangent basis, and whether the device has
/// subgroup operations (then the lanes of a subgroup leave their loop of
/// plain steps together when one of them meets an event; without them each
/// lane leaves on its own and waits for the others).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Kernel {
    pub precision: Precision,
    pub backlash: Backlash,
    pub record: bool,
    pub lyapunov: bool,
    pub subgroups: bool,
}

impl Kernel {
    /// Every kernel there is.
    pub fn all() -> Vec<Kernel> {
        let mut v = Vec::new();
        for precision in [Precision::F32, Precision::F64] {
            for backlash in [Backlash::Cubic, Backlash::Deadzone] {
                for record in [false, true] {
                    for lyapunov in [false, true] {
                        for subgroups in [false, true] {
                            v.push(Kernel {
                                precision,
                                backlash,
                                record,
                                lyapunov,
                                subgroups,
                            });
                        }
                    }
                }
            }
        }
        v
    }
}

/// One record kind in storage: its WGSL struct, the buffers of its reals
/// and u32 words, and its fields with their indices there.
#[derive(Debug, Clone)]
pub struct Block {
    /// The WGSL struct.
    pub name: &'static str,
    /// The stem of its functions and constants (`load_lane`, `LANE_X`).
    pub stem: &'static str,
    pub reals: &'static str,
    pub words: &'static str,
    pub writable: bool,
    pub fields: Vec<Field>,
    /// First real and u32 word in the buffers.
    pub start: (usize, usize),
}

impl Block {
    fn new<T: Fields<f32>>(
        name: &'static str,
        stem: &'static str,
        (reals, words): (&'static str, &'static str),
        writable: bool,
        value: T,
        start: (usize, usize),
    ) -> Self {
        Self {
            name,
            stem,
            reals,
            words,
            writable,
            fields: fields::table(value, start.0, start.1),
            start,
        }
    }

    /// Where the block ends in its buffers: (reals, u32 words).
    pub(crate) fn end(&self) -> (usize, usize) {
        let (r, w) = fields::words(&self.fields);
        (self.start.0 + r, self.start.1 + w)
    }

    /// The field named `name` (the tests look fields up).
    #[cfg(test)]
    pub(crate) fn field(&self, name: &str) -> Option<&Field> {
        self.fields.iter().find(|f| f.name == name)
    }
}

/// The storage layout of every record kind.
#[derive(Debug, Clone)]
pub struct Layout {
    /// The model coefficients, then `Instance`, in `params`.
    pub coeffs: Block,
    pub instance: Block,
    /// `Lane` in `state` and `counters`.
    pub lane: Block,
    /// `LaneRecord` in `record` and `record_counts`.
    pub record: Block,
}

impl Layout {
    pub fn new() -> Self {
        let coeffs = Block::new(
            "Coeffs",
            "coeffs",
            ("params", "params"),
            false,
            Coeffs::<f32>::new(&Params::default()),
            (0, 0),
        );
        let instance = Block::new(
            "Instance",
            "instance",
            ("params", "params"),
            false,
            Instance::<f32>::default(),
            coeffs.end(),
        );
        let lane = Block::new(
            "Lane",
            "lane",
            ("state", "counters"),
            true,
            Lane::<f32>::default(),
            (0, 0),
        );
        let record = Block::new(
            "Record",
            "record",
            ("record", "record_counts"),
            true,
            LaneRecord::<f32>::new(false),
            (0, 0),
        );
        Self {
            coeffs,
            instance,
            lane,
            record,
        }
    }

    pub fn blocks(&self) -> [&Block; 4] {
        [&self.coeffs, &self.instance, &self.lane, &self.record]
    }

    /// Words per instance in each storage buffer, by binding name.
    pub(crate) fn words_per_instance(&self, buffer: &str) -> usize {
        self.blocks()
            .iter()
            .map(|b| {
                let (r, w) = fields::words(&b.fields);
                (b.reals == buffer) as usize * r + (b.words == buffer) as usize * w
            })
            .sum()
    }
}

impl Default for Layout {
    fn default() -> Self {
        Self::new()
    }
}

/// The element type of a storage binding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Elem {
    Real,
    U32,
    /// `vec4<real>`: four values a lane reads at once (SIMD software adapters
    /// read storage lane by lane, all of a load's components in one pass).
    Real4,
}

/// How a binding is declared.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Space {
    Uniform,
    Storage { elem: Elem, writable: bool },
}

/// The bindings of group 0, in binding order. The shader's declarations are
/// generated from this table and the host binds its buffers through it.
pub const BINDINGS: [(&str, Space); 7] = [
    ("cfg", Space::Uniform),
    (
        "params",
        Space::Storage {
            elem: Elem::Real,
            writable: false,
        },
    ),
    (
        "state",
        Space::Storage {
            elem: Elem::Real,
            writable: true,
        },
    ),
    (
        "counters",
        Space::Storage {
            elem: Elem::U32,
            writable: true,
        },
    ),
    (
        "table",
        Space::Storage {
            elem: Elem::Real4,
            writable: false,
        },
    ),
    (
        "record",
        Space::Storage {
            elem: Elem::Real,
            writable: true,
        },
    ),
    (
        "record_counts",
        Space::Storage {
            elem: Elem::U32,
            writable: true,
        },
    ),
];

/// The phase table, in rows of four: row `TABLE_DPHI` holds dphi, and row
/// `TABLE_STEPS + k` step k's sin_k, cos_k and forcing at its middle and
/// end (the forcing at its start is sin_k, to the bit). One row is what a
/// step reads.
pub(crate) const TABLE_DPHI: usize = 0;
pub(crate) const TABLE_STEPS: usize = 1;

/// A period's [`PhaseTable`] laid out as the kernel reads it (see
/// [`TABLE_STEPS`]).
pub(crate) fn phase_buffer<R: Real>(table: &PhaseTable<R>) -> Vec<[R; 4]> {
    let phases = table.phases();
    let mut rows = vec![[R::ZERO; 4]; TABLE_STEPS];
    rows[TABLE_DPHI][0] = phases[0].dphi;
    rows.extend(phases.iter().map(|p| {
        assert!(p.forcing[0] == p.sin_k, "the start forcing is sin_k");
        [p.sin_k, p.cos_k, p.forcing[1], p.forcing[2]]
    }));
    rows
}

/// The constants of the prelude, as (name, WGSL type or "" for an abstract
/// number, value).
pub fn constants(kernel: Kernel) -> Vec<(String, &'static str, String)> {
    let Kernel {
        precision,
        backlash,
        record,
        lyapunov,
        ..
    } = kernel;
    let eps = match precision {
        Precision::F32 => f32::EPSILON as f64,
        Precision::F64 => f64::EPSILON,
    };
    let u = |v: usize| format!("{v}u");
    let mut c: Vec<(String, &'static str, String)> = vec![
        (
            "DEADZONE".into(),
            "bool",
            (backlash == Backlash::Deadzone).to_string(),
        ),
        ("RECORD".into(), "bool", record.to_string()),
        ("LYAPUNOV".into(), "bool", lyapunov.to_string()),
        (
            "OCTAVE_UP".into(),
            "real",
            format!("{:e}", 2f64.powi(OCTAVE)),
        ),
        (
            "OCTAVE_DOWN".into(),
            "real",
            format!("{:e}", 2f64.powi(-OCTAVE)),
        ),
        ("RESCALES".into(), "u32", u(RESCALES as usize)),
        (
            "COLLAPSE".into(),
            "real",
            format!("{:e}", COLLAPSE_ULPS * eps),
        ),
        (
            "GRAZING".into(),
            "real",
            format!("{:e}", GRAZING_ULPS * eps),
        ),
        ("SIGMA_HITS".into(), "u32", u(SIGMA_HITS)),
        ("STICK_INTERVALS".into(), "u32", u(STICK_INTERVALS)),
        ("TABLE_DPHI".into(), "u32", u(TABLE_DPHI)),
        ("TABLE_STEPS".into(), "u32", u(TABLE_STEPS)),
        ("PERIOD_MAX".into(), "u32", u(PERIOD_MAX)),
        ("PERIOD_TOL".into(), "", format!("{PERIOD_TOL:e}")),
        ("RUNAWAY".into(), "", format!("{RUNAWAY:e}")),
        ("CUBIC_A".into(), "", format!("{CUBIC_A:e}")),
        ("CUBIC_B".into(), "", format!("{CUBIC_B:e}")),
        (
            "FLAG_DIVERGED".into(),
            "u32",
            format!("{}u", Flags::DIVERGED),
        ),
        (
            "FLAG_EVENT_CAP".into(),
            "u32",
            format!("{}u", Flags::EVENT_CAP),
        ),
        (
            "DENSE_ITERATIONS".into(),
            "u32",
            format!("{DENSE_ITERATIONS}u"),
        ),
        (
            "DEPARTURE_PROBES".into(),
            "u32",
            format!("{DEPARTURE_PROBES}u"),
        ),
        ("EPS".into(), "real", format!("{eps:e}")),
    ];
    for (code, (_, name)) in EventFn::ALL.iter().enumerate() {
        c.push((format!("EV_{name}"), "u32", u(code)));
    }
    c.push(("EV_NONE".into(), "u32", u(EventFn::ALL.len())));
    c
}

fn wgsl_type(kind: Kind) -> &'static str {
    match kind {
        Kind::Real => "real",
        Kind::Count => "u32",
        Kind::Flag => "bool",
        Kind::Vec3 => "vec3<real>",
        Kind::Ring(_) => unreachable!("rings stay in storage"),
    }
}

/// The constant that holds a field's first word, e.g. `LANE_X1_MIN`.
pub fn index_constant(block: &Block, field: &Field) -> String {
    format!("{}_{}", block.stem, field.name).to_uppercase()
}

/// Writes a block's struct, index constants, load/store functions and ring
/// accessors.
fn write_block(out: &mut String, b: &Block) {
    let scalars: Vec<&Field> = b
        .fields
        .iter()
        .filter(|f| !matches!(f.kind, Kind::Ring(_)))
        .collect();
    for f in &b.fields {
        let _ = writeln!(out, "const {}: u32 = {}u;", index_constant(b, f), f.index);
    }
    let _ = writeln!(out, "struct {} {{", b.name);
    for f in &scalars {
        let _ = writeln!(out, "    {}: {},", f.name, wgsl_type(f.kind));
    }
    let _ = writeln!(out, "}}");
    let at = |buffer: &str, f: &Field, d: usize| {
        format!(
            "{buffer}[({} + {d}u) * cfg.n_instances + i]",
            index_constant(b, f)
        )
    };
    let buffer = |f: &Field| if f.kind.is_real() { b.reals } else { b.words };
    let _ = writeln!(
        out,
        "fn load_{}(i: u32) -> {} {{\n    var v: {};",
        b.stem, b.name, b.name
    );
    for f in &scalars {
        let src = buffer(f);
        let value = match f.kind {
            Kind::Vec3 => format!(
                "vec3<real>({}, {}, {})",
                at(src, f, 0),
                at(src, f, 1),
                at(src, f, 2)
            ),
            Kind::Flag => format!("{} != 0u", at(src, f, 0)),
            _ => at(src, f, 0),
        };
        let _ = writeln!(out, "    v.{} = {value};", f.name);
    }
    let _ = writeln!(out, "    return v;\n}}");
    if b.writable {
        let _ = writeln!(out, "fn store_{}(i: u32, v: {}) {{", b.stem, b.name);
        for f in &scalars {
            let dst = buffer(f);
            match f.kind {
                Kind::Vec3 => {
                    for (d, c) in ["x", "y", "z"].iter().enumerate() {
                        let _ = writeln!(out, "    {} = v.{}.{c};", at(dst, f, d), f.name);
                    }
                }
                Kind::Flag => {
                    let _ = writeln!(out, "    {} = select(0u, 1u, v.{});", at(dst, f, 0), f.name);
                }
                _ => {
                    let _ = writeln!(out, "    {} = v.{};", at(dst, f, 0), f.name);
                }
            }
        }
        let _ = writeln!(out, "}}");
    }
    for f in b.fields.iter().filter(|f| matches!(f.kind, Kind::Ring(_))) {
        let k = index_constant(b, f);
        let _ = writeln!(
            out,
            "fn {}_{}(i: u32, k: u32) -> real {{\n    return {}[({k} + k) * cfg.n_instances + i];\n}}",
            b.stem, f.name, b.reals
        );
        if b.writable {
            let _ = writeln!(
                out,
                "fn set_{}_{}(i: u32, k: u32, value: real) {{\n    {}[({k} + k) * cfg.n_instances + i] = value;\n}}",
                b.stem, f.name, b.reals
            );
        }
    }
}

/// The generated prelude of one kernel.
pub(crate) fn prelude(kernel: Kernel) -> String {
    let real = match kernel.precision {
        Precision::F32 => f32::WGSL,
        Precision::F64 => f64::WGSL,
    };
    let mut out = format!(
        "// Generated by src/ensemble/layout.rs from the field table.\nalias real = {real};\n"
    );
    for (name, ty, value) in constants(kernel) {
        let ty = if ty.is_empty() {
            String::new()
        } else {
            format!(": {ty}")
        };
        let _ = writeln!(out, "const {name}{ty} = {value};");
    }
    // Whether any lane of the subgroup holds `b` (each lane alone without
    // subgroup operations).
    let any = if kernel.subgroups {
        "subgroupAny(b)"
    } else {
        "b"
    };
    let _ = writeln!(
        out,
        "fn any_lane(b: bool) -> bool {{\n    return {any};\n}}"
    );
    let _ = writeln!(out, "struct Config {{");
    for (name, _) in Config::FIELDS {
        let _ = writeln!(out, "    {name}: u32,");
    }
    let _ = writeln!(out, "}}");
    for (k, (name, space)) in BINDINGS.iter().enumerate() {
        let decl = match space {
            Space::Uniform => "var<uniform>".to_string(),
            Space::Storage { writable, .. } => format!(
                "var<storage, {}>",
                if *writable { "read_write" } else { "read" }
            ),
        };
        let ty = match space {
            Space::Uniform => "Config",
            Space::Storage {
                elem: Elem::Real, ..
            } => "array<real>",
            Space::Storage {
                elem: Elem::U32, ..
            } => "array<u32>",
            Space::Storage {
                elem: Elem::Real4, ..
            } => "array<vec4<real>>",
        };
        let _ = writeln!(out, "@group(0) @binding({k}) {decl} {name}: {ty};");
    }
    for b in Layout::new().blocks() {
        write_block(&mut out, b);
    }
    out
}

/// The shader's source: the generated prelude, then `shaders/sweep.wgsl`.
pub fn shader_source(kernel: Kernel) -> String {
    format!(
        "{}\n{}",
        prelude(kernel),
        include_str!("../../../shaders/sweep.wgsl")
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::fields::FieldMajor;

    #[test]
    fn blocks_do_not_overlap_in_their_buffers() {
        let layout = Layout::new();
        for buffer in ["params", "state", "counters", "record", "record_counts"] {
            let mut taken = vec![false; layout.words_per_instance(buffer)];
            for b in layout.blocks() {
                for f in &b.fields {
                    let here = if f.kind.is_real() { b.reals } else { b.words };
                    if here != buffer {
                        continue;
                    }
                    for (w, t) in taken
                        .iter_mut()
                        .enumerate()
                        .skip(f.index)
                        .take(f.kind.words())
                    {
                        assert!(!*t, "{buffer} word {w} taken twice ({})", f.name);
                        *t = true;
                    }
                }
            }
            assert!(taken.iter().all(|&t| t), "{buffer} has a gap");
        }
    }

    #[test]
    fn a_lane_survives_field_major_storage() {
        let layout = Layout::new();
        let mut lane = Lane::<f64> {
            x: [1.0, 2.0, 3.0],
            s: -1.0,
            step: 7,
            ..Default::default()
        };
        lane.tally.x1_min[0] = -4.5;
        lane.tally.ever_free[0] = true;
        lane.tally.crossings[0] = 11;
        for k in 0..60 {
            lane.strobe.push([k as f64, 0.5 * k as f64, 9.0]);
        }
        let n = 5;
        let mut store = FieldMajor::<f64>::new(
            n,
            (
                layout.words_per_instance("state"),
                layout.words_per_instance("counters"),
            ),
        );
        store.store(3, &mut lane.clone(), 0, layout.lane.start);
        let mut back = Lane::<f64>::default();
        store.load(3, &mut back, 0, layout.lane.start);
        assert_eq!(back, lane);
        // Field-major: the x1_min word of instance 3 is at index * n + 3.
        let f = layout.lane.field("x1_min").unwrap();
        assert_eq!(store.reals[f.index * n + 3], -4.5);
    }
}
