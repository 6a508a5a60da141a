use std::process::ExitCode;

use robovln_config::ConfigError;
use robovln_sim::SimError;
use robovln_sim::sensor::RenderError;

/// Why a command failed, and so which exit status it ends with.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// A bad config file, key or value: exit status 2.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Any other bad input, already naming the file, key or value at fault: exit status 2.
    #[error("{0}")]
    BadInput(String),
    /// The input was fine but the work failed: exit status 1.
    #[error("{0}")]
    Runtime(String),
    /// Stopped by Ctrl-C or SIGTERM: exit status 130, as a shell reports SIGINT.
    #[error("{0}")]
    Interrupted(String),
}

impl CliError {
    /// 2 for bad input, 1 for a runtime failure, 130 when interrupted.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            Self::Config(_) | Self::BadInput(_) => ExitCode::from(2),
            Self::Runtime(_) => ExitCode::from(1),
            Self::Interrupted(_) => ExitCode::from(130),
        }
    }
}

impl From<SimError> for CliError {
    /// Scenes come from the user's files and flags, so what goes wrong with one is bad input.
    fn from(e: SimError) -> Self {
        Self::BadInput(e.to_string())
    }
}

impl From<RenderError> for CliError {
    /// Asking for a renderer that does not exist, or buffers that do not fit, is bad input; a
    /// GPU failing mid-frame is not.
    fn from(e: RenderError) -> Self {
        match e {
            RenderError::Device(_) => Self::Runtime(e.to_string()),
            RenderError::NoAdapter(_) | RenderError::FrameSize { .. } => {
                Self::BadInput(e.to_string())
            }
        }
    }
}
