use std::path::PathBuf;

use clap::Subcommand;
use robovln_config::DEFAULT_TOML;

use super::{CliError, ConfigSource, output};

#[derive(Debug, Subcommand)]
pub enum ConfigCommand {
    /// Print the embedded default config: every key with its default, unit and meaning.
    ///
    /// The output is `configs/default.toml`; copy it and keep the keys you change.
    Default,
    /// Validate a config file over the defaults and print the SHA-256 hash of the effective
    /// config, as `HASH  FILE`.
    ///
    /// Unknown keys, wrong types, out-of-range values and broken cross-field rules exit with
    /// status 2 and one line naming the file, the key path and the line.
    Check {
        /// The config file to check.
        file: PathBuf,
        /// Overrides applied over the file before checking, such as `--set timing.rate_hz=60`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print one JSON object: `{"file", "hash", "valid"}`.
        #[arg(long)]
        json: bool,
    },
    /// Print the effective config, every key written out: the defaults, then --config, then
    /// --set.
    Show {
        #[command(flatten)]
        source: ConfigSource,
    },
}

pub fn run(cmd: ConfigCommand) -> Result<(), CliError> {
    match cmd {
        ConfigCommand::Default => output::stdout(DEFAULT_TOML),
        ConfigCommand::Check { file, set, json } => {
            let source = ConfigSource {
                config: Some(file.clone()),
                set,
            };
            let hash = source.load(Vec::new())?.hash();
            tracing::debug!(file = %file.display(), %hash, "config is valid");
            if json {
                output::json(&serde_json::json!({
                    "file": file.display().to_string(),
                    "hash": hash.to_string(),
                    "valid": true,
                }))
            } else {
                output::stdout(&format!("{hash}  {}\n", file.display()))
            }
        }
        ConfigCommand::Show { source } => {
            let config = source.load(Vec::new())?;
            output::stdout(&format!(
                "# effective config, sha256 {}\n{}",
                config.hash(),
                config.to_canonical_toml()
            ))
        }
    }
}
