//! The integration tests, as one binary so that the heavy crates (wgpu,
//! parquet, plotters) link once: one module per area, as ripgrep's
//! `tests/tests.rs` does. `common` holds the shared helpers.

mod common;

// libtest starts tests in name order, and this one, which builds the
// Python package (a second compile of the library), is the longest by far:
// named to start first. As `python`, started two thirds in, the tests took
// 122 s instead of 115 s on 2 cores.
mod bindings;
mod boundary;
mod cli;
mod disassembly;
mod docs;
mod explore;
mod figures;
mod golden;
mod hardening;
mod layers;
mod layout;
mod lyapunov;
mod matrix;
mod models;
mod outputs;
mod parity;
mod reference;
mod server;
mod shaders;
mod simt;
mod style;
mod tiles;
