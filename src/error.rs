//! The library's one error type: every typed error of the layers below,
//! and the studies' own. Messages name values and limits; a setting is
//! named in backticks by its name in a study's configuration (`window`,
//! `steps_per_period`, `set fs`), which each front end spells its own way
//! (the command line as its flag, `--window`).

use crate::core::grid::GridError;
use crate::core::model::ModelError;
use crate::core::parse::ParseError;
use crate::core::size::SizeError;
use crate::core::system::file::ModelFileError;
use crate::ensemble::BackendError;
use crate::io::dataset::ReadError;
use crate::io::disk::DiskError;
use crate::io::export::WriteError;
use crate::io::output::OutputError;
use crate::io::tiles::{ShardError, TileError};
use crate::reference::ReferenceError;

/// Why a study could not run, or stopped.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter the model cannot take.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A model file that cannot be read as a model.
    #[error(transparent)]
    ModelFile(#[from] ModelFileError),
    /// Text that is not of its form.
    #[error(transparent)]
    Parse(#[from] ParseError),
    /// Work too large to run.
    #[error(transparent)]
    Size(#[from] SizeError),
    /// A grid the model cannot run.
    #[error(transparent)]
    Grid(#[from] GridError),
    /// The reference integrator gave up.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// The reference integrator gave up on one of a study's runs.
    #[error("the reference run at {at}: {source}")]
    ReferenceAt {
        at: String,
        #[source]
        source: ReferenceError,
    },
    /// The backend cannot run, or failed.
    #[error(transparent)]
    Backend(#[from] BackendError),
    /// A file from disk that cannot be read as what it should be.
    #[error(transparent)]
    Disk(#[from] DiskError),
    /// A table that cannot be read back.
    #[error("{path} cannot be read: {why}", why = .why.0)]
    Read { path: String, why: ReadError },
    /// A file or folder that could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// An output folder that cannot be used.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// A tiled folder that cannot be used or merged.
    #[error(transparent)]
    Tile(#[from] TileError),
    /// A shard that cannot be.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// A setting whose value the study cannot take.
    #[error("`{setting}` {value} {why}")]
    Setting {
        setting: &'static str,
        value: String,
        why: String,
    },
    /// Two settings that do not go together.
    #[error("{0}")]
    Conflict(String),
}

impl Error {
    /// A setting whose value is refused.
    pub(crate) fn setting(
        setting: &'static str,
        value: impl ToString,
        why: impl Into<String>,
    ) -> Self {
        Error::Setting {
            setting,
            value: value.to_string(),
            why: why.into(),
        }
    }

    /// Whether the study stopped because its watcher asked it to.
    pub fn cancelled(&self) -> bool {
        matches!(self, Error::Backend(BackendError::Cancelled))
    }
}

/// `message` with each setting it names in backticks (`window`,
/// `set fs`) spelt by `spell` the way a front end names it (a flag, a
/// keyword); where `spell` gives `None` the backticked text stays.
pub fn respell(message: &str, spell: impl Fn(&str) -> Option<String>) -> String {
    let mut out = String::new();
    let mut rest = message;
    while let Some(i) = rest.find('`') {
        out.push_str(&rest[..i]);
        let after = &rest[i + 1..];
        let Some(j) = after.find('`') else {
            out.push_str(&rest[i..]);
            return out;
        };
        match spell(&after[..j]) {
            Some(name) => out.push_str(&name),
            None => out.push_str(&rest[i..i + j + 2]),
        }
        rest = &after[j + 1..];
    }
    out.push_str(rest);
    out
}

/// The library's results.
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::respell;

    #[test]
    fn respell_spells_each_backticked_setting_and_keeps_the_rest() {
        let upper = |name: &str| (name != "keep").then(|| name.to_uppercase());
        assert_eq!(
            respell("`window` -1 and `set fs`=2", upper),
            "WINDOW -1 and SET FS=2"
        );
        assert_eq!(respell("a `keep` b", upper), "a `keep` b");
        assert_eq!(respell("an odd ` tick", upper), "an odd ` tick");
        assert_eq!(respell("", upper), "");
    }
}
