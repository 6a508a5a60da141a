use std::path::PathBuf;

use clap::Args;
use robovln_config::{Config, Override};

use super::CliError;

/// Where a command's config comes from: the defaults, then `--config`, then `--set`.
#[derive(Debug, Clone, Default, Args)]
pub struct ConfigSource {
    /// Config file read over the built-in defaults; it needs only the keys it changes.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one key over the file, such as `--set timing.rate_hz=60` or
    /// `--set timing.cpu_affinity=[1]`; repeatable, later ones win.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl ConfigSource {
    /// The effective config, with `flags` (from a command's own options, such as `--mode`)
    /// applied after `--set`.
    pub fn load(&self, flags: Vec<Override>) -> Result<Config, CliError> {
        let mut overrides = self
            .set
            .iter()
            .map(|s| Override::parse_assignment(s))
            .collect::<Result<Vec<_>, _>>()?;
        overrides.extend(flags);
        Ok(Config::load(self.config.as_deref(), &overrides)?)
    }
}
