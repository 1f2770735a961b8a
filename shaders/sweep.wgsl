// The sweep kernel: one thread per parameter instance runs the fixed-step
// switched scheme for `cfg.steps_per_dispatch` steps, keeping its state in
// storage between dispatches. This file is the algorithm only: the WGSL
// port of src/model.rs (the fields), of src/ensemble/scheme.rs (the scheme,
// name for name), of the tangent basis (src/ensemble/tangent.rs and
// src/spectrum.rs) and of the CPU lane loop with the `Tally` methods of
// src/observe.rs. Everything with a layout (`Config`, the bindings, the
// structs `Coeffs`, `Instance`, `Lane` and `Record` with their load and
// store functions, and every constant) comes from the prelude that
// src/ensemble/layout.rs generates from the field table. Where scheme.rs
// and model.rs fuse a multiply-add (`Real::mul_add`) this port writes
// `fma`; WGSL lets an implementation round it once or twice (lavapipe
// rounds twice).

// ---- the model (src/model.rs) ----

fn backlash_g(x1: real) -> real {
    if (DEADZONE) {
        return max(x1 - real(1.0), real(0.0)) + min(x1 + real(1.0), real(0.0));
    }
    return fma(real(CUBIC_A) * x1, x1, -real(CUBIC_B)) * x1;
}

fn backlash_dg(x1: real) -> real {
    if (DEADZONE) {
        return select(real(0.0), real(1.0), abs(x1) >= real(1.0));
    }
    return fma(real(3.0 * CUBIC_A) * x1, x1, -real(CUBIC_B));
}

fn slip(c: Coeffs, x3: real) -> real {
    return c.rl * x3 - c.v;
}

fn load_rate(c: Coeffs, gx: real, x2: real, x3: real) -> real {
    let r = slip(c, x3);
    return c.k2 * gx + c.c3 * x2 - c.c34 * x3 + (c.mu1 - c.mu2 * r * r) * r;
}

// (K1, K2)
fn k_rates(c: Coeffs, x: vec3<real>) -> vec2<real> {
    let rate = load_rate(c, backlash_g(x.x), x.y, x.z);
    return vec2<real>(rate + c.fs, rate - c.fs);
}

fn field(c: Coeffs, x: vec3<real>, s: real, forcing_sin: real) -> vec3<real> {
    let gx = backlash_g(x.x);
    let dx1 = c.alpha * (x.y - x.z);
    let dx2 = fma(c.f1, forcing_sin, fma(c.c1, x.z, fma(-c.k1, gx, c.f0) - c.c12 * x.y));
    let dx3 = fma(s * s, load_rate(c, gx, x.y, x.z), s * c.fs);
    return vec3<real>(dx1, dx2, dx3);
}

// The Filippov rule at a point on Sigma, as a friction sign: 0 stick, 1 Omega1, -1 Omega2.
fn sigma_rule(k: vec2<real>) -> real {
    if (k.x > real(0.0) && k.y < real(0.0)) {
        return real(0.0);
    } else if (k.x <= real(0.0)) {
        return real(1.0);
    }
    return real(-1.0);
}

// ---- the scheme (src/ensemble/scheme.rs) ----

fn sin_cos_small(a: real) -> vec2<real> {
    let a2 = a * a;
    let s = a * (real(1.0) + a2 * (real(-1.0 / 6.0) + a2 * (real(1.0 / 120.0) + a2 * (real(-1.0 / 5040.0)
        + a2 * (real(1.0 / 362880.0) + a2 * (real(-1.0 / 39916800.0) + a2 * (real(1.0 / 6227020800.0)
        + a2 * real(-1.0 / 1307674368000.0))))))));
    let c = real(1.0) + a2 * (real(-0.5) + a2 * (real(1.0 / 24.0) + a2 * (real(-1.0 / 720.0)
        + a2 * (real(1.0 / 40320.0) + a2 * (real(-1.0 / 3628800.0) + a2 * (real(1.0 / 479001600.0)
        + a2 * real(-1.0 / 87178291200.0)))))));
    return vec2<real>(s, c);
}

