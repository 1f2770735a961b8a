//! The settings every ensemble study shares (the model, the horizon, the
//! scheme, the backend) as plain data, and their checks into what the
//! integrators take. A bad value is refused with the setting's name in
//! backticks (`window`, `set fs`), before any work starts.

use crate::core::grid::{Axis, Grid, GridError};
use crate::core::model::{Backlash, Params, PARAM_NAMES};
use crate::core::observe::{Horizon, Observables};
use crate::core::progress::Progress;
use crate::core::size;
use crate::ensemble::gpu::AdapterChoice;
use crate::ensemble::{
    select_backend, Backend, BackendChoice, Job, Precision, DEFAULT_EVENT_CAP,
    DEFAULT_STEPS_PER_PERIOD,
};
use crate::error::{Error, Result};
use serde::Serialize;

/// The model: parameter settings over the paper's defaults, and the
/// backlash law.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Model {
    /// (name, value) settings, applied in order over the paper's defaults.
    pub set: Vec<(String, f64)>,
    pub backlash: Backlash,
}

impl Model {
    /// The paper's parameters with every setting applied and checked.
    pub fn params(&self) -> Result<Params> {
        let mut p = Params::default();
        for (name, value) in &self.set {
            p.set(name, *value)?;
        }
        Ok(p)
    }

    /// The settings that give `params` over the paper's defaults (those of
    /// the parameters in `swept` left out), under `backlash`.
    pub fn of_params(params: &Params, swept: &[&str], backlash: Backlash) -> Self {
        let paper = Params::default();
        let set = PARAM_NAMES
            .iter()
            .filter(|n| !swept.contains(n))
            .filter_map(|&n| {
                let v = params.get(n).ok()?;
                (paper.get(n).ok()? != v).then(|| (n.to_string(), v))
            })
            .collect();
        Self { set, backlash }
    }

    /// The command-line words of these settings (`--set fs=2.5`,
    /// `--backlash deadzone`), the defaults left out.
    pub fn words(&self) -> Vec<String> {
        let mut w = Vec::new();
        for (name, value) in &self.set {
            w.extend(["--set".into(), format!("{name}={value}")]);
        }
        if self.backlash != Backlash::default() {
            w.extend(["--backlash".into(), self.backlash.to_string()]);
        }
        w
    }

    /// Refuses a setting of a parameter that an axis sweeps (the axis
    /// gives its values, so the setting would do nothing).
    pub(crate) fn not_swept(&self, axes: &[&str]) -> Result<()> {
        match self.set.iter().find(|(n, _)| axes.contains(&n.as_str())) {
            Some((name, value)) => Err(Error::Conflict(format!(
                "`set {name}`={value}: {name} is swept by an axis, which gives its values; drop the setting or sweep another parameter"
            ))),
            None => Ok(()),
        }
    }
}

/// The transient and the measuring window, in time units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Times {
    pub transient: f64,
    pub window: f64,
}

impl Default for Times {
    fn default() -> Self {
        Self {
            transient: crate::study::defaults::TRANSIENT,
            window: crate::study::defaults::WINDOW,
        }
    }
}

/// Whether `time` is shorter than `least` (a whole number of periods),
/// by more than the rounding of 2π and its multiples can account for:
/// one tolerance wherever whole periods are compared.
pub(crate) fn shorter(time: f64, least: f64) -> bool {
    time < least * (1.0 - PERIOD_TOL)
}

/// The relative tolerance of [`shorter`].
pub(crate) const PERIOD_TOL: f64 = 1e-9;

