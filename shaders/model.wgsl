// The fixed-step switched scheme for a model file, one thread per
// instance: the WGSL port of `LaneStep::with_events` in
// src/ensemble/model.rs (same steps, same names; keep them in sync). The
// model's functions (`m_stage`, `m_gradient`, the constants M_STATES and
// M_PARAMS, the alias `real`) are generated before this text by
// src/core/system/wgsl.rs.

struct Control {
    count: u32,
    // The first step of this dispatch, and how many it takes.
    first: u32,
    steps: u32,
    // Steps before the window.
    transient: u32,
    // A forced model's steps per period (t is taken modulo its period, so
    // that f32 keeps the forcing's phase); 0 for an autonomous one.
    period_steps: u32,
    event_cap: u32,
    // Section points kept per instance, in `ring`.
    ring: u32,
    // With the Lyapunov spectrum: the steps between re-orthonormalisations
    // of the tangent basis (a period, or about one time unit); 0 without.
    renormalise: u32,
}

// One value a state per instance, one a parameter, one step each, a
// tally of TALLY values (the window's time on each side, the switches,
// the side now (0 minus, 1 plus, 2 sliding), whether it diverged, and how
// many section points it has kept), and a ring of the last `ctl.ring`
// section points: x(kT) of a forced model, the section's upward crossings of an
// autonomous one.
@group(0) @binding(0) var<storage, read_write> xs: array<real>;
@group(0) @binding(1) var<storage, read> ps: array<real>;
@group(0) @binding(2) var<storage, read> dts: array<real>;
@group(0) @binding(3) var<storage, read_write> tally: array<real>;
@group(0) @binding(4) var<uniform> ctl: Control;
@group(0) @binding(5) var<storage, read_write> ring: array<real>;
// With `ctl.renormalise`: each instance's tangent state, TANGENT values:
// its basis (column k at k * M_STATES), each direction's log-growth in the
// window, a mask of the directions a sliding entry removed, and whether
// the window has started (`TangentBasis` in src/core/system/basis.rs;
// keep in sync).
@group(0) @binding(6) var<storage, read_write> tangents: array<real>;

const TALLY: u32 = 7u;
// f₋, f₊, then h, K₋, K₊ and the section (`STAGE_EXTRA`).
const WIDTH: u32 = 2u * M_STATES + 4u;
const RUNAWAY: f32 = 1e6;

alias State = array<real, M_STATES>;
alias Params = array<real, M_PARAMS>;
const BASIS: u32 = M_STATES * M_STATES;
const TANGENT: u32 = BASIS + M_STATES + 2u;
alias Basis = array<real, BASIS>;
// A direction whose norm falls below this many units in the last place of
// its norm before re-orthonormalisation has collapsed.
const COLLAPSE_ULPS: f32 = 256.0;

struct Rk {
    y: State,
    k0: State,
    k1: State,
}

// The field of `side` from a stage's outputs (`blend`).
fn field_of(stage: array<real, WIDTH>, side: u32) -> State {
    var s = stage;
    var out: State;
    let km = s[2u * M_STATES + 1u];
    let kp = s[2u * M_STATES + 2u];
    for (var i = 0u; i < M_STATES; i++) {
        let minus = s[i];
        let plus = s[M_STATES + i];
        let sliding = minus + km / (km - kp) * (plus - minus);
        out[i] = select(select(sliding, plus, side == 1u), minus, side == 0u);
    }
    return out;
}

fn shifted(x: State, k: State, c: real) -> State {
    var out: State;
    for (var i = 0u; i < M_STATES; i++) {
        out[i] = x[i] + c * k[i];
    }
    return out;
}

fn rk4(t: real, dt: real, x: State, side: u32, p: Params) -> Rk {
    let half = dt * real(0.5);
    let k1 = field_of(m_stage(t, x, p), side);
    let k2 = field_of(m_stage(t + half, shifted(x, k1, half), p), side);
    let k3 = field_of(m_stage(t + half, shifted(x, k2, half), p), side);
    let k4 = field_of(m_stage(t + dt, shifted(x, k3, dt), p), side);
    var y: State;
    for (var i = 0u; i < M_STATES; i++) {
        y[i] = x[i] + dt * real(1.0 / 6.0) * (k1[i] + real(2.0) * (k2[i] + k3[i]) + k4[i]);
    }
    let k_end = field_of(m_stage(t + dt, y, p), side);
    return Rk(y, k1, k_end);
}

