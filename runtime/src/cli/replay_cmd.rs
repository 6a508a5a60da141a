//! `robovln replay RUN.mcap`.

use std::path::PathBuf;

use clap::Args;

use super::{CliError, output};
use crate::replay::{ReplayError, replay};

/// `robovln replay`.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// The record of a run, such as runs/default/run.mcap.
    pub record: PathBuf,
}

impl From<ReplayError> for CliError {
    fn from(e: ReplayError) -> Self {
        match e {
            ReplayError::BadInput(m) => Self::BadInput(m),
        }
    }
}

/// Exit 0 when every command is bit-identical, 1 at the first that is not.
pub fn run(args: ReplayArgs) -> Result<(), CliError> {
    let r = replay(&args.record)?;
    match r.first_difference {
        None => output::stdout(&format!(
            "{}: {} commands replayed, every one bit-identical{}\n",
            args.record.display(),
            r.commands,
            if r.unfinished {
                " (an unfinished record: up to its last complete chunk)"
            } else {
                ""
            }
        )),
        Some((episode, tick, recorded, replayed)) => Err(CliError::Runtime(format!(
            "{}: episode {episode} tick {tick}: recorded [v, ω, stop] = {recorded:?}, replayed \
             {replayed:?} ({} commands compared)",
            args.record.display(),
            r.commands
        ))),
    }
}
