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
    /// The summary, or `None` where no instance has a spectrum.
    pub(crate) fn of(obs: &[crate::core::observe::Observables]) -> Option<Self> {
        obs.first()?.lyapunov?;
        let mut dynamics = std::collections::BTreeMap::new();
        for name in Dynamics::NAMES {
            dynamics.insert(name, 0);
        }
        for d in obs.iter().filter_map(|o| o.dynamics()) {
            *dynamics.entry(d.name()).or_default() += 1;
        }
        let l1 = obs.iter().map(|o| o.exponent(0)).filter(|v| v.is_finite());
        let (lo, hi) = l1.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        let spectra = obs.iter().filter_map(|o| o.lyapunov);
        Some(Self {
            dynamics,
            lambda1_min: lo,
            lambda1_max: hi,
            stuck_direction: spectra.clone().filter(|l| l.stuck_direction > 0).count(),
            grazings: spectra.map(|l| l.grazings as u64).sum(),
        })
    }
}