// How far past its rule a stage is on `side` (`breaches`).
fn breaches(stage: array<real, WIDTH>, side: u32) -> vec2<real> {
    var s = stage;
    let h = s[2u * M_STATES];
    let km = s[2u * M_STATES + 1u];
    let kp = s[2u * M_STATES + 2u];
    if side == 0u {
        return vec2<real>(h, real(-1.0));
    }
    if side == 1u {
        return vec2<real>(-h, real(-1.0));
    }
    return vec2<real>(-km, kp);
}

fn hermite(x: State, y: State, k0: State, k1: State, piece: real, u: real) -> State {
    let u2 = u * u;
    let u3 = u2 * u;
    let h00 = real(2.0) * u3 - real(3.0) * u2 + real(1.0);
    let h10 = u3 - real(2.0) * u2 + u;
    let h01 = real(3.0) * u2 - real(2.0) * u3;
    let h11 = u3 - u2;
    var out: State;
    for (var i = 0u; i < M_STATES; i++) {
        out[i] = h00 * x[i] + h10 * piece * k0[i] + h01 * y[i] + h11 * piece * k1[i];
    }
    return out;
}

fn breach_at(t: real, piece: real, u: real, x: State, r: Rk, side: u32, which: u32, p: Params) -> real {
    let b = breaches(m_stage(t + u * piece, hermite(x, r.y, r.k0, r.k1, piece, u), p), side);
    return select(b.x, b.y, which == 1u);
}

// The first u in (0, 1] where the breach turns positive (`illinois`).
fn illinois(t: real, piece: real, x: State, r: Rk, side: u32, which: u32, p: Params, g0: real, g1: real) -> real {
    var lo = real(0.0);
    var hi = real(1.0);
    var glo = min(g0, real(0.0));
    var ghi = g1;
    var last = 0;
    for (var k = 0; k < 48; k++) {
        var u = (lo + hi) * real(0.5);
        if ghi - glo > real(0.0) {
            u = lo - glo * (hi - lo) / (ghi - glo);
        }
        if u <= lo || u >= hi {
            u = (lo + hi) * real(0.5);
        }
        if u <= lo || u >= hi {
            break;
        }
        let gu = breach_at(t, piece, u, x, r, side, which, p);
        if gu > real(0.0) {
            hi = u;
            ghi = gu;
            if last == 1 {
                glo = glo * real(0.5);
            }
            last = 1;
        } else {
            lo = u;
            glo = gu;
            if last == -1 {
                ghi = ghi * real(0.5);
            }
            last = -1;
        }
        if hi - lo <= real(4.0) * EPSILON {
            break;
        }
    }
    return hi;
}

// The Filippov rule on Σ (`sigma_rule`).
fn sigma_rule(km: real, kp: real) -> u32 {
    if km > real(0.0) && kp < real(0.0) {
        return 2u;
    }
    if km <= real(0.0) && kp <= real(0.0) {
        return 0u;
    }
    if kp >= -km {
        return 1u;
    }
    return 0u;
}

fn jacobian_of(t: real, x: State, p: Params, side: u32) -> Basis {
    if side == 0u {
        return m_jacobian_minus(t, x, p);
    }
    if side == 1u {
        return m_jacobian_plus(t, x, p);
    }
    return m_jacobian_sliding(t, x, p);
}

// J times every column of w (J row by row).
fn times(j: Basis, w: Basis) -> Basis {
    var a = j;
    var b = w;
    var out: Basis;
    for (var k = 0u; k < M_STATES; k++) {
        for (var i = 0u; i < M_STATES; i++) {
            var sum = real(0.0);
            for (var q = 0u; q < M_STATES; q++) {
                sum += a[i * M_STATES + q] * b[k * M_STATES + q];
            }
            out[k * M_STATES + i] = sum;
        }
    }
    return out;
}

fn along(w: Basis, g: Basis, c: real) -> Basis {
    var out: Basis;
    for (var q = 0u; q < BASIS; q++) {
        out[q] = w[q] + c * g[q];
    }
    return out;
}

