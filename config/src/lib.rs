//! robovln-config: one [`Config`] root holding every setting of robovln, with its default, its
//! unit, its validation and a stable hash of its effective value.
//!
//! A config file only needs the keys it changes; what it leaves out keeps the default. Loading
//! layers the defaults, then the file, then command-line overrides ([`Config::load`]), refuses
//! unknown keys and wrong types, and validates ranges and cross-field rules. Every error names the
//! file, the dotted key path and, where the file holds the key, the line.

pub mod capacity;
mod docs;
mod error;
mod hash;
mod load;
pub mod sections;
mod validate;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

pub use docs::{default_toml, reference_markdown};
pub use error::{ConfigError, Location};
pub use hash::ConfigHash;
pub use load::Override;
pub use sections::agent::{AgentConfig, AgentKind, Profile, RgbEncoder, TextEncoder};
pub use sections::controller::ControllerConfig;
pub use sections::dataset::DatasetConfig;
pub use sections::eval::EvalConfig;
pub use sections::ipc::IpcConfig;
pub use sections::record::{Compression, RecordConfig};
pub use sections::robot::RobotConfig;
pub use sections::run::{Mode, RunConfig};
pub use sections::scene::{FurnitureModels, SceneConfig};
pub use sections::sensor::{Renderer, SensorConfig, WgpuBackend};
pub use sections::timing::{BudgetConfig, OverrunPolicy, TimingConfig};
pub use sections::train::TrainConfig;
pub use validate::Invalid;

/// The embedded default config, `configs/default.toml`. It is generated from this crate's doc
/// comments and defaults ([`default_toml`]), and a test keeps the two identical.
pub const DEFAULT_TOML: &str = include_str!("../../configs/default.toml");

/// robovln configuration file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// What to run, with which seed, and where its outputs go.
    pub run: RunConfig,
    /// The robot body, its camera mount and its velocity limits.
    pub robot: RobotConfig,
    /// The RGB-D camera and its renderer.
    pub sensor: SensorConfig,
    /// Procedural apartments and navigability.
    pub scene: SceneConfig,
    /// The benchmark and its expert filter.
    pub dataset: DatasetConfig,
    /// The agent that drives.
    pub agent: AgentConfig,
    /// The feedback controller and the safety stage.
    pub controller: ControllerConfig,
    /// The control loop's clock, limits and latency budgets.
    pub timing: TimingConfig,
    /// Shared-memory IPC between the roles.
    pub ipc: IpcConfig,
    /// The recorder and the run's report files.
    pub record: RecordConfig,
    /// Imitation learning.
    pub train: TrainConfig,
    /// Episode length and metric thresholds.
    pub eval: EvalConfig,
}

impl Config {
    /// Checks every range and cross-field rule; the first broken one is returned.
    pub fn validate(&self) -> Result<(), Invalid> {
        self.run.validate()?;
        self.robot.validate()?;
        self.sensor.validate()?;
        self.scene
            .validate(self.robot.radius_m, self.robot.height_m)?;
        self.dataset.validate()?;
        self.agent.validate()?;
        self.controller.validate()?;
        // 0 leaves the period to the weights; the runtime checks again once it has read them.
        self.timing.validate(self.agent.reasoner_period.max(1))?;
        self.ipc.validate()?;
        self.record.validate()?;
        self.train.validate()?;
        self.eval.validate()
    }
}
