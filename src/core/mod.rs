//! The lowest layer: the model and everything every integrator shares,
//! knowing nothing of integrators, files or front ends. The precision
//! trait, the field table, the paper's model and its Filippov rules, axes
//! and grids, the one place that sizes work, the text forms users type,
//! the observables with their tally, the Lyapunov spectrum's pieces, and
//! the user's own Filippov system read from a model file (`system`).

pub mod fields;
pub mod grid;
pub(crate) mod lanes;
pub mod model;
pub mod observe;
pub mod parse;
pub mod progress;
pub mod real;
pub mod size;
pub mod spectrum;
pub mod system;