// The basis over a step of dt from (t, x) on `side`: RK4 on the state and
// its variational equations together (`tangent_step`).
fn tangent_step(t: real, dt: real, x: State, side: u32, p: Params, w: Basis) -> Basis {
    let half = dt * real(0.5);
    let f1 = field_of(m_stage(t, x, p), side);
    let g1 = times(jacobian_of(t, x, p, side), w);
    let x2 = shifted(x, f1, half);
    let f2 = field_of(m_stage(t + half, x2, p), side);
    let g2 = times(jacobian_of(t + half, x2, p, side), along(w, g1, half));
    let x3 = shifted(x, f2, half);
    let f3 = field_of(m_stage(t + half, x3, p), side);
    let g3 = times(jacobian_of(t + half, x3, p, side), along(w, g2, half));
    let g4 = times(jacobian_of(t + dt, shifted(x, f3, dt), p, side), along(w, g3, dt));
    var out: Basis;
    for (var q = 0u; q < BASIS; q++) {
        out[q] = w[q] + dt * real(1.0 / 6.0) * (g1[q] + real(2.0) * (g2[q] + g3[q]) + g4[q]);
    }
    return out;
}

// Every column of w through the saltation matrix of a switch at (t, x)
// from `before` to `after`: S = I + (f_after − f_before) ∇hᵀ / (∇h·f_before
// + ∂h/∂t), the identity out of sliding (`System::saltation`).
fn saltation(before: u32, after: u32, t: real, x: State, p: Params, w: Basis) -> Basis {
    if before == 2u || before == after {
        return w;
    }
    let stage = m_stage(t, x, p);
    var fb = field_of(stage, before);
    var fa = field_of(stage, after);
    var g = m_gradient(t, x, p);
    var rate = g[M_STATES];
    for (var i = 0u; i < M_STATES; i++) {
        rate += g[i] * fb[i];
    }
    var out = w;
    for (var k = 0u; k < M_STATES; k++) {
        var d = real(0.0);
        for (var j = 0u; j < M_STATES; j++) {
            d += g[j] * out[k * M_STATES + j];
        }
        for (var i = 0u; i < M_STATES; i++) {
            out[k * M_STATES + i] += (fa[i] - fb[i]) * d / rate;
        }
    }
    return out;
}

// A tangent basis with its bookkeeping (`TangentBasis`).
struct Growth {
    w: Basis,
    logs: State,
    collapsed: u32,
    started: bool,
}

// c less its projections on the columns of w that `done` marks.
fn orthogonal(w: Basis, done: u32, c: State) -> State {
    var m = w;
    var v = c;
    for (var q = 0u; q < M_STATES; q++) {
        if (done & (1u << q)) != 0u {
            var d = real(0.0);
            for (var i = 0u; i < M_STATES; i++) {
                d += m[q * M_STATES + i] * v[i];
            }
            for (var i = 0u; i < M_STATES; i++) {
                v[i] -= d * m[q * M_STATES + i];
            }
        }
    }
    return v;
}

fn norm_of(c: State) -> real {
    var v = c;
    var sum = real(0.0);
    for (var i = 0u; i < M_STATES; i++) {
        sum += v[i] * v[i];
    }
    return sqrt(sum);
}

