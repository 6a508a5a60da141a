//! `robovln policy`: checks on policy weights.

use std::path::PathBuf;

use clap::Subcommand;
use robovln_policy::rt::low_level::LowLevelPolicy;
use robovln_policy::rt::reference;
use robovln_policy::rt::weights::{TensorFile, WeightsError};

use super::{CliError, output};

/// The largest output difference `verify` accepts.
const TOLERANCE: f32 = 1e-5;

#[derive(Debug, Subcommand)]
pub enum PolicyCommand {
    /// Run a reference sequence through low-level weights and compare with what another
    /// implementation (PyTorch, candle) produced from the same weights.
    ///
    /// REFERENCE is safetensors with inputs_rgb [T, F_rgb], inputs_depth [T, F_depth], subgoals
    /// [T] (int64), prev_actions [T, 2] and the expected actions [T, 2] and stop_probs [T],
    /// from a zero initial state. Prints the largest absolute error; exits 0 under 1e-5, 1 above.
    Verify {
        /// The low-level policy's weights (safetensors, PyTorch state-dict names).
        weights: PathBuf,
        /// The reference sequence.
        reference: PathBuf,
    },
}

fn bad(e: WeightsError) -> CliError {
    CliError::BadInput(e.to_string())
}

pub fn run(cmd: PolicyCommand) -> Result<(), CliError> {
    match cmd {
        PolicyCommand::Verify { weights, reference } => {
            let policy = LowLevelPolicy::load(&weights).map_err(bad)?;
            let file = TensorFile::read_allowing_integers(&reference).map_err(bad)?;
            let result = reference::check(&policy, &file).map_err(bad)?;
            let line = format!(
                "max abs error {:.3e} over {} steps (actions {:.3e}, stop {:.3e}); tolerance {TOLERANCE:.0e}\n",
                result.max_error(),
                result.steps,
                result.max_action_error,
                result.max_stop_error
            );
            output::stdout(&line)?;
            if result.max_error() < TOLERANCE {
                Ok(())
            } else {
                Err(CliError::Runtime(format!(
                    "{}: outputs differ from {} by {:.3e}, above {TOLERANCE:.0e}",
                    weights.display(),
                    reference.display(),
                    result.max_error()
                )))
            }
        }
    }
}
