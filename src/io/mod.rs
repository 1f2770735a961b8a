//! Files and folders: what is at a path, atomic files and tables, Parquet,
//! figures, output folders that know their owner, a map's table, and the
//! tiles of a sweep on disk. Above the integrators (a record names its
//! backend), below the studies.

pub(crate) mod arrow_schema;
pub mod dataset;
pub mod disk;
pub mod export;
pub mod output;
pub(crate) mod plot;
pub(crate) mod process;
pub mod style;
pub mod table;
pub mod tiles;
