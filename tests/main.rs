//! The integration tests, as one binary so that the heavy crates (wgpu,
//! parquet, plotters) link once: one module per area, as ripgrep's
//! `tests/tests.rs` does. `common` holds the shared helpers.

mod common;

mod boundary;
mod cli;
mod docs;
mod explore;
mod figures;
mod hardening;
mod layers;
mod layout;
mod lyapunov;
mod matrix;
mod outputs;
mod parity;
mod python;
mod reference;
mod shaders;
mod simt;
mod style;
mod tiles;
