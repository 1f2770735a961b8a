//! slidemap: dense sliding-bifurcation maps of a Filippov relative rotation
//! system with backlash and dry friction, integrated as one GPU thread (or
//! one CPU SIMD lane) per parameter instance, and checked against an
//! adaptive, event-located reference integrator.

pub mod bifurcation;
pub mod boundary;
pub mod dataset;
pub mod disk;
pub mod ensemble;
pub mod export;
pub mod fields;
pub mod map;
pub mod model;
pub mod observe;
pub mod output;
pub mod paper;
pub mod parse;
pub mod plot;
pub mod real;
pub mod reference;
pub mod size;
pub mod spectrum;
pub mod sweep;
pub mod taylor;
pub mod tiles;
pub mod trace;
pub mod validate;
