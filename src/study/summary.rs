//! What a map's spectra say in a few numbers, for run.json and the
//! reports: the range of lambda1 and the count of each dynamics class.

use crate::core::spectrum::Dynamics;
use serde::Serialize;

/// What a set of instances' spectra say, for run.json and the summaries:
/// how many instances of each dynamics class, and the range of lambda1.
#[derive(Debug, Clone, Serialize)]
pub struct SpectrumSummary {
    pub dynamics: std::collections::BTreeMap<&'static str, usize>,
    pub lambda1_min: f64,
    pub lambda1_max: f64,
    /// Instances whose Sigma-normal direction collapsed (lambda3 = -inf).
    pub stuck_direction: usize,
    pub grazings: u64,
}

impl SpectrumSummary {
    /// The summary, or `None` where no instance has a spectrum (the first
    /// has none).
    pub(crate) fn of(obs: &[crate::core::observe::Observables]) -> Option<Self> {
        obs.first()?.lyapunov?;
        let mut s = Self::empty();
        for o in obs {
            s.add(o);
        }
        Some(s)
    }

    /// The summary of no instance.
    pub(crate) fn empty() -> Self {
        Self {
            dynamics: Dynamics::NAMES.iter().map(|&name| (name, 0)).collect(),
            lambda1_min: f64::INFINITY,
            lambda1_max: f64::NEG_INFINITY,
            stuck_direction: 0,
            grazings: 0,
        }
    }

    /// Counts one instance more.
    pub(crate) fn add(&mut self, o: &crate::core::observe::Observables) {
        if let Some(d) = o.dynamics() {
            *self.dynamics.entry(d.name()).or_default() += 1;
        }
        let l1 = o.exponent(0);
        if l1.is_finite() {
            self.lambda1_min = self.lambda1_min.min(l1);
            self.lambda1_max = self.lambda1_max.max(l1);
        }
        if let Some(l) = o.lyapunov {
            self.stuck_direction += usize::from(l.stuck_direction > 0);
            self.grazings += l.grazings as u64;
        }
    }
}
