//! Parameter grids: axes as `NAME=START:END:COUNT` over any of the 15
//! parameters or a component of the initial state (`x1_0`, `x2_0`, `x3_0`:
//! basin maps), and the instances of a 2-D grid.

use crate::core::model::{ModelError, Params};
use crate::core::parse::{self, ParseError};
use serde::Serialize;

/// Axes over the initial state rather than a parameter (basin maps).
pub(crate) const STATE_AXES: [&str; 3] = ["x1_0", "x2_0", "x3_0"];

/// Which component of the initial state an axis sweeps, if it is one.
pub(crate) fn state_axis(name: &str) -> Option<usize> {
    STATE_AXES.iter().position(|n| *n == name)
}

/// One axis of a grid.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Axis {
    pub name: String,
    pub start: f64,
    pub end: f64,
    pub count: usize,
}

impl Axis {
    /// Parses `NAME=START:END:COUNT`.
    pub fn parse(text: &str) -> Result<Self, ParseError> {
        Self::parse_with(text, |name| {
            state_axis(name).is_some() || Params::index_of(name).is_ok()
        })
    }

    /// Parses `NAME=START:END:COUNT` where `known` says which names an
    /// axis may sweep (a model file's parameters and initial states).
    pub fn parse_with(text: &str, known: impl Fn(&str) -> bool) -> Result<Self, ParseError> {
        let form = || ParseError::Form {
            text: text.to_string(),
            form: "NAME=START:END:COUNT",
        };
        let (name, range) = text.split_once('=').ok_or_else(form)?;
        let name = name.trim().to_string();
        if !known(&name) {
            return Err(ParseError::UnknownAxis(name));
        }
        let parts: Vec<&str> = range.split(':').collect();
        let [start, end, count] = parts[..] else {
            return Err(form());
        };
        Ok(Self {
            start: parse::number(start)?,
            end: parse::number(end)?,
            count: parse::count(count, &name)?,
            name,
        })
    }

    /// Checks the axis's values as settings of `base`, so that a bad one is
    /// named before any work starts. Every parameter's valid set is an
    /// interval, so the two ends decide for all the values between.
    pub fn check(&self, base: &Params) -> Result<(), ModelError> {
        if state_axis(&self.name).is_some() {
            // Any finite start is a start.
            return Ok(());
        }
        for v in [self.start, self.end] {
            let mut p = *base;
            p.set(&self.name, v)?;
        }
        Ok(())
    }

    /// Value `i` of the axis.
    pub(crate) fn value(&self, i: usize) -> f64 {
        if self.count == 1 {
            return self.start;
        }
        let width = self.end - self.start;
        if width.is_finite() {
            self.start + width * i as f64 / (self.count - 1) as f64
        } else {
            // Ends so far apart that their distance overflows: weighted
            // instead, which stays between them.
            let t = i as f64 / (self.count - 1) as f64;
            self.start * (1.0 - t) + self.end * t
        }
    }

    /// The axis values, evenly spaced and including both ends.
    pub fn values(&self) -> Vec<f64> {
        (0..self.count).map(|i| self.value(i)).collect()
    }
}

impl Axis {
    /// The paper's plane, `count` values a side: fs over [0, 3] (x) and f0
    /// over [2, 5] (y).
    pub(crate) fn paper_plane(count: usize) -> (Axis, Axis) {
        let axis = |name: &str, start, end| Axis {
            name: name.into(),
            start,
            end,
            count,
        };
        (axis("fs", 0.0, 3.0), axis("f0", 2.0, 5.0))
    }
}

/// A 2-D grid over two distinct parameters around a base parameter set.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Grid {
    pub x: Axis,
    pub y: Axis,
    pub base: Params,
}

/// A grid the model cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// Both axes sweep the same parameter.
    #[error("both axes sweep '{0}'; choose two different parameters")]
    SameParameter(String),
    /// A value on the x (`axis` 0) or y (1) axis is out of the model's range.
    #[error("{}: {error}", ["x axis", "y axis"][*axis])]
    Value { axis: usize, error: ModelError },
}

impl Grid {
    pub fn new(x: Axis, y: Axis, base: Params) -> Result<Self, GridError> {
        if x.name == y.name {
            return Err(GridError::SameParameter(x.name));
        }
        let grid = Self { x, y, base };
        for (axis, a) in [&grid.x, &grid.y].into_iter().enumerate() {
            a.check(&grid.base)
                .map_err(|error| GridError::Value { axis, error })?;
        }
        Ok(grid)
    }

    pub(crate) fn len(&self) -> usize {
        self.x.count * self.y.count
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Instance `k`, in row-major order (x fastest): its indices and parameters.
    pub(crate) fn instance(&self, k: usize) -> (usize, usize, Params) {
        let (ix, iy) = (k % self.x.count, k / self.x.count);
        let mut p = self.base;
        for (a, i) in [(&self.x, ix), (&self.y, iy)] {
            if state_axis(&a.name).is_none() {
                // Values were validated in `new`.
                let _ = p.set(&a.name, a.value(i));
            }
        }
        (ix, iy, p)
    }

    /// Instance `k`'s initial state: `x0` with the state axes applied.
    pub(crate) fn x0_of(&self, k: usize, mut x0: [f64; 3]) -> [f64; 3] {
        let (ix, iy) = (k % self.x.count, k / self.x.count);
        for (a, i) in [(&self.x, ix), (&self.y, iy)] {
            if let Some(c) = state_axis(&a.name) {
                x0[c] = a.value(i);
            }
        }
        x0
    }

    /// Whether an axis sweeps the initial state (a basin map).
    pub(crate) fn has_state_axis(&self) -> bool {
        [&self.x, &self.y]
            .iter()
            .any(|a| state_axis(&a.name).is_some())
    }
}
