// The sweep kernel: one thread per parameter instance runs the fixed-step
// switched scheme for `cfg.steps_per_dispatch` steps, keeping its state in
// storage between dispatches. This is the WGSL port of
// src/ensemble/scheme.rs (the algorithm) and of the lane loop in
// src/ensemble/cpu.rs (the tallies); keep the three in sync, name for name.
// The prelude with `real`, DEADZONE and the layout constants is generated
// by src/ensemble/layout.rs.

// Keep in sync with `Config` in src/ensemble/layout.rs.
struct Config {
    n_instances: u32,
    steps_per_period: u32,
    total_steps: u32,
    transient_steps: u32,
    transient_periods: u32,
    total_periods: u32,
    steps_per_dispatch: u32,
    event_cap: u32,
}

@group(0) @binding(0) var<uniform> cfg: Config;
@group(0) @binding(1) var<storage, read> params: array<real>;
@group(0) @binding(2) var<storage, read_write> state: array<real>;
@group(0) @binding(3) var<storage, read_write> counters: array<u32>;
@group(0) @binding(4) var<storage, read> table: array<real>;
// Only written when RECORD; a one-word placeholder is bound otherwise.
@group(0) @binding(5) var<storage, read_write> record: array<real>;

// ---- the model (src/model.rs) ----

struct Coeffs {
    alpha: real,
    k1: real,
    k2: real,
    c1: real,
    c12: real,
    c3: real,
    c34: real,
    mu1: real,
    mu2: real,
    rl: real,
    v: real,
    f0: real,
    f1: real,
    fs: real,
}

fn load_coeffs(i: u32) -> Coeffs {
    let b = i * PARAM_STRIDE;
    return Coeffs(params[b], params[b + 1u], params[b + 2u], params[b + 3u], params[b + 4u],
                  params[b + 5u], params[b + 6u], params[b + 7u], params[b + 8u], params[b + 9u],
                  params[b + 10u], params[b + 11u], params[b + 12u], params[b + 13u]);
}

fn backlash_g(x1: real) -> real {
    if (DEADZONE) {
        return max(x1 - real(1.0), real(0.0)) + min(x1 + real(1.0), real(0.0));
    }
    return (real(0.1538) * x1 * x1 - real(0.0566)) * x1;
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
    let h = load_rate(c, backlash_g(x.x), x.y, x.z);
    return vec2<real>(h + c.fs, h - c.fs);
}