// A step's phase without its plain-step forcing, which the kernel loop
// reads from the table by itself.
struct StepPhase {
    sin_k: real,
    cos_k: real,
    dphi: real,
}

fn forcing_sin(phase: StepPhase, u: real) -> real {
    let sc = sin_cos_small(u * phase.dphi);
    return phase.sin_k * sc.y + phase.cos_k * sc.x;
}

// The dense output of one RK4 step (Dense in scheme.rs): its start, the
// stages k1, k2 + k3 and k4, and its length.
struct Dense {
    x: vec3<real>,
    k1: vec3<real>,
    k23: vec3<real>,
    k4: vec3<real>,
    dt: real,
}

// The end state and the dense output.
struct Rk4 {
    y: vec3<real>,
    dense: Dense,
}

fn rk4(c: Coeffs, x: vec3<real>, s: real, h: real, f0: real, f1: real, f2: real) -> Rk4 {
    let hh = h * real(0.5);
    let k1 = field(c, x, s, f0);
    let k2 = field(c, fma(vec3<real>(hh), k1, x), s, f1);
    let k3 = field(c, fma(vec3<real>(hh), k2, x), s, f1);
    let k4 = field(c, fma(vec3<real>(h), k3, x), s, f2);
    let h6 = h / real(6.0);
    let k23 = k2 + k3;
    let y = fma(vec3<real>(h6), fma(vec3<real>(real(2.0)), k23, k1) + k4, x);
    return Rk4(y, Dense(x, k1, k23, k4, h));
}

fn rk4_partial(c: Coeffs, phase: StepPhase, h: real, x: vec3<real>, s: real, u: real, du: real) -> Rk4 {
    return rk4(c, x, s, du * h, forcing_sin(phase, u), forcing_sin(phase, u + du * real(0.5)),
               forcing_sin(phase, u + du));
}

fn mode_holds(c: Coeffs, y: vec3<real>, s: real) -> bool {
    let k = k_rates(c, y);
    let off_sigma = s * slip(c, y.z) <= real(0.0);
    let sliding = k.x > real(0.0) && k.y < real(0.0);
    return select(off_sigma, sliding, s == real(0.0));
}

// An event function as w . x + wg g(x1) + d (EventForm in scheme.rs).
struct EventForm {
    w: vec3<real>,
    wg: real,
    d: real,
}

fn event_form(c: Coeffs, which: u32, x: vec3<real>) -> EventForm {
    if (which == EV_SIGMA) {
        return EventForm(vec3<real>(real(0.0), real(0.0), c.rl), real(0.0), -c.v);
    }
    if (which == EV_KINK_HI || which == EV_KINK_LO) {
        return EventForm(vec3<real>(real(1.0), real(0.0), real(0.0)), real(0.0),
                         select(real(1.0), real(-1.0), which == EV_KINK_HI));
    }
    let rest = load_rate(c, real(0.0), real(0.0), x.z);
    return EventForm(vec3<real>(real(0.0), c.c3, real(0.0)), c.k2,
                     rest + select(-c.fs, c.fs, which == EV_K1));
}

fn form_value(f: EventForm, x: vec3<real>) -> real {
    return dot(f.w, x) + f.wg * backlash_g(x.x) + f.d;
}

fn form_slope(f: EventForm, x: vec3<real>, v: vec3<real>) -> real {
    return dot(f.w, v) + f.wg * backlash_dg(x.x) * v.x;
}

// The dead zone's kink a step from x1 = x0 to y0 crosses, or EV_NONE.
fn kink_crossed(x0: real, y0: real) -> u32 {
    if (!DEADZONE) {
        return EV_NONE;
    }
    if ((x0 - real(1.0)) * (y0 - real(1.0)) < real(0.0)) {
        return EV_KINK_HI;
    }
    if ((x0 + real(1.0)) * (y0 + real(1.0)) < real(0.0)) {
        return EV_KINK_LO;
    }
    return EV_NONE;
}

