//! The Filippov rules as the reference integrator applies them, each a
//! function of its own with a test against an exact expectation: the
//! events each mode watches, the decision at a located event (eqs. 15, 16,
//! 19 and 20), the saltation of the tangent basis at it, the step limits
//! after it, and the tangent basis at a stroboscopic time.

use super::{taylor::ModelEvent, Direction, EventKind, EventSpec, ReferenceError, Vector};
use crate::core::model::{self, Backlash, Coeffs, Mode, Params};
use crate::core::observe::Horizon;
use crate::core::spectrum::{sigma_saltation_dyn, Tangent};

/// |K| below this (relative to the friction scale) counts as a tangency:
/// an excursion off Sigma that such a rate would start is shorter than
/// about 1e-7 time units and shallower than x3 can resolve in f64.
pub(crate) const TANGENCY: f64 = 1e-5;
/// The step after a stick exit is at most h_max / this.
pub(crate) const STICK_EXIT_STEPS: f64 = 8.0;
/// More than this many events within one instant is a cascade.
const CASCADE: u32 = 64;

/// Counts the events within one instant (1e-12 relative), to stop a
/// cascade: rules that send the state back and forth without time passing.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Cascade {
    t: f64,
    count: u32,
}

impl Default for Cascade {
    fn default() -> Self {
        Self {
            t: f64::NEG_INFINITY,
            count: 0,
        }
    }
}

impl Cascade {
    /// Notes an event at `t`; an error once more than [`CASCADE`] follow
    /// the first at the same instant.
    pub(crate) fn note(&mut self, t: f64) -> Result<(), ReferenceError> {
        if t - self.t <= 1e-12 * t.abs().max(1.0) {
            self.count += 1;
            if self.count > CASCADE {
                let count = self.count;
                return Err(ReferenceError::EventCascade { t, count });
            }
        } else {
            *self = Self { t, count: 0 };
        }
        Ok(())
    }
}

/// The model's event functions on a state of N components: the slip
/// R_l x3 − v (Sigma), K1 and K2 (a stick's ends), and x1 ∓ 1 (the dead
/// zone's kinks).
pub(crate) struct Surfaces<'a, const N: usize> {
    pub slip: &'a dyn Fn(f64, &Vector<N>) -> f64,
    pub k1: &'a dyn Fn(f64, &Vector<N>) -> f64,
    pub k2: &'a dyn Fn(f64, &Vector<N>) -> f64,
    pub kink_hi: &'a dyn Fn(f64, &Vector<N>) -> f64,
    pub kink_lo: &'a dyn Fn(f64, &Vector<N>) -> f64,
}

/// The events a run in `mode` watches, in the order their indices count:
/// Sigma as the slip rises from Omega1 or falls from Omega2; in stick K1
/// falling (exit into Omega1) and K2 rising (into Omega2); with the dead
/// zone, its two kinks in every mode.
pub(crate) fn watched<'a, const N: usize>(
    mode: Mode,
    backlash: Backlash,
    s: &Surfaces<'a, N>,
) -> Vec<EventSpec<'a, N>> {
    let spec = |g, direction, model| EventSpec {
        g,
        direction,
        model: Some(model),
    };
    let mut specs = match mode {
        Mode::Omega1 => vec![spec(s.slip, Direction::Rising, ModelEvent::Slip)],
        Mode::Omega2 => vec![spec(s.slip, Direction::Falling, ModelEvent::Slip)],
        Mode::Stick => vec![
            spec(s.k1, Direction::Falling, ModelEvent::K1),
            spec(s.k2, Direction::Rising, ModelEvent::K2),
        ],
    };
    if backlash == Backlash::Deadzone {
        specs.push(spec(s.kink_hi, Direction::Either, ModelEvent::KinkHi));
        specs.push(spec(s.kink_lo, Direction::Either, ModelEvent::KinkLo));
    }
    specs
}

