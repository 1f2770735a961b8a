//! slidemap: dense sliding-bifurcation maps of a Filippov relative rotation
//! system with backlash and dry friction, integrated as one GPU thread (or
//! one CPU SIMD lane) per parameter instance, and checked against an
//! adaptive, event-located reference integrator. Any other Filippov system
//! with one switching surface runs from a model file
//! ([`core::system::System`]), its derivatives and saltation matrices
//! derived from it.
//!
//! The library is in layers, each knowing only those below it: [`core`]
//! (the model and what every integrator shares), [`reference`](mod@reference) (the
//! adaptive event-located integrator), [`ensemble`] (the fixed-step
//! backends: CPU SIMD lanes and WGSL threads), [`io`] (files and folders)
//! and [`study`], one per command of the `slidemap` binary. Each study
//! takes a configuration and a [`Progress`] watcher, and gives back a
//! typed report or an [`Error`]:
//!
//! ```
//! use slidemap::{Axis, Silent, SweepConfig};
//!
//! let out = tempfile::tempdir()?;
//! let mut config = SweepConfig {
//!     x: Axis::parse("fs=1:2:4")?,
//!     y: Axis::parse("f0=2:3:3")?,
//!     out: out.path().join("map"),
//!     ..Default::default()
//! };
//! config.ensemble.times.transient = 6.0;
//! config.ensemble.times.window = 3.0;
//! let report = slidemap::sweep(&config, &Silent)?;
//! let map = report.map.expect("a whole map");
//! assert_eq!(map.instances, 12);
//! assert!(out.path().join("map/map.parquet").is_file());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! A trace runs the reference integrator on one instance:
//!
//! ```
//! use slidemap::{Silent, TraceConfig};
//!
//! let out = tempfile::tempdir()?;
//! let mut config = TraceConfig {
//!     out: out.path().join("trace"),
//!     ..Default::default()
//! };
//! config.model.set.push(("fs".into(), 2.5));
//! let report = slidemap::trace(&config, &Silent)?;
//! assert_eq!(report.observables.regime, slidemap::Regime::Stick);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod core;
pub mod ensemble;
pub mod error;
#[cfg(feature = "explore")]
pub mod explore;
pub mod io;
pub mod reference;
pub mod study;

pub use crate::core::grid::{Axis, Grid};
pub use crate::core::model::{Backlash, Params};
pub use crate::core::observe::{Horizon, Observables, Regime};
pub use crate::core::progress::{Callback, Progress, Silent};
pub use crate::ensemble::gpu::AdapterChoice;
pub use crate::ensemble::{Backend, BackendChoice, Precision};
pub use crate::error::{Error, Result};
pub use crate::io::export::VERSION;
pub use crate::io::style::{FigureFormat, FigureStyle};
pub use crate::io::table::{MapTable, Values};
pub use crate::io::tiles::MapConfig;
pub use crate::study::bench::{run as bench, BenchConfig, BenchReport};
pub use crate::study::bifurcation::{run as bifurcation, BifurcationConfig, BifurcationReport};
pub use crate::study::boundary::{run as boundary, Along, BoundaryConfig, BoundaryReport};
pub use crate::study::paper::{run as reproduce, ReproduceConfig, Reproduction};
pub use crate::study::setup::{Device, Ensemble, Model, Scheme, Times};
pub use crate::study::sweep::{
    compute as sweep_in_memory, merge, open as open_map, run as sweep, ComputedMap, MergeReport,
    SweepConfig, SweepReport,
};
pub use crate::study::trace::{run as trace, TraceConfig, TraceReport};
pub use crate::study::validate::{run as validate, ValidateConfig, ValidateReport};
