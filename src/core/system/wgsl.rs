//! WGSL generated from a model's graph: one function per derived quantity
//! (the three fields, their Jacobians, and h with K₋ and K₊), written as
//! straight-line code with one `let` per shared node, so the GPU runs the
//! same expressions as the CPU tapes. In f64, where WGSL has no `exp`,
//! `sin` or `cos`, they come from a prelude of range reductions and series.

use super::expr::{Cmp, Graph, Id, Op, Var};
use super::{Side, System};
use std::fmt::Write;

/// The functions of an f64 module that WGSL lacks for f64: exp, sin and
/// cos, to within a few units in the last place on the ranges a model
/// meets (|x| up to about 1e8 for sin and cos).
const F64_PRELUDE: &str = r#"
fn m_exp(x: f64) -> f64 {
    if x > 709.78 { return f64(1e308) * f64(10.0); }
    if x < -745.2 { return f64(0.0); }
    let k = round(x * f64(1.4426950408889634));
    let r = (x - k * f64(0.6931471803691238)) - k * f64(1.9082149292705877e-10);
    var s = f64(1.0 / 6227020800.0);
    s = fma(s, r, f64(1.0 / 479001600.0));
    s = fma(s, r, f64(1.0 / 39916800.0));
    s = fma(s, r, f64(1.0 / 3628800.0));
    s = fma(s, r, f64(1.0 / 362880.0));
    s = fma(s, r, f64(1.0 / 40320.0));
    s = fma(s, r, f64(1.0 / 5040.0));
    s = fma(s, r, f64(1.0 / 720.0));
    s = fma(s, r, f64(1.0 / 120.0));
    s = fma(s, r, f64(1.0 / 24.0));
    s = fma(s, r, f64(1.0 / 6.0));
    s = fma(s, r, f64(0.5));
    s = fma(s, r, f64(1.0));
    s = fma(s, r, f64(1.0));
    return ldexp(s, i32(k));
}

// sin and cos of r with |r| <= pi/4, by their Taylor series.
fn m_sin_kernel(r: f64) -> f64 {
    let z = r * r;
    var s = f64(-1.0 / 1307674368000.0);
    s = fma(s, z, f64(1.0 / 6227020800.0));
    s = fma(s, z, f64(-1.0 / 39916800.0));
    s = fma(s, z, f64(1.0 / 362880.0));
    s = fma(s, z, f64(-1.0 / 5040.0));
    s = fma(s, z, f64(1.0 / 120.0));
    s = fma(s, z, f64(-1.0 / 6.0));
    return fma(s * z, r, r);
}

fn m_cos_kernel(r: f64) -> f64 {
    let z = r * r;
    var c = f64(1.0 / 20922789888000.0);
    c = fma(c, z, f64(-1.0 / 87178291200.0));
    c = fma(c, z, f64(1.0 / 479001600.0));
    c = fma(c, z, f64(-1.0 / 3628800.0));
    c = fma(c, z, f64(1.0 / 40320.0));
    c = fma(c, z, f64(-1.0 / 720.0));
    c = fma(c, z, f64(1.0 / 24.0));
    c = fma(c, z, f64(-0.5));
    return fma(c, z, f64(1.0));
}

// x = k pi/2 + r, with pi/2 in three parts (Cody and Waite).
fn m_quadrant(x: f64) -> vec2<f64> {
    let k = round(x * f64(0.6366197723675814));
    let r = ((x - k * f64(1.5707963267341256)) - k * f64(6.077100506303966e-11))
        - k * f64(2.0222662487959506e-21);
    return vec2<f64>(k, r);
}

fn m_sin(x: f64) -> f64 {
    let q = m_quadrant(x);
    let s = m_sin_kernel(q.y);
    let c = m_cos_kernel(q.y);
    let k = i32(q.x - f64(4.0) * floor(q.x * f64(0.25)));
    if k == 0 { return s; }
    if k == 1 { return c; }
    if k == 2 { return -s; }
    return -c;
}

fn m_cos(x: f64) -> f64 {
    let q = m_quadrant(x);
    let s = m_sin_kernel(q.y);
    let c = m_cos_kernel(q.y);
    let k = i32(q.x - f64(4.0) * floor(q.x * f64(0.25)));
    if k == 0 { return c; }
    if k == 1 { return -s; }
    if k == 2 { return -c; }
    return s;
}
"#;

/// The f32 forms, WGSL's own.
const F32_PRELUDE: &str = r#"
fn m_exp(x: f32) -> f32 { return exp(x); }
fn m_sin(x: f32) -> f32 { return sin(x); }
fn m_cos(x: f32) -> f32 { return cos(x); }
"#;

/// A constant as a WGSL literal of type `real` (abstract floats convert
/// exactly, so f64 keeps every bit of the value).
fn literal(v: f64) -> String {
    let s = format!("{v:?}");
    let s = if s.contains(['.', 'e', 'E']) || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    };
    format!("real({s})")
}

/// x^n by squaring, as an expression of the name `a`.
fn power(a: &str, n: i32) -> String {
    let mut factors = Vec::new();
    let mut m = n.unsigned_abs();
    let mut base = a.to_string();
    while m > 0 {
        if m & 1 == 1 {
            factors.push(base.clone());
        }
        m >>= 1;
        if m > 0 {
            base = format!("({base} * {base})");
        }
    }
    let product = if factors.is_empty() {
        "real(1.0)".to_string()
    } else {
        factors.join(" * ")
    };
    if n < 0 {
        format!("(real(1.0) / ({product}))")
    } else {
        format!("({product})")
    }
}

