//! What an instance records for 1-D diagrams, in fixed-size rings so memory
//! stays bounded: its last stroboscopic samples (the period detector's
//! ring), its last arrivals on Sigma (x1, x2: the paper's section Pi) and its
//! last stick intervals as entry and exit phases. The shader's `Record` and
//! its ring accessors are generated from `LaneRecord`'s fields; its
//! `record_*` functions port `LaneSink`.

use super::scheme::EventSink;
use crate::core::fields::ring_in_order;
use crate::core::real::Real;
use serde::Serialize;

/// Arrivals on Sigma kept per instance.
pub(crate) const SIGMA_HITS: usize = 32;
/// Stick intervals kept per instance.
pub(crate) const STICK_INTERVALS: usize = 32;

/// One instance's record, in time order, with phases in [0, T).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct InstanceRecord {
    /// The last stroboscopic samples x(nT) of the window.
    pub strobe: Vec<[f64; 3]>,
    /// (x1, x2) at the last arrivals on Sigma in the window.
    pub sigma_hits: Vec<[f64; 2]>,
    /// (entry, exit) phases of the last stick intervals that ended in the
    /// window; an exit phase below its entry phase wraps past the period.
    pub stick: Vec<[f64; 2]>,
}

/// The rings of one lane (or thread) while it runs. Phases are kept as
/// fractions of the period; a negative open entry means "not sticking".
#[derive(Debug, Clone, Copy)]
pub(crate) struct LaneRecord<R> {
    pub hits: [[R; 2]; SIGMA_HITS],
    pub hit_count: u32,
    pub sticks: [[R; 2]; STICK_INTERVALS],
    pub stick_count: u32,
    pub open_entry: R,
}

impl<R: Real> LaneRecord<R> {
    /// A fresh record; `sticking` if the instance starts in stick (phase 0).
    pub fn new(sticking: bool) -> Self {
        Self {
            hits: [[R::ZERO; 2]; SIGMA_HITS],
            hit_count: 0,
            sticks: [[R::ZERO; 2]; STICK_INTERVALS],
            stick_count: 0,
            open_entry: if sticking { R::ZERO } else { -R::ONE },
        }
    }

    /// The record in time order, with phases scaled by the period.
    pub(crate) fn finish(&self, strobe: Vec<[f64; 3]>, period: f64) -> InstanceRecord {
        InstanceRecord {
            strobe,
            sigma_hits: ring_in_order(&self.hits, self.hit_count)
                .map(|h| h.map(|v| v.to_f64()))
                .collect(),
            stick: ring_in_order(&self.sticks, self.stick_count)
                .map(|s| s.map(|v| v.to_f64() * period))
                .collect(),
        }
    }
}

impl<R: Real> crate::core::fields::Fields<R> for LaneRecord<R> {
    fn visit(&mut self, _: usize, v: &mut impl crate::core::fields::Visit<R>) {
        v.count("hit_count", &mut self.hit_count);
        v.count("stick_count", &mut self.stick_count);
        v.real("open_entry", &mut self.open_entry);
        v.ring("hits", self.hits.as_flattened_mut());
        v.ring("sticks", self.sticks.as_flattened_mut());
    }
}

/// The [`EventSink`] of one lane during one step.
pub(crate) struct LaneSink<'a, R> {
    pub record: &'a mut LaneRecord<R>,
    /// The step's index within its period, as a real.
    pub step_in_period: R,
    pub steps_per_period: R,
    pub in_window: bool,
}

impl<R: Real> EventSink<R> for LaneSink<'_, R> {
    fn arrival(&mut self, u: R, x: [R; 3], next: R) {
        let r = &mut *self.record;
        if self.in_window {
            r.hits[r.hit_count as usize % SIGMA_HITS] = [x[0], x[1]];
            r.hit_count += 1;
        }
        if next == R::ZERO {
            r.open_entry = (self.step_in_period + u) / self.steps_per_period;
        }
    }

    fn stick_exit(&mut self, u: R) {
        let r = &mut *self.record;
        if self.in_window && r.open_entry >= R::ZERO {
            let exit = (self.step_in_period + u) / self.steps_per_period;
            r.sticks[r.stick_count as usize % STICK_INTERVALS] = [r.open_entry, exit];
            r.stick_count += 1;
        }
        r.open_entry = -R::ONE;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rings_come_back_oldest_first() {
        let ring = [10, 11, 12, 13];
        assert_eq!(
            ring_in_order(&ring, 3).collect::<Vec<_>>(),
            vec![10, 11, 12]
        );
        // Six writes into four slots: writes 2..6 survive, in slots 2, 3, 0, 1.
        assert_eq!(
            ring_in_order(&ring, 6).collect::<Vec<_>>(),
            vec![12, 13, 10, 11]
        );
    }
}
