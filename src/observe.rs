//! The per-instance observables of DESIGN §3 and the pieces that every
//! integrator shares to measure them: the transient/window horizon, the
//! stroboscopic period detector and the regime classification.

use crate::real::Real;
use serde::Serialize;
use std::fmt;

/// The largest period the stroboscopic detector can report.
pub const PERIOD_MAX: usize = 16;

/// Relative tolerance for two stroboscopic samples to count as equal:
/// |a - b| <= tol (1 + |b|) in every component.
pub const PERIOD_TOL: f64 = 1e-4;

/// The transient and the measuring window, as whole forcing periods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Horizon {
    pub transient_periods: u32,
    pub window_periods: u32,
}

impl Horizon {
    /// Rounds a transient and a window (time units) to whole periods of
    /// length `period`. The window keeps at least one period.
    pub fn from_times(transient: f64, window: f64, period: f64) -> Self {
        Self {
            transient_periods: (transient / period).round().max(0.0) as u32,
            window_periods: ((window / period).round() as u32).max(1),
        }
    }

    pub fn total_periods(&self) -> u32 {
        self.transient_periods + self.window_periods
    }
}

/// The qualitative behaviour over the window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Regime {
    /// Never reaches Sigma in the window.
    NoContact,
    /// Reaches Sigma, never sticks.
    Slip,
    /// Alternates between stick and slip.
    StickSlip,
    /// Sticks for the whole window (duty = 1).
    Stick,
}

impl Regime {
    pub const ALL: [Regime; 4] = [
        Regime::NoContact,
        Regime::Slip,
        Regime::StickSlip,
        Regime::Stick,
    ];

    /// The one classification rule every integrator uses.
    ///
    /// `ever_free`: some part of the window was spent off Sigma;
    /// `stick_time`: time spent sticking in the window;
    /// `sigma_arrivals`: arrivals at Sigma from Omega1 or Omega2 in the window.
    pub fn classify(ever_free: bool, stick_time: f64, sigma_arrivals: u32) -> Self {
        if !ever_free {
            Regime::Stick
        } else if stick_time > 0.0 {
            Regime::StickSlip
        } else if sigma_arrivals > 0 {
            Regime::Slip
        } else {
            Regime::NoContact
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Regime::NoContact => "no_contact",
            Regime::Slip => "slip",
            Regime::StickSlip => "stick_slip",
            Regime::Stick => "stick",
        }
    }

    /// The index in [`Regime::ALL`] (the regime map's category).
    pub fn code(self) -> u32 {
        self as u32
    }
}

impl fmt::Display for Regime {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Problems an instance ran into.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Flags {
    /// The state became non-finite or ran away.
    pub diverged: bool,
    /// Some step needed more events than the cap allows.
    pub event_cap: bool,
}

impl Flags {
    pub const DIVERGED: u32 = 1;
    pub const EVENT_CAP: u32 = 2;

    pub fn from_bits(bits: u32) -> Self {
        Self {
            diverged: bits & Self::DIVERGED != 0,
            event_cap: bits & Self::EVENT_CAP != 0,
        }
    }

    pub fn bits(self) -> u32 {
        ((self.diverged as u32) * Self::DIVERGED) | ((self.event_cap as u32) * Self::EVENT_CAP)
    }

    pub fn any(self) -> bool {
        self.diverged || self.event_cap
    }
}

/// A state is taken as run away beyond this magnitude.
pub const RUNAWAY: f64 = 1e6;

/// The observables of one instance over the window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Observables {
    pub duty: f64,
    pub stick_per_period: f64,
    pub cross_per_period: f64,
    pub period: u32,
    pub regime: Regime,
    pub x1_min: f64,
    pub x1_max: f64,
    pub x3_min: f64,
    pub x3_max: f64,
    pub flags: Flags,
}

/// The raw per-window tallies every integrator keeps; [`Tally::finish`]
/// turns them into [`Observables`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tally {
    pub stick_time: f64,
    pub stick_entries: u32,
    pub crossings: u32,
    pub sigma_arrivals: u32,
    pub ever_free: bool,
    pub x1_min: f64,
    pub x1_max: f64,
    pub x3_min: f64,
    pub x3_max: f64,
    pub period: u32,
    pub flags: Flags,
}