// The dense output's coefficients of 1, tau, tau^2 and tau^3, per component.
struct DenseCubic {
    a0: vec3<real>,
    a1: vec3<real>,
    a2: vec3<real>,
    a3: vec3<real>,
}

fn dense_coefficients(d: Dense) -> DenseCubic {
    let a2 = fma(vec3<real>(real(-0.5)), d.k4, fma(vec3<real>(real(-1.5)), d.k1, d.k23));
    return DenseCubic(d.x, d.dt * d.k1, d.dt * a2,
                      d.dt * real(2.0 / 3.0) * (d.k1 - d.k23 + d.k4));
}

fn dense_state(d: Dense, tau: real) -> vec3<real> {
    let a = dense_coefficients(d);
    let t = vec3<real>(tau);
    return fma(t, fma(t, fma(t, a.a3, a.a2), a.a1), a.a0);
}

// A cubic's value and derivative at t (coefficients of 1, t, t^2, t^3).
fn horner(a: vec4<real>, t: real) -> vec2<real> {
    return vec2<real>(fma(t, fma(t, fma(t, a.w, a.z), a.y), a.x),
                      fma(t, fma(real(3.0) * t, a.w, real(2.0) * a.z), a.y));
}

fn dense_root(f: EventForm, d: Dense, lo_in: real, glo_in: real, g1: real) -> real {
    let a = dense_coefficients(d);
    // The linear part of the event function is a cubic in tau itself.
    let q = vec4<real>(dot(f.w, a.a0) + f.d, dot(f.w, a.a1), dot(f.w, a.a2), dot(f.w, a.a3));
    let p1 = vec4<real>(a.a0.x, a.a1.x, a.a2.x, a.a3.x);
    var lo = lo_in;
    var hi = real(1.0);
    var glo = glo_in;
    let span = g1 - glo;
    var tau = real(0.5) * (lo + real(1.0));
    if (span != real(0.0)) {
        tau = lo - glo * (real(1.0) - lo) / span;
    }
    if (!(tau >= lo && tau <= hi)) {
        tau = real(0.5) * (lo + hi);
    }
    for (var it = 0u; it < DENSE_ITERATIONS; it = it + 1u) {
        let lin = horner(q, tau);
        let x1 = horner(p1, tau);
        let g = lin.x + f.wg * backlash_g(x1.x);
        let dg = lin.y + f.wg * backlash_dg(x1.x) * x1.y;
        if ((g < real(0.0)) == (glo < real(0.0))) {
            lo = tau;
            glo = g;
        } else {
            hi = tau;
        }
        let newton = tau - g / dg;
        if (newton >= lo && newton <= hi) {
            tau = newton;
        } else {
            tau = real(0.5) * (lo + hi);
        }
    }
    return tau;
}

// ---- the tangent basis (src/ensemble/tangent.rs, Tangent in src/spectrum.rs) ----

// The thread's tangent basis and its counts, kept in the lane between dispatches.
var<private> tan_a: vec3<real>;
var<private> tan_b: vec3<real>;
var<private> tan_c: vec3<real>;
var<private> tan_collapses: u32;
var<private> tan_grazings: u32;
var<private> tan_in_window: bool;

// The Jacobian of the field by its entries that vary (Jacobian in src/model.rs).
struct Jacobian {
    dg: real,
    s2: real,
    j33: real,
}

fn jacobian_at(c: Coeffs, x: vec3<real>, s: real, dg: real) -> Jacobian {
    let r = slip(c, x.z);
    return Jacobian(dg, s * s, c.rl * (c.mu1 - real(3.0) * c.mu2 * r * r) - c.c34);
}

fn jacobian_apply(c: Coeffs, j: Jacobian, w: vec3<real>) -> vec3<real> {
    return vec3<real>(c.alpha * (w.y - w.z), -c.k1 * j.dg * w.x - c.c12 * w.y + c.c1 * w.z,
                      j.s2 * (c.k2 * j.dg * w.x + c.c3 * w.y + j.j33 * w.z));
}