fn field(c: Coeffs, x: vec3<real>, s: real, forcing_sin: real) -> vec3<real> {
    let gx = backlash_g(x.x);
    let dx1 = c.alpha * (x.y - x.z);
    let dx2 = -c.k1 * gx - c.c12 * x.y + c.c1 * x.z + c.f0 + c.f1 * forcing_sin;
    let dx3 = s * s * load_rate(c, gx, x.y, x.z) + s * c.fs;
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

struct StepPhase {
    sin_k: real,
    cos_k: real,
    dphi: real,
}

fn forcing_sin(phase: StepPhase, u: real) -> real {
    let sc = sin_cos_small(u * phase.dphi);
    return phase.sin_k * sc.y + phase.cos_k * sc.x;
}

fn rk4(c: Coeffs, x: vec3<real>, s: real, h: real, f0: real, f1: real, f2: real) -> vec3<real> {
    let hh = h * real(0.5);
    let k1 = field(c, x, s, f0);
    let k2 = field(c, x + hh * k1, s, f1);
    let k3 = field(c, x + hh * k2, s, f1);
    let k4 = field(c, x + h * k3, s, f2);
    let h6 = h / real(6.0);
    return x + h6 * (k1 + real(2.0) * (k2 + k3) + k4);
}

fn rk4_partial(c: Coeffs, phase: StepPhase, h: real, x: vec3<real>, s: real, u: real, du: real) -> vec3<real> {
    return rk4(c, x, s, du * h, forcing_sin(phase, u), forcing_sin(phase, u + du * real(0.5)),
               forcing_sin(phase, u + du));
}

fn mode_holds(c: Coeffs, y: vec3<real>, s: real) -> bool {
    let k = k_rates(c, y);
    let off_sigma = s * slip(c, y.z) <= real(0.0);
    let sliding = k.x > real(0.0) && k.y < real(0.0);
    return select(off_sigma, sliding, s == real(0.0));
}

const EV_SIGMA: u32 = 0u;
const EV_K1: u32 = 1u;
const EV_K2: u32 = 2u;
const EV_KINK_HI: u32 = 3u;
const EV_KINK_LO: u32 = 4u;
const EV_NONE: u32 = 5u;

fn event_value(c: Coeffs, x: vec3<real>, which: u32) -> real {
    if (which == EV_SIGMA) {
        return slip(c, x.z);
    }
    if (which == EV_KINK_HI) {
        return x.x - real(1.0);
    }
    if (which == EV_KINK_LO) {
        return x.x + real(1.0);
    }
    let k = k_rates(c, x);
    return select(k.y, k.x, which == EV_K1);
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

struct Located {
    theta: real,
    z: vec3<real>,
}

fn locate_event(c: Coeffs, phase: StepPhase, h: real, x: vec3<real>, s: real, u: real, lo0: real,
                glo0: real, du_rem: real, g1: real, which: u32) -> Located {
    let tol = real(16.0) * EPS * (real(1.0) + abs(c.v) + c.fs);
    var lo = lo0;
    var hi = du_rem;
    var glo = glo0;
    var ghi = g1;
    var theta = du_rem;
    var z = x;
    var last_side = 0;
    for (var it = 0u; it < LOCATE_ITERATIONS; it = it + 1u) {
        let d = ghi - glo;
        if (d != real(0.0)) {
            theta = lo - glo * (hi - lo) / d;
        } else {
            theta = real(0.5) * (lo + hi);
        }
        if (!(theta >= lo && theta <= hi)) {
            theta = real(0.5) * (lo + hi);
        }
        z = rk4_partial(c, phase, h, x, s, u, theta);
        let gz = event_value(c, z, which);
        if (abs(gz) <= tol || hi - lo <= real(4.0) * EPS * du_rem) {
            break;
        }
        if ((gz < real(0.0)) == (glo < real(0.0))) {
            lo = theta;
            glo = gz;
            if (last_side == 1) {
                ghi = ghi * real(0.5);
            }
            last_side = 1;
        } else {
            hi = theta;
            ghi = gz;
            if (last_side == -1) {
                glo = glo * real(0.5);
            }
            last_side = -1;
        }
    }
    return Located(theta, z);
}

// ---- the 1-D diagram record (src/ensemble/record.rs) ----

// The thread's place, set by the kernel before each switched step.
var<private> rec_i: u32;
var<private> rec_n: u32;
var<private> rec_step_in_period: real;
var<private> rec_steps_per_period: real;
var<private> rec_in_window: bool;
var<private> hit_count: u32;
var<private> stick_count: u32;
var<private> open_entry: real;

fn record_arrival(u: real, x: vec3<real>, next: real) {
    if (rec_in_window) {
        let slot = hit_count % SIGMA_HITS;
        record[(R_HITS + 2u * slot) * rec_n + rec_i] = x.x;
        record[(R_HITS + 2u * slot + 1u) * rec_n + rec_i] = x.y;
        hit_count += 1u;
    }
    if (next == real(0.0)) {
        open_entry = (rec_step_in_period + u) / rec_steps_per_period;
    }
}

fn record_stick_exit(u: real) {
    if (rec_in_window && open_entry >= real(0.0)) {
        let slot = stick_count % STICK_INTERVALS;
        record[(R_STICKS + 2u * slot) * rec_n + rec_i] = open_entry;
        record[(R_STICKS + 2u * slot + 1u) * rec_n + rec_i] = (rec_step_in_period + u) / rec_steps_per_period;
        stick_count += 1u;
    }
    open_entry = real(-1.0);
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

fn switched_step(c: Coeffs, phase: StepPhase, h: real, x_in: vec3<real>, s_in: real, y_in: vec3<real>,
                 event_cap: u32) -> StepOutcome {
    let sigma = c.v / c.rl;
    var out = StepOutcome(y_in, s_in, real(0.0), false, 0u, 0u, 0u, false);
    var x = x_in;
    var s = s_in;
    var y = y_in;
    var u = real(0.0);
    var ev = 0u;
    loop {
        let rem = real(1.0) - u;
        let holds = mode_holds(c, y, s);
        let kink = kink_crossed(x.x, y.x);
        if ((holds && kink == EV_NONE) || ev >= event_cap) {
            out.cap_hit = ev >= event_cap && !(holds && kink == EV_NONE);
            if (s == real(0.0)) {
                out.stick_fraction += rem;
            } else {
                out.free = true;
            }
            x = y;
            break;
        }
        // The mode's event is searched up to the end of the sub-step, or up to
        // a kink of the dead zone that comes first.
        var y_end = y;
        var rem_end = rem;
        if (kink != EV_NONE) {
            let lk = locate_event(c, phase, h, x, s, u, real(0.0), event_value(c, x, kink), rem,
                                  event_value(c, y, kink), kink);
            if (mode_holds(c, lk.z, s)) {
                // The kink comes first: land on it and go on in the same mode.
                if (s == real(0.0)) {
                    out.stick_fraction += lk.theta;
                } else {
                    out.free = true;
                }
                x = lk.z;
                x.x = select(real(-1.0), real(1.0), kink == EV_KINK_HI);
                u += lk.theta;
                ev += 1u;
                if (real(1.0) - u <= real(4.0) * EPS) {
                    break;
                }
                y = rk4_partial(c, phase, h, x, s, u, real(1.0) - u);
                continue;
            }
            y_end = lk.z;
            rem_end = lk.theta;
        }
        var which = EV_SIGMA;
        if (s == real(0.0)) {
            which = select(EV_K2, EV_K1, k_rates(c, y_end).x <= real(0.0));
        }
        var lo = real(0.0);
        var glo = event_value(c, x, which);
        let g1 = event_value(c, y_end, which);
        if (s != real(0.0) && s * glo >= real(0.0)) {
            // Starts on Sigma and ends back across it: find the departure first.
            var p = rem_end * real(0.5);
            for (var j = 0u; j < DEPARTURE_PROBES; j = j + 1u) {
                let gp = slip(c, rk4_partial(c, phase, h, x, s, u, p).z);
                if (s * gp < real(0.0)) {
                    lo = p;
                    glo = gp;
                    break;
                }
                p = p * real(0.5);
            }
        }
        let located = locate_event(c, phase, h, x, s, u, lo, glo, rem_end, g1, which);
        let theta = located.theta;
        if (s == real(0.0)) {
            out.stick_fraction += theta;
        } else {
            out.free = true;
        }
        x = located.z;
        u += theta;
        x.z = sigma;
        if (s != real(0.0)) {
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
            if (RECORD) {
                record_stick_exit(u);
            }
            s = select(real(-1.0), real(1.0), which == EV_K1);
        }
        ev += 1u;
        if (real(1.0) - u <= real(4.0) * EPS) {
            break;
        }
        y = rk4_partial(c, phase, h, x, s, u, real(1.0) - u);
    }
    out.x = x;
    out.s = s;
    return out;
}

// ---- the stroboscopic period detector (src/observe.rs) ----

fn strobe_close(a: vec3<real>, b: vec3<real>) -> bool {
    let tol = real(PERIOD_TOL);
    return all(abs(a - b) <= tol * (real(1.0) + abs(b)));
}

fn ring_index(n: u32, i: u32, slot: u32, d: u32) -> u32 {
    return (F_RING + 3u * slot + d) * n + i;
}

// ---- the kernel (the lane loop of src/ensemble/cpu.rs) ----

@compute @workgroup_size(64)
fn sweep(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    let n = cfg.n_instances;
    if (i >= n) {
        return;
    }
    let c = load_coeffs(i);
    let h = params[i * PARAM_STRIDE + 14u];
    let dphi = table[0];
    let x0 = vec3<real>(table[1], table[2], table[3]);
    let big = real(RUNAWAY);
    let np_sin = TABLE_SIN;
    let np_cos = TABLE_SIN + cfg.steps_per_period;

    var x = vec3<real>(state[F_X1 * n + i], state[F_X2 * n + i], state[F_X3 * n + i]);
    var s = state[F_S * n + i];
    var stick_frac = state[F_STICK_FRAC * n + i];
    var x1_min = state[F_X1_MIN * n + i];
    var x1_max = state[F_X1_MAX * n + i];
    var x3_min = state[F_X3_MIN * n + i];
    var x3_max = state[F_X3_MAX * n + i];
    var k = counters[C_STEP * n + i];
    var stick_steps = counters[C_STICK_STEPS * n + i];
    var ever_free = counters[C_EVER_FREE * n + i];
    var arrivals = counters[C_ARRIVALS * n + i];
    var stick_entries = counters[C_STICK_ENTRIES * n + i];
    var crossings = counters[C_CROSSINGS * n + i];
    var flags = counters[C_FLAGS * n + i];
    var strobe_count = counters[C_STROBE_COUNT * n + i];
    var strobe_mismatch = counters[C_STROBE_MISMATCH * n + i];

    if (RECORD) {
        rec_i = i;
        rec_n = n;
        rec_steps_per_period = real(cfg.steps_per_period);
        hit_count = counters[C_HIT_COUNT * n + i];
        stick_count = counters[C_STICK_COUNT * n + i];
        open_entry = record[R_OPEN_ENTRY * n + i];
    }

    let k_end = min(k + cfg.steps_per_dispatch, cfg.total_steps);
    for (; k < k_end; k = k + 1u) {
        let kp = k % cfg.steps_per_period;
        let phase = StepPhase(table[np_sin + kp], table[np_cos + kp], dphi);
        let y = rk4(c, x, s, h, forcing_sin(phase, real(0.0)), forcing_sin(phase, real(0.5)),
                    forcing_sin(phase, real(1.0)));
        let in_window = k >= cfg.transient_steps;
        if (mode_holds(c, y, s) && kink_crossed(x.x, y.x) == EV_NONE) {
            x = y;
            if (in_window) {
                if (s == real(0.0)) {
                    stick_steps += 1u;
                } else {
                    ever_free = 1u;
                }
            }
        } else {
            if (RECORD) {
                rec_step_in_period = real(kp);
                rec_in_window = in_window;
            }
            let out = switched_step(c, phase, h, x, s, y, cfg.event_cap);
            x = out.x;
            s = out.s;
            if (out.cap_hit) {
                flags |= FLAG_EVENT_CAP;
            }
            if (in_window) {
                if (out.stick_fraction == real(1.0)) {
                    stick_steps += 1u;
                } else {
                    stick_frac += out.stick_fraction;
                }
                if (out.free) {
                    ever_free = 1u;
                }
                arrivals += out.arrivals;
                stick_entries += out.stick_entries;
                crossings += out.crossings;
            }
        }
        if (in_window) {
            x1_min = min(x1_min, x.x);
            x1_max = max(x1_max, x.x);
            x3_min = min(x3_min, x.z);
            x3_max = max(x3_max, x.z);
        }
        if (kp + 1u == cfg.steps_per_period) {
            let np = (k + 1u) / cfg.steps_per_period;
            let xl = x;
            if (!(abs(xl.x) < big && abs(xl.y) < big && abs(xl.z) < big)) {
                // Park a diverged instance on a finite state so it stays cheap.
                flags |= FLAG_DIVERGED;
                x = x0;
                s = real(1.0);
            }
            if (np >= cfg.transient_periods && np < cfg.total_periods) {
                for (var kk = 1u; kk <= min(PERIOD_MAX, strobe_count); kk = kk + 1u) {
                    let slot = (strobe_count - kk) % PERIOD_MAX;
                    let prev = vec3<real>(state[ring_index(n, i, slot, 0u)], state[ring_index(n, i, slot, 1u)],
                                          state[ring_index(n, i, slot, 2u)]);
                    if (!strobe_close(xl, prev)) {
                        strobe_mismatch |= 1u << kk;
                    }
                }
                let slot = strobe_count % PERIOD_MAX;
                state[ring_index(n, i, slot, 0u)] = xl.x;
                state[ring_index(n, i, slot, 1u)] = xl.y;
                state[ring_index(n, i, slot, 2u)] = xl.z;
                strobe_count += 1u;
            }
        }
    }

    state[F_X1 * n + i] = x.x;
    state[F_X2 * n + i] = x.y;
    state[F_X3 * n + i] = x.z;
    state[F_S * n + i] = s;
    state[F_STICK_FRAC * n + i] = stick_frac;
    state[F_X1_MIN * n + i] = x1_min;
    state[F_X1_MAX * n + i] = x1_max;
    state[F_X3_MIN * n + i] = x3_min;
    state[F_X3_MAX * n + i] = x3_max;
    counters[C_STEP * n + i] = k;
    counters[C_STICK_STEPS * n + i] = stick_steps;
    counters[C_EVER_FREE * n + i] = ever_free;
    counters[C_ARRIVALS * n + i] = arrivals;
    counters[C_STICK_ENTRIES * n + i] = stick_entries;
    counters[C_CROSSINGS * n + i] = crossings;
    counters[C_FLAGS * n + i] = flags;
    counters[C_STROBE_COUNT * n + i] = strobe_count;
    counters[C_STROBE_MISMATCH * n + i] = strobe_mismatch;
    if (RECORD) {
        counters[C_HIT_COUNT * n + i] = hit_count;
        counters[C_STICK_COUNT * n + i] = stick_count;
        record[R_OPEN_ENTRY * n + i] = open_entry;
    }
}