// Modified Gram–Schmidt (`TangentBasis::reorthonormalise`): a direction
// that collapsed onto the others is set to zero and stays zero; at the
// window's start the growths restart, and zero directions are reseeded
// unless the state is sliding. `at_window`: the step is at or past the
// window's start.
fn reorthonormalise(g: Growth, at_window: bool, sliding: bool) -> Growth {
    var out = g;
    let starting = !g.started && at_window;
    let in_window = g.started;
    var done = 0u;
    for (var k = 0u; k < M_STATES; k++) {
        var c: State;
        for (var i = 0u; i < M_STATES; i++) {
            c[i] = out.w[k * M_STATES + i];
        }
        let before = norm_of(c);
        c = orthogonal(out.w, done, c);
        let norm = norm_of(c);
        if before == real(0.0) || norm <= real(COLLAPSE_ULPS) * EPSILON * before {
            for (var i = 0u; i < M_STATES; i++) {
                c[i] = real(0.0);
            }
            if in_window || (starting && sliding) {
                out.collapsed |= 1u << k;
            }
        } else {
            for (var i = 0u; i < M_STATES; i++) {
                c[i] = c[i] / norm;
            }
            if in_window {
                // WGSL has no f64 log; an f32 one errs by 1e-7 of it.
                out.logs[k] += real(log(f32(norm)));
            }
            done |= 1u << k;
        }
        for (var i = 0u; i < M_STATES; i++) {
            out.w[k * M_STATES + i] = c[i];
        }
    }
    if starting {
        out.started = true;
        for (var k = 0u; k < M_STATES; k++) {
            out.logs[k] = real(0.0);
        }
        if !sliding {
            // Zero columns reseeded with unit vectors orthogonal to the rest.
            for (var k = 0u; k < M_STATES; k++) {
                if (done & (1u << k)) != 0u {
                    continue;
                }
                for (var e = 0u; e < M_STATES; e++) {
                    var c: State;
                    c[e] = real(1.0);
                    c = orthogonal(out.w, done, c);
                    let norm = norm_of(c);
                    if norm > real(1e-3) {
                        for (var i = 0u; i < M_STATES; i++) {
                            out.w[k * M_STATES + i] = c[i] / norm;
                        }
                        done |= 1u << k;
                        break;
                    }
                }
            }
        }
    }
    return out;
}

fn finite(v: real) -> bool {
    return v == v && abs(v) <= real(RUNAWAY) * real(1e30);
}

