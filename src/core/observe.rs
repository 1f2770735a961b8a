//! The per-instance observables and the pieces that every integrator shares
//! to measure them: the transient/window horizon, the one tally, the
//! stroboscopic period detector and the regime classification.

use crate::core::lanes::update_lanes;
use crate::core::real::Real;
pub use crate::core::spectrum::{Dynamics, Lyapunov, LAMBDA_ZERO};
use serde::Serialize;
use std::fmt;

/// The largest period the stroboscopic detector can report.
pub const PERIOD_MAX: usize = 16;

/// Relative tolerance for two stroboscopic samples to count as equal:
/// |a - b| <= tol (1 + |b|) in every component.
pub(crate) const PERIOD_TOL: f64 = 1e-4;

/// The transient and the measuring window, as whole forcing periods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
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

    /// Transient and window together (saturating: [`crate::core::size`] refuses
    /// a horizon whose sum does not fit).
    pub fn total_periods(&self) -> u32 {
        self.transient_periods.saturating_add(self.window_periods)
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
    /// The state ran away or became non-finite (flagged `diverged`).
    Diverged,
}

impl Regime {
    pub(crate) const ALL: [Regime; 5] = [
        Regime::NoContact,
        Regime::Slip,
        Regime::StickSlip,
        Regime::Stick,
        Regime::Diverged,
    ];

    /// The one classification rule every integrator uses.
    ///
    /// `ever_free`: some part of the window was spent off Sigma;
    /// `stick_time`: time spent sticking in the window;
    /// `sigma_arrivals`: arrivals at Sigma from Omega1 or Omega2 in the window.
    pub(crate) fn classify(ever_free: bool, stick_time: f64, sigma_arrivals: u32) -> Self {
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
            Regime::Diverged => "diverged",
        }
    }

    /// The index in [`Regime::ALL`] (the regime map's category).
    pub(crate) fn code(self) -> u32 {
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
    pub(crate) const DIVERGED: u32 = 1;
    pub(crate) const EVENT_CAP: u32 = 2;

    pub(crate) fn from_bits(bits: u32) -> Self {
        Self {
            diverged: bits & Self::DIVERGED != 0,
            event_cap: bits & Self::EVENT_CAP != 0,
        }
    }

    pub fn any(self) -> bool {
        self.diverged || self.event_cap
    }
}

/// A state is taken as run away beyond this magnitude.
pub(crate) const RUNAWAY: f64 = 1e6;

/// The observables of one instance over the window. Its table of columns,
/// `Observables::COLUMNS`, is the one place that names them for map.csv,
/// the JSON summaries and run.json.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observables {
    pub duty: f64,
    pub stick_per_period: f64,
    pub cross_per_period: f64,
    pub period: u32,
    pub regime: Regime,
    pub x1_min: f64,
    pub x1_max: f64,
    pub x2_min: f64,
    pub x2_max: f64,
    pub x3_min: f64,
    pub x3_max: f64,
    pub flags: Flags,
    /// The Lyapunov spectrum, where it was asked for.
    pub lyapunov: Option<Lyapunov>,
}

/// One value of an observable column.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cell<'a> {
    Real(f64),
    Count(u32),
    Text(&'a str),
    Flag(bool),
}

/// The type of a column's values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Real,
    Count,
    Text,
    Flag,
}

impl Cell<'_> {
    pub(crate) fn kind(&self) -> Kind {
        match self {
            Cell::Real(_) => Kind::Real,
            Cell::Count(_) => Kind::Count,
            Cell::Text(_) => Kind::Text,
            Cell::Flag(_) => Kind::Flag,
        }
    }

    fn real(self) -> Option<f64> {
        match self {
            Cell::Real(v) => Some(v),
            _ => None,
        }
    }

    fn count(self) -> Option<u32> {
        match self {
            Cell::Count(v) => Some(v),
            _ => None,
        }
    }

    fn flag(self) -> Option<bool> {
        match self {
            Cell::Flag(v) => Some(v),
            _ => None,
        }
    }
}