impl Times {
    /// Times that give `horizon` for `params`' period: the defaults where
    /// they do, else whole periods.
    pub fn of_horizon(horizon: Horizon, params: &Params) -> Self {
        if Self::default().horizon(params).ok() == Some(horizon) {
            return Self::default();
        }
        let period = params.period();
        // The shortest decimal that is `n` periods to `horizon` (20, not
        // 20.106192982974676): it rounds to n, and a window of one period
        // is not shorter than one (0.6 rounds to one period of 2π/10 but
        // is shorter; 0.6283185307 is not).
        let time = |n: u32, least: f64| {
            (1..=17)
                .map(|digits| {
                    let t: f64 = format!("{:.*e}", digits - 1, n as f64 * period)
                        .parse()
                        .unwrap_or(n as f64 * period);
                    t
                })
                .find(|&t| (t / period).round() == n as f64 && !shorter(t, least))
                .unwrap_or(n as f64 * period)
        };
        Self {
            transient: time(horizon.transient_periods, 0.0),
            window: time(horizon.window_periods, period),
        }
    }

    /// The command-line words of these times, the defaults left out.
    pub fn words(&self) -> Vec<String> {
        let d = Self::default();
        let mut w = Vec::new();
        if self.transient != d.transient {
            w.extend(["--transient".into(), self.transient.to_string()]);
        }
        if self.window != d.window {
            w.extend(["--window".into(), self.window.to_string()]);
        }
        w
    }

    /// Whole forcing periods of `params`' period, sized and checked.
    pub fn horizon(&self, params: &Params) -> Result<Horizon> {
        let period = params.period();
        if !(self.transient.is_finite() && self.transient >= 0.0) {
            return Err(Error::setting(
                "transient",
                self.transient,
                "must be a finite number >= 0",
            ));
        }
        if !self.window.is_finite() {
            return Err(Error::setting(
                "window",
                self.window,
                "must be a finite number",
            ));
        }
        if shorter(self.window, period) {
            return Err(Error::setting(
                "window",
                self.window,
                format!("is shorter than one forcing period (T = {period:.6})"),
            ));
        }
        let transient = size::periods(self.transient, period, "`transient`")?;
        let window = size::periods(self.window, period, "`window`")?;
        size::horizon(transient, window)?;
        Ok(Horizon {
            transient_periods: transient as u32,
            window_periods: (window as u32).max(1),
        })
    }
}

/// The fixed-step ensemble scheme's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Scheme {
    pub steps_per_period: u32,
    pub event_cap: u32,
    /// The initial state of every instance at t = 0.
    pub x0: [f64; 3],
    /// Also carry a tangent basis and report the Lyapunov spectrum.
    pub lyapunov: bool,
}

impl Default for Scheme {
    fn default() -> Self {
        Self {
            steps_per_period: DEFAULT_STEPS_PER_PERIOD,
            event_cap: DEFAULT_EVENT_CAP,
            x0: [0.0; 3],
            lyapunov: false,
        }
    }
}

/// An initial state as the command line writes it (`0,0.5,0`).
pub fn state_words(x: [f64; 3]) -> String {
    x.map(|v| v.to_string()).join(",")
}

impl Scheme {
    /// The command-line words of this scheme, the defaults left out.
    pub fn words(&self) -> Vec<String> {
        let d = Self::default();
        let mut w = Vec::new();
        if self.steps_per_period != d.steps_per_period {
            w.extend([
                "--steps-per-period".into(),
                self.steps_per_period.to_string(),
            ]);
        }
        if self.event_cap != d.event_cap {
            w.extend(["--event-cap".into(), self.event_cap.to_string()]);
        }
        if self.x0 != d.x0 {
            w.extend(["--x0".into(), state_words(self.x0)]);
        }
        if self.lyapunov {
            w.push("--lyapunov".into());
        }
        w
    }

    pub(crate) fn check(&self) -> Result<()> {
        if self.steps_per_period < 4 {
            return Err(Error::setting(
                "steps_per_period",
                self.steps_per_period,
                "must be at least 4",
            ));
        }
        if self.event_cap < 1 {
            return Err(Error::setting(
                "event_cap",
                self.event_cap,
                "must be at least 1",
            ));
        }
        size::steps(1, self.steps_per_period as u64)?;
        if let Some(v) = self.x0.iter().find(|v| !v.is_finite()) {
            return Err(Error::setting("x0", v, "must be finite"));
        }
        Ok(())
    }
}