@compute @workgroup_size(64)
fn sweep(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= ctl.count {
        return;
    }
    var x: State;
    for (var k = 0u; k < M_STATES; k++) {
        x[k] = xs[i * M_STATES + k];
    }
    var p: Params;
    for (var k = 0u; k < M_PARAMS; k++) {
        p[k] = ps[i * M_PARAMS + k];
    }
    let dt = dts[i];
    let base = i * TALLY;
    var side = u32(tally[base + 4u]);
    var diverged = tally[base + 5u] > real(0.5);
    var shares = vec3<real>(tally[base], tally[base + 1u], tally[base + 2u]);
    var switches = tally[base + 3u];
    var kept = u32(tally[base + 6u]);
    var before = m_stage(real(0.0), x, p)[2u * M_STATES + 3u];
    // A constant: without tangent bases the kernel holds none of their code.
    let lyapunov = LYAPUNOV && ctl.renormalise > 0u;
    var growth: Growth;
    if lyapunov {
        let at = i * TANGENT;
        for (var q = 0u; q < BASIS; q++) {
            growth.w[q] = tangents[at + q];
        }
        for (var k = 0u; k < M_STATES; k++) {
            growth.logs[k] = tangents[at + BASIS + k];
        }
        growth.collapsed = u32(tangents[at + BASIS + M_STATES]);
        growth.started = tangents[at + BASIS + M_STATES + 1u] > real(0.5);
    }
    let smallest = dt * real(1.0 / 1024.0);
    for (var s = 0u; s < ctl.steps; s++) {
        if diverged {
            break;
        }
        let step = ctl.first + s;
        let in_window = step >= ctl.transient;
        var phase = step;
        if ctl.period_steps > 0u {
            phase = step % ctl.period_steps;
        }
        // One step through its events (`with_events`).
        let start = x;
        var t = real(phase) * dt;
        var remaining = dt;
        var piece = dt;
        var events = 0u;
        // The section at the step's end, where its last piece's end stage
        // gives it.
        var after = before;
        var after_known = false;
        for (var guard = 0u; guard < 256u && remaining > real(0.0); guard++) {
            let r = rk4(t, piece, x, side, p);
            var bad = false;
            for (var k = 0u; k < M_STATES; k++) {
                bad = bad || !finite(r.y[k]);
            }
            if bad && piece > smallest {
                piece = piece * real(0.5);
                continue;
            }
            var end = m_stage(t + piece, r.y, p);
            let breach = breaches(end, side);
            if events == ctl.event_cap || (breach.x <= real(0.0) && breach.y <= real(0.0)) {
                if in_window {
                    shares[side] += piece;
                }
                after = end[2u * M_STATES + 3u];
                after_known = true;
                if lyapunov {
                    growth.w = tangent_step(t, piece, x, side, p, growth.w);
                }
                t += piece;
                x = r.y;
                remaining -= piece;
                piece = remaining;
                continue;
            }
            events += 1u;
            let at_start = breaches(m_stage(t, x, p), side);
            var u = real(1.0);
            var which = 0u;
            if breach.x > real(0.0) {
                u = illinois(t, piece, x, r, side, 0u, p, at_start.x, breach.x);
            }
            if breach.y > real(0.0) {
                let v = illinois(t, piece, x, r, side, 1u, p, at_start.y, breach.y);
                if v < u {
                    u = v;
                    which = 1u;
                }
            }
            let part = u * piece;
            let e = rk4(t, part, x, side, p);
            var st = m_stage(t + part, e.y, p);
            let landed = select(breaches(st, side).x, breaches(st, side).y, which == 1u);
            let start_of = select(at_start.x, at_start.y, which == 1u);
            let near = real(0.01) * abs(start_of) + EPSILON * real(64.0);
            if (abs(landed) > near || !finite(landed)) && piece > smallest {
                piece = piece * real(0.5);
                events -= 1u;
                continue;
            }
            var to = sigma_rule(st[2u * M_STATES + 1u], st[2u * M_STATES + 2u]);
            if side == 2u {
                to = select(1u, 0u, which == 0u);
            }
            if in_window {
                shares[side] += part;
                if to != side {
                    switches += real(1.0);
                }
            }
            if lyapunov {
                growth.w = tangent_step(t, part, x, side, p, growth.w);
                growth.w = saltation(side, to, t + part, e.y, p, growth.w);
            }
            x = e.y;
            if to == 2u && side != 2u {
                // One Newton step along the gradient of h onto Σ.
                var g = m_gradient(t + part, x, p);
                var norm2 = real(0.0);
                for (var k = 0u; k < M_STATES; k++) {
                    norm2 += g[k] * g[k];
                }
                let h = st[2u * M_STATES];
                if norm2 > real(0.0) {
                    for (var k = 0u; k < M_STATES; k++) {
                        x[k] -= h * g[k] / norm2;
                    }
                }
            }
            side = to;
            t += part;
            remaining -= part;
            piece = remaining;
            after_known = false;
        }
        if lyapunov && (step + 1u) % ctl.renormalise == 0u {
            growth = reorthonormalise(growth, step + 1u >= ctl.transient, side == 2u);
        }
        for (var k = 0u; k < M_STATES; k++) {
            diverged = diverged || !(abs(x[k]) < real(RUNAWAY));
        }
        // The section point of this step, if it has one.
        if !after_known {
            after = m_stage(t, x, p)[2u * M_STATES + 3u];
        }
        var point = x;
        var has_point = false;
        if ctl.period_steps > 0u {
            has_point = (step + 1u) % ctl.period_steps == 0u;
        } else if before <= real(0.0) && after > real(0.0) {
            let u = before / (before - after);
            for (var k = 0u; k < M_STATES; k++) {
                point[k] = start[k] + u * (x[k] - start[k]);
            }
            has_point = true;
        }
        before = after;
        if has_point && in_window {
            let slot = (i * ctl.ring + kept % ctl.ring) * M_STATES;
            for (var k = 0u; k < M_STATES; k++) {
                ring[slot + k] = point[k];
            }
            kept += 1u;
        }
    }
    for (var k = 0u; k < M_STATES; k++) {
        xs[i * M_STATES + k] = x[k];
    }
    tally[base] = shares.x;
    tally[base + 1u] = shares.y;
    tally[base + 2u] = shares.z;
    tally[base + 3u] = switches;
    tally[base + 4u] = real(side);
    tally[base + 5u] = select(real(0.0), real(1.0), diverged);
    tally[base + 6u] = real(kept);
    if lyapunov {
        let at = i * TANGENT;
        for (var q = 0u; q < BASIS; q++) {
            tangents[at + q] = growth.w[q];
        }
        for (var k = 0u; k < M_STATES; k++) {
            tangents[at + BASIS + k] = growth.logs[k];
        }
        tangents[at + BASIS + M_STATES] = real(growth.collapsed);
        tangents[at + BASIS + M_STATES + 1u] = select(real(0.0), real(1.0), growth.started);
    }
}
