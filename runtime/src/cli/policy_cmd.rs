//! `robovln policy`: checks on policy weights, and their storage precision.

use std::path::{Path, PathBuf};

use clap::{Subcommand, ValueEnum};
use robovln_policy::rt::low_level::LowLevelPolicy;
use robovln_policy::rt::reference;
use robovln_policy::rt::weights::{Storage, TensorFile, WeightsError};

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
    /// Rewrite a weights file with its float tensors stored in another precision: f16 halves
    /// a file, for a high level that would not fit its size budget in f32.
    ///
    /// Every reader widens f16 back to f32 and computes in f32, so the copy loads wherever the
    /// original does; only its values change, each rounded once to the nearest f16. Prints the
    /// sizes and the largest rounding error, and the tensor it is in. Metadata, integer
    /// tensors and names are kept. A value past f16's range (±65504) exits 2 naming it.
    Store {
        /// The weights file to read (safetensors; f32, f16 or bf16).
        weights: PathBuf,
        /// How to store the float tensors.
        #[arg(long, value_enum)]
        dtype: StorageArg,
        /// Where to write the copy (written whole, then renamed into place; may be WEIGHTS).
        #[arg(long)]
        out: PathBuf,
    },
}

/// `--dtype` of `policy store`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum StorageArg {
    /// 4 bytes a value, as training writes.
    F32,
    /// 2 bytes a value, about three significant digits.
    F16,
}

impl From<StorageArg> for Storage {
    fn from(s: StorageArg) -> Self {
        match s {
            StorageArg::F32 => Self::F32,
            StorageArg::F16 => Self::F16,
        }
    }
}

fn bad(e: WeightsError) -> CliError {
    CliError::BadInput(e.to_string())
}

pub fn run(cmd: PolicyCommand) -> Result<(), CliError> {
    match cmd {
        PolicyCommand::Store {
            weights,
            dtype,
            out,
        } => store(&weights, dtype.into(), &out),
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

/// `policy store`: `weights` rewritten to `out` as `storage` says, with what the rounding did.
fn store(weights: &Path, storage: Storage, out: &Path) -> Result<(), CliError> {
    let file = TensorFile::read_allowing_integers(weights).map_err(bad)?;
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy())
        .unwrap_or_default();
    let tmp = out.with_file_name(format!(".{name}.partial"));
    file.write_as(&tmp, storage).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        bad(e)
    })?;
    std::fs::rename(&tmp, out)
        .map_err(|e| CliError::Runtime(format!("{}: cannot write: {e}", out.display())))?;
    let stored = TensorFile::read_allowing_integers(out).map_err(bad)?;
    let (error, at) = largest_change(&file, &stored);
    let size = |p: &Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    output::stdout(&format!(
        "{}: {} tensors, {:.2} MB (from {:.2} MB); largest rounding error {error:.3e}{}\n",
        out.display(),
        stored.tensors.len() + stored.integers.len(),
        size(out) as f64 / 1e6,
        size(weights) as f64 / 1e6,
        at.map(|n| format!(", in {n}")).unwrap_or_default(),
    ))
}

/// The largest absolute difference between the two files' float values, and its tensor.
fn largest_change<'a>(a: &'a TensorFile, b: &TensorFile) -> (f32, Option<&'a str>) {
    let mut worst = (0.0_f32, None);
    for (name, t) in &a.tensors {
        let Some(u) = b.tensors.get(name) else {
            continue;
        };
        for (x, y) in t.values.iter().zip(&u.values) {
            let d = (x - y).abs();
            if d > worst.0 {
                worst = (d, Some(name.as_str()));
            }
        }
    }
    worst
}