// One vector over one piece: the RK4 step of the variational equation.
fn tangent_vector(c: Coeffs, j0: Jacobian, jm: Jacobian, j1: Jacobian, dt: real, v: vec3<real>) -> vec3<real> {
    let hh = dt * real(0.5);
    let k1 = jacobian_apply(c, j0, v);
    let k2 = jacobian_apply(c, jm, v + hh * k1);
    let k3 = jacobian_apply(c, jm, v + hh * k2);
    let k4 = jacobian_apply(c, j1, v + dt * k3);
    return v + dt / real(6.0) * (k1 + real(2.0) * (k2 + k3) + k4);
}

// segment: the basis along one piece of a step, through x0, xm (its middle) and x1.
fn tangent_piece(c: Coeffs, s: real, x0: vec3<real>, xm: vec3<real>, x1: vec3<real>, dt: real) {
    let dm = backlash_dg(xm.x);
    var d0 = dm;
    var d1 = dm;
    if (!DEADZONE) {
        d0 = backlash_dg(x0.x);
        d1 = backlash_dg(x1.x);
    }
    let j0 = jacobian_at(c, x0, s, d0);
    let jm = jacobian_at(c, xm, s, dm);
    let j1 = jacobian_at(c, x1, s, d1);
    tan_a = tangent_vector(c, j0, jm, j1, dt, tan_a);
    tan_b = tangent_vector(c, j0, jm, j1, dt, tan_b);
    tan_c = tangent_vector(c, j0, jm, j1, dt, tan_c);
}

// TangentSink::jump: the saltation matrix diag(1, 1, f_a3 / f_b3) of an arrival on Sigma.
fn tangent_jump(c: Coeffs, which: u32, x: vec3<real>, s: real, next: real) {
    if (which == EV_SIGMA) {
        let rate = load_rate(c, backlash_g(x.x), x.y, x.z);
        let before = rate + s * c.fs;
        let sticks = next == real(0.0);
        let after = select(rate + next * c.fs, real(0.0), sticks);
        let grazes = !sticks && abs(before) <= GRAZING * (real(1.0) + abs(rate) + c.fs);
        let ratio = select(after / before, real(1.0), grazes);
        let s33 = select(min(max(ratio, real(0.0)), real(1.0)), real(0.0), sticks);
        tan_a.z = tan_a.z * s33;
        tan_b.z = tan_b.z * s33;
        tan_c.z = tan_c.z * s33;
        if (tan_in_window) {
            tan_collapses += select(0u, 1u, sticks);
            tan_grazings += select(0u, 1u, grazes);
        }
    }
}

// Tangent::reorthonormalise: modified Gram-Schmidt, and each direction's growth kept.
fn reorthonormalise(t: ptr<function, Lane>, in_window: bool, reseed: bool) {
    var a = tan_a;
    var b = tan_b;
    var c = tan_c;
    let na = sqrt(dot(a, a));
    a = a / na;
    b = b - dot(a, b) * a;
    let nb = sqrt(dot(b, b));
    b = b / nb;
    let before = sqrt(dot(c, c));
    c = c - dot(a, c) * a;
    c = c - dot(b, c) * b;
    let nc = sqrt(dot(c, c));
    let collapsed = nc <= COLLAPSE * before;
    tan_a = a;
    tan_b = b;
    tan_c = select(select(vec3<real>(real(0.0)), cross(a, b), reseed), c / nc, !collapsed);
    if (in_window) {
        var g = (*t).growth * vec3<real>(na, nb, select(nc, COLLAPSE, collapsed));
        var o = (*t).octaves;
        for (var r = 0u; r < RESCALES; r = r + 1u) {
            let high = g > vec3<real>(OCTAVE_UP);
            let low = g < vec3<real>(OCTAVE_DOWN);
            g = select(select(g, g * OCTAVE_UP, low), g * OCTAVE_DOWN, high);
            o = o + select(select(vec3<real>(real(0.0)), vec3<real>(real(-1.0)), low), vec3<real>(real(1.0)), high);
        }
        (*t).growth = g;
        (*t).octaves = o;
    }
}


