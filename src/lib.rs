//! slidemap: dense sliding-bifurcation maps of a Filippov relative rotation
//! system with backlash and dry friction, integrated as one GPU thread (or
//! one CPU SIMD lane) per parameter instance, and checked against an
//! adaptive, event-located reference integrator.

pub mod core;
pub mod ensemble;
pub mod error;
pub mod io;
pub mod reference;
pub mod study;

pub use error::{Error, Result};
