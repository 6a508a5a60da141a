//! Fixed capacities. Shared-memory messages and fixed-size buffers are sized from these at compile
//! time, so a config that asks for more is refused at load time instead of reallocating mid-run.

/// Largest sensor width an `Observation` can carry [px].
pub const SENSOR_MAX_WIDTH: u32 = 256;
/// Largest sensor height an `Observation` can carry [px].
pub const SENSOR_MAX_HEIGHT: u32 = 256;
/// Most instruction tokens an episode message carries (VLN-CE pads instructions to 200) [tokens].
pub const INSTRUCTION_MAX_TOKENS: u32 = 200;
/// Most points in a reference path held by the feedback controller [points].
pub const PATH_MAX_POINTS: u32 = 512;
/// Longest `ipc.domain` prefix, leaving room for the service names under it [bytes].
pub const DOMAIN_MAX_LEN: usize = 64;