// ---- the 1-D diagram record (LaneSink in src/ensemble/record.rs) ----

// The thread's place, set by the kernel before each switched step.
var<private> rec_i: u32;
var<private> rec_step_in_period: real;
var<private> rec_steps_per_period: real;
var<private> rec_in_window: bool;
var<private> rec: Record;

fn record_arrival(u: real, x: vec3<real>, next: real) {
    if (rec_in_window) {
        let slot = rec.hit_count % SIGMA_HITS;
        set_record_hits(rec_i, 2u * slot, x.x);
        set_record_hits(rec_i, 2u * slot + 1u, x.y);
        rec.hit_count += 1u;
    }
    if (next == real(0.0)) {
        rec.open_entry = (rec_step_in_period + u) / rec_steps_per_period;
    }
}

fn record_stick_exit(u: real) {
    if (rec_in_window && rec.open_entry >= real(0.0)) {
        let slot = rec.stick_count % STICK_INTERVALS;
        set_record_sticks(rec_i, 2u * slot, rec.open_entry);
        set_record_sticks(rec_i, 2u * slot + 1u, (rec_step_in_period + u) / rec_steps_per_period);
        rec.stick_count += 1u;
    }
    rec.open_entry = real(-1.0);
}

struct StepOutcome {
    x: vec3<real>,
    s: real,
    stick_fraction: real,
    free: bool,
    arrivals: u32,
    stick_entries: u32,
    crossings: u32,
    cap_hit: bool,
}