/// One node as a WGSL expression of the `let`s before it.
fn node(op: Op) -> String {
    let v = |id: Id| format!("v{id}");
    match op {
        Op::Const(bits) => literal(f64::from_bits(bits)),
        Op::Var(Var::State(i)) => format!("x[{i}]"),
        Op::Var(Var::Param(i)) => format!("p[{i}]"),
        Op::Var(Var::Time) => "t".into(),
        Op::Neg(a) => format!("-{}", v(a)),
        Op::Add(a, b) => format!("{} + {}", v(a), v(b)),
        Op::Sub(a, b) => format!("{} - {}", v(a), v(b)),
        Op::Mul(a, b) => format!("{} * {}", v(a), v(b)),
        Op::Div(a, b) => format!("{} / {}", v(a), v(b)),
        Op::Powi(a, n) => power(&v(a), n),
        Op::Abs(a) => format!("abs({})", v(a)),
        Op::Sign(a) => format!(
            "select(select(real(0.0), real(-1.0), {a} < real(0.0)), real(1.0), {a} > real(0.0))",
            a = v(a)
        ),
        Op::Sqrt(a) => format!("sqrt({})", v(a)),
        Op::Exp(a) => format!("m_exp({})", v(a)),
        Op::Sin(a) => format!("m_sin({})", v(a)),
        Op::Cos(a) => format!("m_cos({})", v(a)),
        Op::Min(a, b) => format!("min({}, {})", v(a), v(b)),
        Op::Max(a, b) => format!("max({}, {})", v(a), v(b)),
        // The WGSL is written from the graph, which fuses nothing.
        Op::MulAdd { .. } => unreachable!("a graph holds no fused node: only its tapes do"),
        Op::Select {
            cmp,
            a,
            b,
            then,
            otherwise,
        } => {
            let op = match cmp {
                Cmp::Lt => "<",
                Cmp::Le => "<=",
            };
            format!(
                "select({}, {}, {} {op} {})",
                v(otherwise),
                v(then),
                v(a),
                v(b)
            )
        }
    }
}

/// A function of (t, x, p) that returns `roots` as an array.
fn function(out: &mut String, graph: &Graph, name: &str, roots: &[Id], n: usize, np: usize) {
    let _ = writeln!(
        out,
        "fn {name}(t: real, x: array<real, {n}>, p: array<real, {np}>) -> array<real, {}> {{",
        roots.len()
    );
    for id in graph.reachable(roots) {
        let _ = writeln!(out, "    let v{id} = {};", node(graph.op(id)));
    }
    let values: Vec<String> = roots.iter().map(|r| format!("v{r}")).collect();
    let _ = writeln!(
        out,
        "    return array<real, {}>({});\n}}",
        roots.len(),
        values.join(", ")
    );
}

/// The WGSL of a model, in f64 or f32: `alias real`, the prelude, and the
/// functions `m_field_minus`, `m_field_plus`, `m_field_sliding`,
/// `m_jacobian_minus` (and `_plus`, `_sliding`), `m_switching`, which
/// gives (h, K₋, K₊), `m_stage` (f₋, f₊, h, K₋, K₊ and the section,
/// what a fixed step needs at each stage) and `m_gradient` (∇h, ∂h/∂t). The constants `M_STATES` and `M_PARAMS` size the
/// arrays.
pub fn source(system: &System, f64: bool) -> String {
    let n = system.dimension();
    let np = system.params.len().max(1);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "// Generated by slidemap from the model '{}' ({}).",
        system.id, system.hash
    );
    let _ = writeln!(out, "alias real = {};", if f64 { "f64" } else { "f32" });
    let _ = writeln!(
        out,
        "const M_STATES: u32 = {n}u;\nconst M_PARAMS: u32 = {np}u;"
    );
    out.push_str(if f64 { F64_PRELUDE } else { F32_PRELUDE });
    let d = &system.derived;
    for side in Side::ALL {
        let word = side_word(side);
        let k = side as usize;
        function(
            &mut out,
            &system.graph,
            &format!("m_field_{word}"),
            &d.fields[k],
            n,
            np,
        );
        function(
            &mut out,
            &system.graph,
            &format!("m_jacobian_{word}"),
            &d.jacobians[k],
            n,
            np,
        );
    }
    function(
        &mut out,
        &system.graph,
        "m_switching",
        &[d.h, d.k_minus, d.k_plus],
        n,
        np,
    );
    function(&mut out, &system.graph, "m_stage", &d.stage_roots(), n, np);
    let mut gradient = d.grad_h.clone();
    gradient.push(d.h_t);
    function(&mut out, &system.graph, "m_gradient", &gradient, n, np);
    out
}

fn side_word(side: Side) -> &'static str {
    match side {
        Side::Minus => "minus",
        Side::Plus => "plus",
        Side::Sliding => "sliding",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn powers_are_products() {
        assert_eq!(power("a", 3), "(a * (a * a))");
        assert_eq!(power("a", -2), "(real(1.0) / ((a * a)))");
        assert_eq!(literal(2.0), "real(2.0)");
        assert_eq!(literal(1e-300), "real(1e-300)");
    }
}
