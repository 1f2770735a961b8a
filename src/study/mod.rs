//! The studies, one per command: what runs, on which integrator, and
//! what it writes. The top layer of the library; the front ends (the CLI,
//! Python) call it and add nothing of their own.

pub mod bench;
pub mod bifurcation;
pub mod boundary;
pub mod defaults;
pub mod map;
pub mod model;
pub mod model_map;
pub mod paper;
pub mod setup;
pub mod summary;
pub mod sweep;
pub mod trace;
pub mod validate;