// The switched step of scheme.rs, for a step whose plain RK4 step (y_in,
// dense_in) meets an event (`meets_event`; the kernel calls it for no
// other). Its loop checks each piece's end at the bottom of a turn rather
// than at the top, the same checks in the same order, so that a step with
// one event takes one turn: on SIMD software adapters every turn runs the
// whole body.
fn switched_step(c: Coeffs, phase: StepPhase, h: real, x_in: vec3<real>, s_in: real, y_in: vec3<real>,
                 dense_in: Dense, event_cap: u32) -> StepOutcome {
    let sigma = c.v / c.rl;
    var out = StepOutcome(y_in, s_in, real(0.0), false, 0u, 0u, 0u, false);
    var x = x_in;
    var s = s_in;
    var y = y_in;
    var dense = dense_in;
    var u = real(0.0);
    var ev = 0u;
    var holds = mode_holds(c, y, s);
    var kink = kink_crossed(x.x, y.x);
    loop {
        let rem = real(1.0) - u;
        // The first event on the dense output: the mode's, or a kink of the
        // dead zone that comes before it.
        var which = EV_SIGMA;
        var tau = real(1.0);
        if (!holds) {
            if (s == real(0.0)) {
                which = select(EV_K2, EV_K1, k_rates(c, y).x <= real(0.0));
            }
            var lo = real(0.0);
            let form = event_form(c, which, x);
            var glo = form_value(form, x);
            if (s != real(0.0) && s * glo >= real(0.0)) {
                // Starts on Sigma and ends back across it: find the departure first.
                var p = real(0.5);
                for (var j = 0u; j < DEPARTURE_PROBES; j = j + 1u) {
                    let gp = form_value(form, dense_state(dense, p));
                    if (s * gp < real(0.0)) {
                        lo = p;
                        glo = gp;
                        break;
                    }
                    p = p * real(0.5);
                }
            }
            tau = dense_root(form, dense, lo, glo, form_value(form, y));
        }
        if (kink != EV_NONE) {
            let kf = event_form(c, kink, x);
            let tk = dense_root(kf, dense, real(0.0), form_value(kf, x), form_value(kf, y));
            if (holds || tk < tau) {
                which = kink;
                tau = tk;
            }
        }
        var theta = tau * rem;
        var z = dense_state(dense, tau);
        if (kink != EV_NONE) {
            // Across a kink the dense output is only second order: a partial
            // RK4 step on the near side, then one Newton step along the field.
            z = rk4_partial(c, phase, h, x, s, u, theta).y;
            let fz = field(c, z, s, forcing_sin(phase, u + theta));
            let form = event_form(c, which, x);
            let dt = -form_value(form, z) / form_slope(form, z, fz);
            let moved = min(max(theta + dt / h, real(0.0)), rem);
            if (abs(moved) <= rem) {
                z = z + (moved - theta) * h * fz;
                theta = moved;
            }
        }
        if (LYAPUNOV) {
            // The piece up to the event.
            tangent_piece(c, s, x, dense_state(dense, theta / rem * real(0.5)), z, theta * h);
        }
        if (s == real(0.0)) {
            out.stick_fraction += theta;
        } else {
            out.free = true;
        }
        x = z;
        u += theta;
        let s_before = s;
        if (which == EV_KINK_HI || which == EV_KINK_LO) {
            // Land on the kink and go on in the same mode.
            x.x = select(real(-1.0), real(1.0), which == EV_KINK_HI);
        } else if (which == EV_SIGMA) {
            x.z = sigma;
            var k = k_rates(c, x);
            // Arriving from Omega1 the flow rises (K1 > 0), from Omega2 it falls
            // (K2 < 0); the other sign is a tangency or an unresolvable departure.
            if (s > real(0.0)) {
                k.x = max(k.x, EPS);
            } else {
                k.y = min(k.y, -EPS);
            }
            let next = sigma_rule(k);
            if (RECORD) {
                record_arrival(u, x, next);
            }
            out.arrivals += 1u;
            if (next == real(0.0)) {
                out.stick_entries += 1u;
            } else if (next != s) {
                out.crossings += 1u;
            }
            s = next;
        } else {
            x.z = sigma;
            if (RECORD) {
                record_stick_exit(u);
            }
            s = select(real(-1.0), real(1.0), which == EV_K1);
        }
        if (LYAPUNOV) {
            tangent_jump(c, which, x, s_before, s);
        }
        ev += 1u;
        if (real(1.0) - u <= real(4.0) * EPS) {
            break;
        }
        let rest = rk4_partial(c, phase, h, x, s, u, real(1.0) - u);
        y = rest.y;
        dense = rest.dense;
        holds = mode_holds(c, y, s);
        kink = kink_crossed(x.x, y.x);
        if ((holds && kink == EV_NONE) || ev >= event_cap) {
            out.cap_hit = ev >= event_cap && !(holds && kink == EV_NONE);
            if (s == real(0.0)) {
                out.stick_fraction += real(1.0) - u;
            } else {
                out.free = true;
            }
            if (LYAPUNOV) {
                tangent_piece(c, s, x, dense_state(dense, real(0.5)), y, dense.dt);
            }
            x = y;
            break;
        }
    }
    out.x = x;
    out.s = s;
    return out;
}

// `lane_step` of scheme.rs in three parts, so that the kernel can keep the
// switched step out of its loop of plain steps: the plain RK4 step, whether
// it ends in an event, and the outcome of a plain step that stands.
fn plain_step(c: Coeffs, forcing: vec3<real>, h: real, x: vec3<real>, s: real) -> Rk4 {
    return rk4(c, x, s, h, forcing.x, forcing.y, forcing.z);
}

fn meets_event(c: Coeffs, x: vec3<real>, s: real, plain: Rk4) -> bool {
    return !(mode_holds(c, plain.y, s) && kink_crossed(x.x, plain.y.x) == EV_NONE);
}

fn kept_step(c: Coeffs, h: real, x: vec3<real>, s: real, plain: Rk4) -> StepOutcome {
    if (LYAPUNOV) {
        tangent_piece(c, s, x, dense_state(plain.dense, real(0.5)), plain.y, h);
    }
    let stuck = s == real(0.0);
    return StepOutcome(plain.y, s, select(real(0.0), real(1.0), stuck), !stuck, 0u, 0u, 0u, false);
}

