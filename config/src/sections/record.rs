use std::path::PathBuf;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::validate::{Rule, ensure, within_int};

/// The recorder role: an MCAP of every service of the run, and the run's report files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct RecordConfig {
    /// Run the recorder and write the MCAP [bool].
    pub enabled: bool,
    /// File name of the record inside the run directory [file name].
    pub file: PathBuf,
    /// Record one camera frame in this many; 0 records none [frames].
    pub image_every: u32,
    /// Size of an MCAP chunk; a killed recorder loses at most the chunk it was filling [bytes].
    pub chunk_bytes: u64,
    /// A chunk is also closed and written out at least this often, so a killed recorder loses
    /// at most this much of the run, whatever the chunk size [ms].
    pub flush_ms: u32,
    /// Compression of MCAP chunks [choice].
    pub compression: Compression,
    /// Draw a top-down map of every episode (scene, reference and driven paths, goal radius) [bool].
    pub maps: bool,
}

/// MCAP chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Compression {
    /// Uncompressed chunks.
    None,
    /// Zstandard.
    Zstd,
    /// LZ4 frames.
    Lz4,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            file: "run.mcap".into(),
            image_every: 10,
            chunk_bytes: 1 << 20,
            flush_ms: 1000,
            compression: Compression::Zstd,
            maps: true,
        }
    }
}

impl RecordConfig {
    pub(crate) fn validate(&self) -> Rule {
        let name = self.file.to_string_lossy();
        ensure(
            crate::sections::run::is_file_name(&name),
            "record.file",
            format_args!("{name:?}"),
            "must be a plain file name inside the run directory",
        )?;
        within_int("record.chunk_bytes", self.chunk_bytes, 4096, 1 << 30)?;
        within_int("record.flush_ms", self.flush_ms, 1, u32::MAX)
    }
}