impl Tally {
    pub fn finish(&self, window_time: f64, window_periods: u32) -> Observables {
        let periods = window_periods.max(1) as f64;
        Observables {
            duty: (self.stick_time / window_time).clamp(0.0, 1.0),
            stick_per_period: self.stick_entries as f64 / periods,
            cross_per_period: self.crossings as f64 / periods,
            period: self.period,
            regime: Regime::classify(self.ever_free, self.stick_time, self.sigma_arrivals),
            x1_min: self.x1_min,
            x1_max: self.x1_max,
            x3_min: self.x3_min,
            x3_max: self.x3_max,
            flags: self.flags,
        }
    }
}

/// Finds the smallest k in 1..=PERIOD_MAX such that the stroboscopic
/// samples x(nT) of the window repeat with period k. It keeps a ring of the
/// last PERIOD_MAX samples and one mismatch bit per k, so memory is fixed.
/// Keep in sync with `strobe_push` in `shaders/sweep.wgsl`.
#[derive(Debug, Clone, Copy)]
pub struct PeriodDetector<R> {
    ring: [[R; 3]; PERIOD_MAX],
    count: u32,
    mismatch: u32,
}

impl<R: Real> Default for PeriodDetector<R> {
    fn default() -> Self {
        Self {
            ring: [[R::ZERO; 3]; PERIOD_MAX],
            count: 0,
            mismatch: 0,
        }
    }
}

/// Whether two stroboscopic samples agree to [`PERIOD_TOL`].
#[inline(always)]
pub fn strobe_close<R: Real>(a: [R; 3], b: [R; 3]) -> bool {
    let tol = R::from_f64(PERIOD_TOL);
    (0..3).all(|i| (a[i] - b[i]).abs() <= tol * (R::ONE + b[i].abs()))
}

impl<R: Real> PeriodDetector<R> {
    pub fn push(&mut self, x: [R; 3]) {
        let n = self.count as usize;
        for k in 1..=PERIOD_MAX.min(n) {
            if !strobe_close(x, self.ring[(n - k) % PERIOD_MAX]) {
                self.mismatch |= 1 << k;
            }
        }
        self.ring[n % PERIOD_MAX] = x;
        self.count += 1;
    }

    /// The last (up to PERIOD_MAX) samples, oldest first.
    pub fn recent(&self) -> Vec<[f64; 3]> {
        crate::ensemble::record::ring_in_order(&self.ring, self.count)
            .map(|x| x.map(|v| v.to_f64()))
            .collect()
    }

    /// The sample count and the mismatch mask, as the GPU kernel stores them.
    pub fn raw(&self) -> (u32, u32) {
        (self.count, self.mismatch)
    }

    /// The detected period, 0 if none; a period k needs at least 2k samples.
    pub fn period(&self) -> u32 {
        period_from_mismatch(self.mismatch, self.count)
    }
}

/// The period encoded by a mismatch mask after `count` samples.
pub fn period_from_mismatch(mismatch: u32, count: u32) -> u32 {
    (1..=PERIOD_MAX as u32)
        .find(|&k| count >= 2 * k && mismatch & (1 << k) == 0)
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn period_detector_finds_period_three() {
        let mut d = PeriodDetector::<f64>::default();
        for n in 0..60 {
            let v = [1.0, 2.0, 4.0][n % 3];
            d.push([v, 0.0, 10.0]);
        }
        assert_eq!(d.period(), 3);
    }

    #[test]
    fn period_detector_rejects_drift() {
        let mut d = PeriodDetector::<f64>::default();
        for n in 0..60 {
            d.push([n as f64 * 0.1, 0.0, 0.0]);
        }
        assert_eq!(d.period(), 0);
    }

    #[test]
    fn regime_rules() {
        assert_eq!(Regime::classify(false, 10.0, 0), Regime::Stick);
        assert_eq!(Regime::classify(true, 1.0, 3), Regime::StickSlip);
        assert_eq!(Regime::classify(true, 0.0, 3), Regime::Slip);
        assert_eq!(Regime::classify(true, 0.0, 0), Regime::NoContact);
    }

    #[test]
    fn horizon_rounds_to_periods() {
        let t = std::f64::consts::TAU / 10.0;
        let h = Horizon::from_times(200.0, 100.0, t);
        assert_eq!(h.transient_periods, 318);
        assert_eq!(h.window_periods, 159);
    }
}