/// What the rules make of a located event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Decision {
    pub kind: EventKind,
    /// The mode after the event.
    pub mode: Mode,
    /// The state after it: on a kink x1 is exactly ±1, on Sigma x3 is
    /// exactly v/R_l.
    pub x: [f64; 3],
    /// On a kink, g' of the side the flow moves into.
    pub kink_slope: Option<f64>,
}

/// The rules at event `index` of [`watched`]`(mode)`, reached at state `x`
/// with the forcing at sin(ω t) = `forcing`: a kink keeps the mode; a
/// stick ends into Omega1 (K1 reached 0) or Omega2 (K2 did); an arrival
/// on Sigma sticks, crosses or grazes as the sign rule says, with
/// tangencies (|K| < `tangency`) decided by dK/dt.
pub(crate) fn decide(
    p: &Params,
    backlash: Backlash,
    mode: Mode,
    index: usize,
    mut x: [f64; 3],
    forcing: f64,
    tangency: f64,
) -> Decision {
    if index >= 2 || (index == 1 && mode != Mode::Stick) {
        // The dead zone's kinks: land on them exactly, keep the mode.
        x[0] = if x[0] > 0.0 { 1.0 } else { -1.0 };
        let outward = model::moves_outward(p.alpha, x);
        return Decision {
            kind: EventKind::Kink,
            mode,
            x,
            kink_slope: Some(if outward { 1.0 } else { 0.0 }),
        };
    }
    x[2] = p.sigma_speed();
    if mode == Mode::Stick {
        let mode = if index == 0 {
            Mode::Omega1
        } else {
            Mode::Omega2
        };
        return Decision {
            kind: EventKind::StickExit,
            mode,
            x,
            kink_slope: None,
        };
    }
    let to = model::sigma_rule_tangent(p, backlash, x, forcing, tangency);
    let kind = match to {
        Mode::Stick => EventKind::StickEntry,
        m if m == mode => EventKind::Graze,
        _ => EventKind::Cross,
    };
    Decision {
        kind,
        mode: to,
        x,
        kink_slope: None,
    }
}

/// The saltation of the tangent basis (the components after the state's
/// three) at a crossing or a stick entry from mode `from` to `to`: each
/// vector's δx3 is scaled by f_to,3 / f_from,3 (0 at a stick entry).
/// Returns whether the crossing was guarded as grazing.
pub(crate) fn saltation<const N: usize>(
    c: &Coeffs<f64>,
    backlash: Backlash,
    v: &mut Vector<N>,
    from: Mode,
    to: Mode,
) -> bool {
    let x = [v[0], v[1], v[2]];
    let (s33, grazes) =
        sigma_saltation_dyn(c, backlash, x, from.friction_sign(), to.friction_sign());
    for j in 0..3 {
        v[5 + 3 * j] *= s33;
    }
    grazes
}

/// The longest next step after event `d` (`None`: no limit). Leaving
/// Sigma with a rate (`k`, K1 into Omega1 or K2 into Omega2) that is
/// already turning back, the excursion lasts about |K / K'|, so the next
/// step is half of that, for its samples to see the return; and a stick
/// ends where its K is zero, and the free phase can close again within a
/// small part of a long step (where stick-slip turns into permanent
/// stick), so the step after an exit is at most h_max / [`STICK_EXIT_STEPS`].
pub(crate) fn step_limit(
    p: &Params,
    backlash: Backlash,
    d: &Decision,
    (k1, k2): (f64, f64),
    forcing: f64,
    tangency: f64,
    h_max: f64,
) -> Option<f64> {
    if d.kind == EventKind::Kink || d.mode == Mode::Stick {
        return None;
    }
    let mut limit: Option<f64> = None;
    let mut cap = |h: f64| limit = Some(limit.map_or(h, |l| l.min(h)));
    let k = if d.mode == Mode::Omega1 { k1 } else { k2 };
    let dk = model::k_rate_derivative(p, backlash, d.x, forcing, d.mode);
    if k.abs() > tangency && k * dk < 0.0 {
        cap(0.5 * (k / dk).abs());
    }
    if d.kind == EventKind::StickExit {
        cap(h_max / STICK_EXIT_STEPS);
    }
    limit
}