/// A named column of [`Observables`]: how to read its cell, and how to put
/// a cell read back from a table into place (`None`: the cell has the
/// wrong kind or an unknown name).
pub(crate) struct Column {
    pub name: &'static str,
    pub get: fn(&Observables) -> Cell<'static>,
    pub set: fn(&mut Observables, Cell<'_>) -> Option<()>,
}

impl Column {
    /// The kind of the column's values.
    pub(crate) fn kind(&self) -> Kind {
        (self.get)(&Observables::BLANK).kind()
    }
}

/// A column of a real field of [`Observables`].
macro_rules! real_column {
    ($name:literal, $($field:ident).+) => {
        Column {
            name: $name,
            get: |o| Cell::Real(o.$($field).+),
            set: |o, c| {
                o.$($field).+ = c.real()?;
                Some(())
            },
        }
    };
}

/// A column of Lyapunov exponent `k` (see [`Observables::exponent`]).
macro_rules! exponent_column {
    ($name:literal, $k:literal) => {
        Column {
            name: $name,
            get: |o| Cell::Real(o.exponent($k)),
            set: |o, c| {
                spectrum_mut(o).exponents[$k] = c.real()?;
                Some(())
            },
        }
    };
}

/// The spectrum of an instance being read back, made on first use.
fn spectrum_mut(o: &mut Observables) -> &mut Lyapunov {
    o.lyapunov.get_or_insert(Lyapunov::new([f64::NAN; 3], 0, 0))
}

impl Observables {
    /// An instance with nothing measured (the start of one read back).
    pub(crate) const BLANK: Observables = Observables {
        duty: f64::NAN,
        stick_per_period: f64::NAN,
        cross_per_period: f64::NAN,
        period: 0,
        regime: Regime::NoContact,
        x1_min: f64::NAN,
        x1_max: f64::NAN,
        x2_min: f64::NAN,
        x2_max: f64::NAN,
        x3_min: f64::NAN,
        x3_max: f64::NAN,
        flags: Flags {
            diverged: false,
            event_cap: false,
        },
        lyapunov: None,
    };

    /// The observable columns, in output order.
    pub(crate) const COLUMNS: [Column; 13] = [
        real_column!("duty", duty),
        real_column!("stick_per_period", stick_per_period),
        real_column!("cross_per_period", cross_per_period),
        Column {
            name: "period",
            get: |o| Cell::Count(o.period),
            set: |o, c| {
                o.period = c.count()?;
                Some(())
            },
        },
        Column {
            name: "regime",
            get: |o| Cell::Text(o.regime.name()),
            set: |o, c| {
                let Cell::Text(name) = c else { return None };
                o.regime = Regime::ALL.into_iter().find(|r| r.name() == name)?;
                Some(())
            },
        },
        real_column!("x1_min", x1_min),
        real_column!("x1_max", x1_max),
        real_column!("x2_min", x2_min),
        real_column!("x2_max", x2_max),
        real_column!("x3_min", x3_min),
        real_column!("x3_max", x3_max),
        Column {
            name: "diverged",
            get: |o| Cell::Flag(o.flags.diverged),
            set: |o, c| {
                o.flags.diverged = c.flag()?;
                Some(())
            },
        },
        Column {
            name: "event_cap",
            get: |o| Cell::Flag(o.flags.event_cap),
            set: |o, c| {
                o.flags.event_cap = c.flag()?;
                Some(())
            },
        },
    ];

    /// The columns of the Lyapunov spectrum, after [`Observables::COLUMNS`]
    /// where it was asked for (NaN where an instance has none). `dynamics`
    /// is derived from the period and lambda1, so reading it back only
    /// checks its name.
    pub(crate) const LYAPUNOV_COLUMNS: [Column; 6] = [
        exponent_column!("lyap1", 0),
        exponent_column!("lyap2", 1),
        exponent_column!("lyap3", 2),
        Column {
            name: "dynamics",
            get: |o| Cell::Text(o.dynamics().map_or("", Dynamics::name)),
            set: |_, c| {
                let Cell::Text(name) = c else { return None };
                Dynamics::NAMES.contains(&name).then_some(())
            },
        },
        Column {
            name: "stuck_direction",
            get: |o| Cell::Count(o.lyapunov.map_or(0, |l| l.stuck_direction)),
            set: |o, c| {
                spectrum_mut(o).stuck_direction = c.count()?;
                Some(())
            },
        },
        Column {
            name: "grazings",
            get: |o| Cell::Count(o.lyapunov.map_or(0, |l| l.grazings)),
            set: |o, c| {
                spectrum_mut(o).grazings = c.count()?;
                Some(())
            },
        },
    ];

    /// Exponent k (0-based), NaN without a spectrum or for a diverged instance.
    pub fn exponent(&self, k: usize) -> f64 {
        match self.lyapunov {
            Some(l) if !self.flags.diverged => l.exponents[k],
            _ => f64::NAN,
        }
    }

    /// The kind of motion, where the spectrum was computed.
    pub fn dynamics(&self) -> Option<Dynamics> {
        self.lyapunov
            .map(|_| Dynamics::classify(self.period, self.exponent(0), self.flags.diverged))
    }