// ---- the tally (Tally in src/observe.rs, StepOutcome::tally) ----

fn tally_step(t: ptr<function, Lane>, out: StepOutcome) {
    if (out.stick_fraction == real(1.0)) {
        (*t).stick_steps += 1u;
    } else {
        (*t).stick_time += out.stick_fraction;
    }
    if (out.free) {
        (*t).ever_free = true;
    }
    (*t).arrivals += out.arrivals;
    (*t).stick_entries += out.stick_entries;
    (*t).crossings += out.crossings;
}

fn tally_extrema(t: ptr<function, Lane>, x: vec3<real>) {
    (*t).x1_min = min((*t).x1_min, x.x);
    (*t).x1_max = max((*t).x1_max, x.x);
    (*t).x2_min = min((*t).x2_min, x.y);
    (*t).x2_max = max((*t).x2_max, x.y);
    (*t).x3_min = min((*t).x3_min, x.z);
    (*t).x3_max = max((*t).x3_max, x.z);
}

// ---- the stroboscopic period detector (PeriodDetector in src/observe.rs) ----

fn strobe_close(a: vec3<real>, b: vec3<real>) -> bool {
    let tol = real(PERIOD_TOL);
    return all(abs(a - b) <= tol * (real(1.0) + abs(b)));
}

fn strobe_push(i: u32, t: ptr<function, Lane>, x: vec3<real>) {
    let count = (*t).strobe_count;
    for (var kk = 1u; kk <= min(PERIOD_MAX, count); kk = kk + 1u) {
        let slot = (count - kk) % PERIOD_MAX;
        let prev = vec3<real>(lane_strobe_ring(i, 3u * slot), lane_strobe_ring(i, 3u * slot + 1u),
                              lane_strobe_ring(i, 3u * slot + 2u));
        if (!strobe_close(x, prev)) {
            (*t).strobe_mismatch |= 1u << kk;
        }
    }
    let slot = count % PERIOD_MAX;
    set_lane_strobe_ring(i, 3u * slot, x.x);
    set_lane_strobe_ring(i, 3u * slot + 1u, x.y);
    set_lane_strobe_ring(i, 3u * slot + 2u, x.z);
    (*t).strobe_count = count + 1u;
}

// The end of a step: its outcome taken into the lane (a diverged instance
// parked on its own start, the tally in the window).
fn end_step(inst: Instance, lane: ptr<function, Lane>, out: StepOutcome, in_window: bool,
            x: ptr<function, vec3<real>>, s: ptr<function, real>) {
    let big = real(RUNAWAY);
    *x = out.x;
    *s = out.s;
    if (out.cap_hit) {
        (*lane).flags |= FLAG_EVENT_CAP;
    }
    if (!(abs((*x).x) < big && abs((*x).y) < big && abs((*x).z) < big)) {
        // Park a diverged instance on its own start at once, so that a
        // non-finite state never costs an event cascade in every step.
        (*lane).flags |= FLAG_DIVERGED;
        *x = inst.x0;
        *s = real(1.0);
        if (LYAPUNOV) {
            tan_a = vec3<real>(real(1.0), real(0.0), real(0.0));
            tan_b = vec3<real>(real(0.0), real(1.0), real(0.0));
            tan_c = vec3<real>(real(0.0), real(0.0), real(1.0));
            (*lane).growth = vec3<real>(real(1.0));
            (*lane).octaves = vec3<real>(real(0.0));
            tan_collapses = 0u;
            tan_grazings = 0u;
        }
    }
    if (in_window) {
        tally_step(lane, out);
        tally_extrema(lane, *x);
    }
}

// The end of a period (the kernel calls it only there): a stroboscopic
// sample, and with the spectrum the basis reorthonormalised.
fn end_period(i: u32, lane: ptr<function, Lane>, x: vec3<real>, s: real, np: u32) {
    if (np >= cfg.transient_periods && np < cfg.total_periods) {
        strobe_push(i, lane, x);
    }
    if (LYAPUNOV) {
        let starts = np == cfg.transient_periods;
        reorthonormalise(lane, np > cfg.transient_periods, starts && s != real(0.0));
        // A window that starts in stick starts with a rank-2 basis.
        tan_collapses += select(0u, 1u, starts && s == real(0.0));
    }
}

