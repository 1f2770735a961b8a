//! The defaults of the settings both front ends take, in one table: the
//! command line's flags take theirs from here, and so do the Python
//! keywords (`slidemap._slidemap.defaults()`, read when the package is
//! imported), so that the two cannot drift apart.

/// `--backend`: a hardware GPU if there is one, else the native CPU.
pub const BACKEND: &str = "auto";
/// `--precision` of the ensemble.
pub const PRECISION: &str = "f32";
/// `--transient` and `--window`, in time units.
pub const TRANSIENT: f64 = 200.0;
pub const WINDOW: f64 = 100.0;
/// `--steps-per-period` and `--event-cap` of the ensemble.
pub const STEPS_PER_PERIOD: u32 = crate::ensemble::DEFAULT_STEPS_PER_PERIOD;
pub const EVENT_CAP: u32 = crate::ensemble::DEFAULT_EVENT_CAP;
/// `--backlash`: the paper's cubic fit.
pub const BACKLASH: &str = "cubic";
/// `--dt`: an autonomous model's fixed step.
pub const DT: f64 = 1e-3;
/// `--rtol` and `--atol` of the reference integrator.
pub const RTOL: f64 = 1e-10;
pub const ATOL: f64 = 1e-12;
/// `trace --dt-out` and `trace --periods`.
pub const DT_OUT: f64 = 0.01;
pub const PERIODS: u32 = 5;
/// `bifurcation --param`, `--ics`, `--var` and `--section`.
pub const BIFURCATION_PARAM: &str = "fs=0:3:301";
pub const ICS: usize = 1;
pub const STROBE_VAR: &str = "x1";
pub const SECTION_VAR: &str = "x1";
/// `boundary --points` and `--reference`.
pub const BOUNDARY_POINTS: usize = 64;
pub const REFERENCE: &str = "taylor";
/// `explore --host`.
pub const HOST: &str = "127.0.0.1";

/// A default as the Python keywords take it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Given {
    Real(f64),
    Count(u64),
    Text(&'static str),
}

/// Every default by its Python keyword (the flag's name with `_` for
/// `-`); `param` is bifurcation's.
pub fn table() -> Vec<(&'static str, Given)> {
    use Given::*;
    vec![
        ("backend", Text(BACKEND)),
        ("precision", Text(PRECISION)),
        ("transient", Real(TRANSIENT)),
        ("window", Real(WINDOW)),
        ("steps_per_period", Count(STEPS_PER_PERIOD as u64)),
        ("event_cap", Count(EVENT_CAP as u64)),
        ("backlash", Text(BACKLASH)),
        ("dt", Real(DT)),
        ("rtol", Real(RTOL)),
        ("atol", Real(ATOL)),
        ("dt_out", Real(DT_OUT)),
        ("periods", Count(PERIODS as u64)),
        ("param", Text(BIFURCATION_PARAM)),
        ("ics", Count(ICS as u64)),
        ("var", Text(STROBE_VAR)),
        ("section", Text(SECTION_VAR)),
        ("points", Count(BOUNDARY_POINTS as u64)),
        ("reference", Text(REFERENCE)),
        ("host", Text(HOST)),
    ]
}