    /// The columns of a set of instances: with the spectrum's if `lyapunov`.
    pub(crate) fn columns(lyapunov: bool) -> impl Iterator<Item = &'static Column> {
        let extra: &'static [Column] = if lyapunov {
            &Self::LYAPUNOV_COLUMNS
        } else {
            &[]
        };
        Self::COLUMNS.iter().chain(extra)
    }

    /// The values, in column order (with the spectrum's where there is one).
    pub fn cells(&self) -> impl Iterator<Item = Cell<'static>> + '_ {
        Self::columns(self.lyapunov.is_some()).map(move |c| (c.get)(self))
    }
}

impl Serialize for Observables {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let columns = Self::columns(self.lyapunov.is_some());
        let mut m = s.serialize_map(None)?;
        for (Column { name, .. }, cell) in columns.zip(self.cells()) {
            match cell {
                // JSON has no infinities: lambda3 = -inf is written as "-inf".
                Cell::Real(v) if v.is_infinite() => m.serialize_entry(name, &format!("{v}"))?,
                Cell::Real(v) => m.serialize_entry(name, &v)?,
                Cell::Count(v) => m.serialize_entry(name, &v)?,
                Cell::Text(v) => m.serialize_entry(name, v)?,
                Cell::Flag(v) => m.serialize_entry(name, &v)?,
            }
        }
        m.end()
    }
}

crate::lane_fields! {
    /// The per-window tallies of every integrator: the ensemble's lanes
    /// (a block of `L` of them), its GPU threads (through the generated
    /// `Tally` of the shader) and the reference integrator (one lane) all
    /// keep these and turn them into [`Observables`] with
    /// [`Tally::observables`].
    pub(crate) struct Tally {
        /// Whole steps spent sticking (the ensemble's clock).
        stick_steps: count = 0,
        /// Stick time beyond whole steps, in the caller's clock: fractions
        /// of a step for the ensemble, time for the reference.
        stick_time: real = R::ZERO,
        /// Some part of the window was spent off Sigma.
        ever_free: flag = false,
        /// Arrivals at Sigma from Omega1 or Omega2.
        arrivals: count = 0,
        stick_entries: count = 0,
        crossings: count = 0,
        x1_min: real = R::from_f64(RUNAWAY),
        x1_max: real = R::from_f64(-RUNAWAY),
        x2_min: real = R::from_f64(RUNAWAY),
        x2_max: real = R::from_f64(-RUNAWAY),
        x3_min: real = R::from_f64(RUNAWAY),
        x3_max: real = R::from_f64(-RUNAWAY),
        /// [`Flags`] bits.
        flags: count = 0,
    }
}

impl<R: Real, const L: usize> Tally<R, L> {
    /// Lane `l` spent a whole step in one mode (stuck or not).
    #[inline(always)]
    pub(crate) fn whole_step(&mut self, l: usize, stuck: bool) {
        self.stick_steps[l] += stuck as u32;
        self.ever_free[l] |= !stuck;
    }

    /// Lane `l` spent `part` of its clock sticking.
    #[inline(always)]
    pub(crate) fn stuck_for(&mut self, l: usize, part: R) {
        self.stick_time[l] += part;
    }

    /// Lane `l` spent some time off Sigma.
    #[inline(always)]
    pub(crate) fn free(&mut self, l: usize) {
        self.ever_free[l] = true;
    }

    /// Lane `l` arrived at Sigma and stuck, crossed, or turned back.
    #[inline(always)]
    pub(crate) fn arrival(&mut self, l: usize, stuck: bool, crossed: bool) {
        self.arrivals[l] += 1;
        self.stick_entries[l] += stuck as u32;
        self.crossings[l] += (crossed && !stuck) as u32;
    }

    /// Sets [`Flags`] bits on lane `l`.
    #[inline(always)]
    pub(crate) fn flag(&mut self, l: usize, bits: u32) {
        self.flags[l] |= bits;
    }

    /// [`Tally::whole_step`] on the lanes `taken` marks, as whole vectors.
    #[inline(always)]
    pub(crate) fn whole_steps_if(&mut self, taken: &[bool; L], stuck: &[bool; L]) {
        update_lanes(&mut self.stick_steps, |l, n| {
            n + (taken[l] & stuck[l]) as u32
        });
        update_lanes(&mut self.ever_free, |l, f| f | (taken[l] & !stuck[l]));
    }