/// Everything an ensemble run needs besides its instances.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Ensemble {
    pub model: Model,
    pub times: Times,
    pub scheme: Scheme,
}

/// [`Ensemble`] checked: the base parameters and the horizon.
#[derive(Debug, Clone, Copy)]
pub struct Setup {
    pub base: Params,
    pub horizon: Horizon,
}

impl Ensemble {
    pub fn setup(&self) -> Result<Setup> {
        let base = self.model.params()?;
        let horizon = self.times.horizon(&base)?;
        self.scheme.check()?;
        Ok(Setup { base, horizon })
    }

    /// A job over `instances` with these settings.
    pub(crate) fn job(&self, setup: &Setup, instances: Vec<Params>) -> Result<Job> {
        let mut job = Job::new(
            instances,
            self.model.backlash,
            setup.horizon,
            self.scheme.steps_per_period,
        )?;
        job.x0 = self.scheme.x0;
        job.event_cap = self.scheme.event_cap;
        job.lyapunov = self.scheme.lyapunov;
        Ok(job)
    }

    /// Instance-steps of one instance.
    pub(crate) fn steps(&self, setup: &Setup) -> u64 {
        setup.horizon.total_periods() as u64 * self.scheme.steps_per_period as u64
    }
}

/// Which ensemble backend runs, in which precision, on which adapter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Device {
    pub backend: BackendChoice,
    pub precision: Precision,
    pub adapter: AdapterChoice,
}

impl Default for Device {
    fn default() -> Self {
        Self {
            backend: BackendChoice::Auto,
            precision: Precision::F32,
            adapter: AdapterChoice::Best,
        }
    }
}

impl Device {
    /// Opens the backend; `progress` hears which one it is.
    pub(crate) fn open(&self, progress: &dyn Progress) -> Result<Box<dyn Backend>> {
        let (backend, note) = self.open_quiet()?;
        progress.note(&note);
        Ok(backend)
    }

    /// Opens the backend, and gives back the line that says which it is.
    pub(crate) fn open_quiet(&self) -> Result<(Box<dyn Backend>, String)> {
        Ok(select_backend(self.backend, self.precision, &self.adapter)?)
    }

    /// The kind of backend opened: `cpu` or `wgpu`.
    pub(crate) fn kind(backend: &dyn Backend) -> String {
        backend
            .label()
            .split('-')
            .next()
            .unwrap_or_default()
            .to_string()
    }
}

/// The `x` by `y` grid around `base`, sized before anything is made: the
/// instances counted without overflow, their results within memory.
pub fn grid(x: &Axis, y: &Axis, base: Params) -> Result<Grid> {
    let grid = grid_of_shards(x, y, base)?;
    let count = grid.len() as u64;
    size::results_fit("`x` by `y`", count, std::mem::size_of::<Observables>())?;
    Ok(grid)
}

/// [`grid`] for a map made in shards: the instances counted without
/// overflow, but the whole map's results not held, since a shard holds only
/// its own tiles' (which the sweep checks).
pub fn grid_of_shards(x: &Axis, y: &Axis, base: Params) -> Result<Grid> {
    size::instances("`x` by `y`", &[x.count, y.count])?;
    Grid::new(x.clone(), y.clone(), base).map_err(|e| match e {
        GridError::SameParameter(name) => Error::Conflict(format!(
            "`x` and `y` both sweep '{name}'; choose two different parameters"
        )),
        GridError::Value { axis, error } => Error::Conflict(format!(
            "`{}` {}: {error}",
            ["x", "y"][axis],
            [&x.name, &y.name][axis]
        )),
    })
}