// ---- the kernel (the lane loop of src/ensemble/cpu.rs) ----

@compute @workgroup_size(64)
fn sweep(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= cfg.n_instances) {
        return;
    }
    let c = load_coeffs(i);
    let inst = load_instance(i);
    let h = inst.h;
    // The phase table (PhaseTable in scheme.rs, in rows laid out by
    // layout.rs): a step reads its row, one load of four values.
    let dphi = table[TABLE_DPHI].x;

    var lane = load_lane(i);
    var x = lane.x;
    var s = lane.s;
    if (LYAPUNOV) {
        tan_a = lane.tangent_a;
        tan_b = lane.tangent_b;
        tan_c = lane.tangent_c;
        tan_collapses = lane.collapses;
        tan_grazings = lane.grazings;
    }
    if (RECORD) {
        rec_i = i;
        rec_steps_per_period = real(cfg.steps_per_period);
        rec = load_record(i);
    }

    // Every lane takes the same steps, counted from the uniform config so
    // that the loop and the table's row are uniform, which GPUs can serve
    // with one load per subgroup (lavapipe still reads storage lane by
    // lane, one pass per load); the lane counts the steps it took, which
    // the host checks.
    var k = cfg.first_step;
    let k_end = min(k + cfg.steps_per_dispatch, cfg.total_steps);
    // The step within its period and the periods done, kept by counting:
    // an integer division per step costs a vector lane-by-lane loop on
    // SIMD software adapters.
    var kp = k % cfg.steps_per_period;
    var np = k / cfg.steps_per_period;
    loop {
        if (k >= k_end) {
            break;
        }
        // Plain steps up to the period's end, while no lane of the
        // subgroup meets an event. The switched step and the period's end
        // are out of this loop: software adapters run both sides of every
        // branch, and pay for them this way only in the steps where some
        // lane meets an event and once a period.
        let k_stop = min(k_end, k + cfg.steps_per_period - kp);
        var row: vec4<real>;
        var plain: Rk4;
        var in_window = false;
        var event = false;
        loop {
            if (k >= k_stop) {
                break;
            }
            row = table[TABLE_STEPS + kp];
            let forcing = vec3<real>(row.x, row.z, row.w);
            in_window = k >= cfg.transient_steps;
            if (RECORD) {
                rec_step_in_period = real(kp);
                rec_in_window = in_window;
            }
            tan_in_window = in_window;
            plain = plain_step(c, forcing, h, x, s);
            event = meets_event(c, x, s, plain);
            if (any_lane(event)) {
                break;
            }
            end_step(inst, &lane, kept_step(c, h, x, s, plain), in_window, &x, &s);
            k = k + 1u;
            kp = kp + 1u;
        }
        if (k < k_stop) {
            // The step where some lane of the subgroup meets an event.
            var out: StepOutcome;
            if (event) {
                let phase = StepPhase(row.x, row.y, dphi);
                out = switched_step(c, phase, h, x, s, plain.y, plain.dense, cfg.event_cap);
            } else {
                out = kept_step(c, h, x, s, plain);
            }
            end_step(inst, &lane, out, in_window, &x, &s);
            k = k + 1u;
            kp = kp + 1u;
        }
        if (kp == cfg.steps_per_period) {
            kp = 0u;
            np = np + 1u;
            end_period(i, &lane, x, s, np);
        }
    }

    lane.x = x;
    lane.s = s;
    lane.step += k - cfg.first_step;
    if (LYAPUNOV) {
        lane.tangent_a = tan_a;
        lane.tangent_b = tan_b;
        lane.tangent_c = tan_c;
        lane.collapses = tan_collapses;
        lane.grazings = tan_grazings;
    }
    store_lane(i, lane);
    if (RECORD) {
        store_record(i, rec);
    }
}