/// The tangent basis (the components of `v` after the state's three) at
/// stroboscopic time n T, n ≥ 1: re-orthonormalised, its growth kept only
/// in the window (n T after the transient, up to its end), the third
/// vector set to Sigma's normal at a window that starts free, and zero
/// after the window's last period: nothing is measured past it, and a
/// basis left to grow or shrink for thousands of periods would overflow,
/// or underflow into subnormals that cost every step dearly, while a zero
/// basis stays zero (J 0 = 0) and leaves the steps to the state.
pub(crate) fn tangent_at_strobe<const N: usize>(
    tangent: &mut Tangent<f64>,
    v: &mut Vector<N>,
    n: u32,
    horizon: Horizon,
    stuck: bool,
) {
    let starts = n == horizon.transient_periods;
    tangent.basis = std::array::from_fn(|j| std::array::from_fn(|i| v[3 + 3 * j + i]));
    let in_window = n > horizon.transient_periods;
    tangent.reorthonormalise(in_window, starts && !stuck);
    tangent.collapses += (starts && stuck) as u32;
    let ended = n == horizon.total_periods();
    for (j, b) in tangent.basis.iter().enumerate() {
        for i in 0..3 {
            v[3 + 3 * j + i] = if ended { 0.0 } else { b[i] };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn surfaces_test(mode: Mode, backlash: Backlash) -> Vec<(Direction, Option<ModelEvent>)> {
        let (a, b, c, d, e) = (
            |_: f64, _: &Vector<3>| 0.0,
            |_: f64, _: &Vector<3>| 1.0,
            |_: f64, _: &Vector<3>| 2.0,
            |_: f64, _: &Vector<3>| 3.0,
            |_: f64, _: &Vector<3>| 4.0,
        );
        let s = Surfaces {
            slip: &a,
            k1: &b,
            k2: &c,
            kink_hi: &d,
            kink_lo: &e,
        };
        watched(mode, backlash, &s)
            .into_iter()
            .map(|e| (e.direction, e.model))
            .collect()
    }

    #[test]
    fn each_mode_watches_its_own_events() {
        use Direction::*;
        use ModelEvent::*;
        assert_eq!(
            surfaces_test(Mode::Omega1, Backlash::Cubic),
            [(Rising, Some(Slip))]
        );
        assert_eq!(
            surfaces_test(Mode::Omega2, Backlash::Cubic),
            [(Falling, Some(Slip))]
        );
        assert_eq!(
            surfaces_test(Mode::Stick, Backlash::Cubic),
            [(Falling, Some(K1)), (Rising, Some(K2))]
        );
        assert_eq!(
            surfaces_test(Mode::Omega1, Backlash::Deadzone),
            [
                (Rising, Some(Slip)),
                (Either, Some(KinkHi)),
                (Either, Some(KinkLo))
            ]
        );
        assert_eq!(
            surfaces_test(Mode::Stick, Backlash::Deadzone),
            [
                (Falling, Some(K1)),
                (Rising, Some(K2)),
                (Either, Some(KinkHi)),
                (Either, Some(KinkLo))
            ]
        );
    }

    /// The linear ramp: on Sigma K1 = x2 + fs and K2 = x2 − fs (fs = 1),
    /// so x2 alone decides the rule.
    fn ramp() -> Params {
        Params::linear_ramp()
    }

    #[test]
    fn the_sign_rule_decides_each_arrival_on_sigma() {
        let p = ramp();
        let at =
            |x2: f64, from: Mode| decide(&p, Backlash::Cubic, from, 0, [0.3, x2, 9.9], 0.0, 1e-9);
        // K1 = 0.5 > 0 > K2 = -1.5: stick (eq. 16), x3 put on Sigma exactly.
        let d = at(-0.5, Mode::Omega1);
        assert_eq!(
            (d.kind, d.mode, d.x),
            (EventKind::StickEntry, Mode::Stick, [0.3, -0.5, 10.0])
        );
        // Both positive: across into Omega2 (eq. 15).
        assert_eq!(at(2.0, Mode::Omega1).kind, EventKind::Cross);
        assert_eq!(at(2.0, Mode::Omega1).mode, Mode::Omega2);
        // Both negative, arriving from Omega2: across into Omega1.
        assert_eq!(at(-2.0, Mode::Omega2).mode, Mode::Omega1);
        // Both negative, arriving from Omega1 (a touch of Sigma): a graze.
        assert_eq!(at(-2.0, Mode::Omega1).kind, EventKind::Graze);
        assert_eq!(at(-2.0, Mode::Omega1).mode, Mode::Omega1);
    }

    #[test]
    fn a_stick_ends_on_the_side_whose_rate_reached_zero_and_kinks_keep_the_mode() {
        let p = ramp();
        let exit = |index| {
            decide(
                &p,
                Backlash::Cubic,
                Mode::Stick,
                index,
                [0.3, -1.0, 10.0],
                0.0,
                1e-9,
            )
        };
        assert_eq!(
            (exit(0).kind, exit(0).mode),
            (EventKind::StickExit, Mode::Omega1)
        );
        assert_eq!(
            (exit(1).kind, exit(1).mode),
            (EventKind::StickExit, Mode::Omega2)
        );
        // Index 1 outside stick, and 2 in stick, are the dead zone's kinks:
        // x1 lands on +1 or -1 exactly, and g' is the side's the flow enters.
        let p = Params::default();
        let kink = decide(
            &p,
            Backlash::Deadzone,
            Mode::Omega1,
            1,
            [0.999_999, 9.0, 8.0],
            0.0,
            1e-9,
        );
        assert_eq!(
            (kink.kind, kink.mode, kink.x[0]),
            (EventKind::Kink, Mode::Omega1, 1.0)
        );
        // x1' = alpha (x2 - x3) = 10 > 0 at x1 = +1: outward, slope 1.
        assert_eq!(kink.kink_slope, Some(1.0));
        // At x1 = -1 with x1' = alpha (x2 - x3) = 20 > 0: inward, slope 0.
        let inward = decide(
            &p,
            Backlash::Deadzone,
            Mode::Stick,
            2,
            [-1.000_001, 10.0, 8.0],
            0.0,
            1e-9,
        );
        assert_eq!((inward.x[0], inward.kink_slope), (-1.0, Some(0.0)));
    }

    #[test]
    fn saltation_removes_the_normal_direction_at_a_stick_entry_and_scales_it_at_a_crossing() {
        let p = Params::default();
        let c = p.coeffs::<f64>();
        let mut v = Vector::<12>::from_fn(|i, _| 1.0 + i as f64);
        let x = [0.5, 9.5, p.sigma_speed()];
        for i in 0..3 {
            v[i] = x[i];
        }
        let before = v;
        saltation(&c, Backlash::Cubic, &mut v, Mode::Omega1, Mode::Stick);
        for j in 0..3 {
            assert_eq!(v[5 + 3 * j], 0.0);
            assert_eq!(
                (v[3 + 3 * j], v[4 + 3 * j]),
                (before[3 + 3 * j], before[4 + 3 * j])
            );
        }
        // Here both rates are negative (K2 < K1 < 0): a crossing from
        // Omega2 into Omega1 scales δx3 by f_to,3 / f_from,3 = K1 / K2.
        let (k1, k2) = model::k_rates_dyn(&c, Backlash::Cubic, x);
        assert!(k2 < k1 && k1 < 0.0, "{k1} {k2}");
        let mut v = before;
        assert!(!saltation(
            &c,
            Backlash::Cubic,
            &mut v,
            Mode::Omega2,
            Mode::Omega1
        ));
        for j in 0..3 {
            let want = before[5 + 3 * j] * k1 / k2;
            assert!((v[5 + 3 * j] - want).abs() <= 1e-15 * want.abs());
        }
    }

    #[test]
    fn the_step_after_leaving_sigma_is_short_enough_to_see_the_return() {
        let p = ramp();
        let leave = |kind, mode| Decision {
            kind,
            mode,
            x: [0.3, 1.0, 10.0],
            kink_slope: None,
        };
        let h_max = 0.04;
        // A stick exit: at most h_max / 8.
        let exit = leave(EventKind::StickExit, Mode::Omega2);
        assert_eq!(
            step_limit(&p, Backlash::Cubic, &exit, (2.0, 0.0), 0.0, 1e-9, h_max),
            Some(h_max / STICK_EXIT_STEPS)
        );
        // Into stick or across a kink: no limit.
        let stick = leave(EventKind::StickEntry, Mode::Stick);
        assert_eq!(
            step_limit(&p, Backlash::Cubic, &stick, (1.0, -1.0), 0.0, 1e-9, h_max),
            None
        );
        let kink = leave(EventKind::Kink, Mode::Omega1);
        assert_eq!(
            step_limit(&p, Backlash::Cubic, &kink, (1.0, -1.0), 0.0, 1e-9, h_max),
            None
        );
        // Across into Omega2 with K2 = x2 - fs = 0.5 > 0 and K2' = x2' = f0
        // = 0.5 > 0 (the ramp): moving away, no limit; with K2 < 0 and
        // K2' > 0 the rate is turning back: half of |K2 / K2'|.
        let cross = leave(EventKind::Cross, Mode::Omega2);
        assert_eq!(
            step_limit(&p, Backlash::Cubic, &cross, (2.5, 0.5), 0.0, 1e-9, h_max),
            None
        );
        let back = step_limit(&p, Backlash::Cubic, &cross, (2.5, -0.1), 0.0, 1e-9, h_max);
        let dk = model::k_rate_derivative(&p, Backlash::Cubic, cross.x, 0.0, Mode::Omega2);
        assert!(dk > 0.0);
        assert_eq!(back, Some(0.5 * (0.1 / dk)));
    }

    #[test]
    fn a_cascade_is_more_than_64_events_after_the_first_at_one_instant() {
        let mut c = Cascade::default();
        for _ in 0..=CASCADE {
            c.note(3.0).unwrap();
        }
        assert!(matches!(
            c.note(3.0),
            Err(ReferenceError::EventCascade { count: 65, .. })
        ));
        // Time passing starts the count again.
        let mut c = Cascade::default();
        for i in 0..1000 {
            c.note(3.0 + 1e-6 * i as f64).unwrap();
        }
    }

    #[test]
    fn the_basis_is_kept_in_the_window_and_zeroed_after_it() {
        let horizon = Horizon {
            transient_periods: 2,
            window_periods: 3,
        };
        let mut tangent = Tangent::<f64>::start(false, false);
        let mut v = Vector::<12>::zeros();
        let basis = [[2.0, 0.0, 0.0], [0.0, 4.0, 0.0], [0.0, 0.0, 8.0]];
        let set = |v: &mut Vector<12>| {
            for (j, b) in basis.iter().enumerate() {
                for i in 0..3 {
                    v[3 + 3 * j + i] = b[i];
                }
            }
        };
        // In the transient: normalised, nothing kept.
        set(&mut v);
        tangent_at_strobe(&mut tangent, &mut v, 1, horizon, false);
        assert_eq!(tangent.exponents(1.0), [0.0; 3]);
        assert_eq!((v[3], v[7], v[11]), (1.0, 1.0, 1.0));
        // In the window: each direction's growth is kept, in the basis'
        // order (Gram-Schmidt of a diagonal basis: R = diag(2, 4, 8)).
        set(&mut v);
        tangent_at_strobe(&mut tangent, &mut v, 3, horizon, false);
        let e = tangent.exponents(1.0);
        for (got, want) in e.iter().zip([2f64.ln(), 4f64.ln(), 8f64.ln()]) {
            assert!((got - want).abs() < 1e-12, "{e:?}");
        }
        // At the window's end: kept, and the basis is zero from then on.
        set(&mut v);
        tangent_at_strobe(&mut tangent, &mut v, 5, horizon, false);
        assert!(v.iter().skip(3).all(|&w| w == 0.0));
    }
}