/// An axis whose values are checked as settings of `base`, named `setting`.
pub fn axis(axis: &Axis, setting: &'static str, base: &Params) -> Result<()> {
    axis.check(base)
        .map_err(|e| Error::Conflict(format!("`{setting}` {}: {e}", axis.name)))
}

/// Runs `backend` over `count` instances (by index) in bounded chunks,
/// each a job like `template` (its settings; its instances aside);
/// `grid_width` says, for a grid stored row by row, how many cells a row
/// has (the backends then run it in tiles). `progress` hears the
/// instance-steps done, and can stop the run.
pub(crate) fn run_instances(
    backend: &dyn Backend,
    template: &Job,
    count: usize,
    instance: impl Fn(usize) -> Params,
    x0: &(dyn Fn(usize) -> [f64; 3] + Sync),
    grid_width: Option<usize>,
    progress: &dyn Progress,
) -> Result<Vec<Observables>> {
    let mut out = Vec::with_capacity(count);
    let mut start = 0;
    while start < count {
        let end = (start + CHUNK).min(count);
        let job = Job {
            instances: (start..end).map(&instance).collect(),
            x0_each: Some((start..end).map(x0).collect()),
            grid: grid_width.map(|nx| crate::ensemble::GridRows { nx, first: start }),
            ..template.clone()
        };
        out.extend(backend.run(&job, progress)?);
        start = end;
    }
    Ok(out)
}

/// Instances per backend call: bounds the host memory of parameters and
/// device buffers whatever the grid size.
pub(crate) const CHUNK: usize = 1 << 18;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_of_a_horizon_are_its_shortest_decimals() {
        let params = Params::default();
        let default = Times::default();
        let horizon = default.horizon(&params).unwrap();
        assert_eq!(Times::of_horizon(horizon, &params), default);
        // 20 time units are 32 periods of 2π/10; 32 periods give back 20.
        let short = Times {
            transient: 20.0,
            window: 10.0,
        };
        let h = short.horizon(&params).unwrap();
        assert_eq!(h.transient_periods, 32);
        let back = Times::of_horizon(h, &params);
        assert_eq!(back, short);
        assert_eq!(back.horizon(&params).unwrap(), h);
        let odd = Horizon {
            transient_periods: 7,
            window_periods: 3,
        };
        assert_eq!(
            Times::of_horizon(odd, &params).horizon(&params).unwrap(),
            odd
        );
        // A window of one period (2π/10 to the last bit, as a user types
        // it) gives times that give it back, on every period tried: the
        // shortest decimal that rounds to one period (0.6) is shorter
        // than one, and is passed over.
        for omega in [10.0, 3.0, 1.0, 7.3, 0.25] {
            let mut p = params;
            p.set("omega", omega).unwrap();
            let one = Times {
                transient: 6.0,
                window: p.period(),
            };
            let h = one.horizon(&p).unwrap();
            assert_eq!(h.window_periods, 1);
            let back = Times::of_horizon(h, &p);
            assert_eq!(back.horizon(&p).unwrap(), h, "omega {omega}: {back:?}");
        }
    }

    #[test]
    fn a_model_of_parameters_sets_only_what_differs_from_the_paper() {
        let mut p = Params::default();
        p.set("fs", 2.5).unwrap();
        p.set("mu2", 0.002).unwrap();
        let m = Model::of_params(&p, &["fs"], Backlash::Deadzone);
        assert_eq!(m.set, vec![("mu2".to_string(), 0.002)]);
        assert_eq!(m.words(), ["--set", "mu2=0.002", "--backlash", "deadzone"]);
        let all = Model::of_params(&p, &[], Backlash::Cubic);
        let mut back = all.params().unwrap();
        assert_eq!(back.get("fs").unwrap(), 2.5);
        back.set("mu2", 0.002).unwrap();
        assert_eq!(back, p);
        assert!(all.words().iter().all(|w| w != "--backlash"));
    }
}