    /// Sets [`Flags`] bits on the lanes `on` marks.
    #[inline(always)]
    pub(crate) fn flag_lanes(&mut self, on: &[bool; L], bits: u32) {
        update_lanes(&mut self.flags, |l, f| if on[l] { f | bits } else { f });
    }

    /// Widens every lane's extrema to take in its state, with `x` the
    /// states as structure-of-arrays.
    #[inline(always)]
    pub(crate) fn extrema_lanes(&mut self, x: &[[R; L]; 3]) {
        update_lanes(&mut self.x1_min, |l, m| m.min(x[0][l]));
        update_lanes(&mut self.x1_max, |l, m| m.max(x[0][l]));
        update_lanes(&mut self.x2_min, |l, m| m.min(x[1][l]));
        update_lanes(&mut self.x2_max, |l, m| m.max(x[1][l]));
        update_lanes(&mut self.x3_min, |l, m| m.min(x[2][l]));
        update_lanes(&mut self.x3_max, |l, m| m.max(x[2][l]));
    }

    /// Widens lane `l`'s extrema to take in the state `x`.
    #[inline(always)]
    pub(crate) fn extrema(&mut self, l: usize, x: [R; 3]) {
        self.x1_min[l] = self.x1_min[l].min(x[0]);
        self.x1_max[l] = self.x1_max[l].max(x[0]);
        self.x2_min[l] = self.x2_min[l].min(x[1]);
        self.x2_max[l] = self.x2_max[l].max(x[1]);
        self.x3_min[l] = self.x3_min[l].min(x[2]);
        self.x3_max[l] = self.x3_max[l].max(x[2]);
    }

    /// Lane `l`'s observables over a window of `window` clock units and
    /// `window_periods` periods, with the detected `period`.
    pub(crate) fn observables(
        &self,
        l: usize,
        window: f64,
        window_periods: u32,
        period: u32,
    ) -> Observables {
        let periods = window_periods.max(1) as f64;
        let stick_time = self.stick_steps[l] as f64 + self.stick_time[l].to_f64();
        let flags = Flags::from_bits(self.flags[l]);
        Observables {
            duty: if flags.diverged {
                f64::NAN
            } else {
                (stick_time / window).clamp(0.0, 1.0)
            },
            stick_per_period: self.stick_entries[l] as f64 / periods,
            cross_per_period: self.crossings[l] as f64 / periods,
            period: if flags.diverged { 0 } else { period },
            regime: if flags.diverged {
                Regime::Diverged
            } else {
                Regime::classify(self.ever_free[l], stick_time, self.arrivals[l])
            },
            x1_min: self.x1_min[l].to_f64(),
            x1_max: self.x1_max[l].to_f64(),
            x2_min: self.x2_min[l].to_f64(),
            x2_max: self.x2_max[l].to_f64(),
            x3_min: self.x3_min[l].to_f64(),
            x3_max: self.x3_max[l].to_f64(),
            flags,
            lyapunov: None,
        }
    }
}

/// Finds the smallest k in 1..=PERIOD_MAX such that the stroboscopic
/// samples x(nT) of the window repeat with period k. It keeps a ring of the
/// last PERIOD_MAX samples and one mismatch bit per k, so memory is fixed.
/// `strobe_push` in `shaders/sweep.wgsl` ports `push`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PeriodDetector<R> {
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
pub(crate) fn strobe_close<R: Real>(a: [R; 3], b: [R; 3]) -> bool {
    let tol = R::from_f64(PERIOD_TOL);
    (0..3).all(|i| (a[i] - b[i]).abs() <= tol * (R::ONE + b[i].abs()))
}

impl<R: Real> PeriodDetector<R> {
    pub(crate) fn push(&mut self, x: [R; 3]) {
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
    pub(crate) fn recent(&self) -> Vec<[f64; 3]> {
        crate::core::fields::ring_in_order(&self.ring, self.count)
            .map(|x| x.map(|v| v.to_f64()))
            .collect()
    }

    /// The detected period, 0 if none; a period k needs at least 2k samples.
    pub(crate) fn period(&self) -> u32 {
        period_from_mismatch(self.mismatch, self.count)
    }
}

impl<R: Real> crate::core::fields::Fields<R> for PeriodDetector<R> {
    fn visit(&mut self, _: usize, v: &mut impl crate::core::fields::Visit<R>) {
        v.count("strobe_count", &mut self.count);
        v.count("strobe_mismatch", &mut self.mismatch);
        v.ring("strobe_ring", self.ring.as_flattened_mut());
    }
}

/// The period encoded by a mismatch mask after `count` samples.
pub(crate) fn period_from_mismatch(mismatch: u32, count: u32) -> u32 {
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
