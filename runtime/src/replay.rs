//! Reading a run's MCAP back: its messages per channel, its config, and the bit-exact replay of
//! its commands through a fresh controller.

use std::collections::BTreeMap;
use std::path::Path;

use mcap::read::{LinearReader, MessageStream, Options};
use mcap::records::Record;
use robovln_config::Config;
use serde_json::Value;

use crate::roles::control::ControlStage;

/// Why a record could not be read or replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file is missing, not an MCAP, or not one robovln wrote.
    #[error("{0}")]
    BadInput(String),
}

/// What a record holds.
#[derive(Debug, Clone, Default)]
pub struct RecordContents {
    /// Decoded JSON messages, per channel, in file order.
    pub channels: BTreeMap<String, Vec<Value>>,
    /// The file was never finished (its recorder was killed): what it holds ends with the last
    /// chunk written out, and the tail after it is lost.
    pub unfinished: bool,
}

/// A record's decoded JSON messages, per channel, in file order. An unfinished record (its
/// recorder was killed) is read up to its last complete chunk, with a warning.
pub fn read_channels(path: &Path) -> Result<BTreeMap<String, Vec<Value>>, ReplayError> {
    read_record(path).map(|r| r.channels)
}

/// [`read_channels`], saying whether the record was finished.
pub fn read_record(path: &Path) -> Result<RecordContents, ReplayError> {
    let (bytes, finished) = load(path)?;
    let mut contents = RecordContents {
        unfinished: !finished,
        ..RecordContents::default()
    };
    // An unfinished file has no closing magic to require.
    let stream = if finished {
        MessageStream::new(&bytes)
    } else {
        MessageStream::new_with_options(&bytes, Options::IgnoreEndMagic.into())
    }
    .map_err(|e| ReplayError::BadInput(format!("{}: not an MCAP file: {e}", path.display())))?;
    for m in stream {
        let m = match m {
            Ok(m) => m,
            Err(e) if !finished => {
                tracing::warn!(
                    "{}: unfinished record (was the recorder killed?): read up to its last \
                     complete chunk; the rest is lost ({e})",
                    path.display()
                );
                break;
            }
            Err(e) => return Err(ReplayError::BadInput(format!("{}: {e}", path.display()))),
        };
        let value: Value = serde_json::from_slice(&m.data).map_err(|e| {
            ReplayError::BadInput(format!(
                "{}: a message on {} is not JSON: {e}",
                path.display(),
                m.channel.topic
            ))
        })?;
        contents
            .channels
            .entry(m.channel.topic.clone())
            .or_default()
            .push(value);
    }
    Ok(contents)
}

/// The file's bytes, and whether it was finished (it ends with the MCAP magic).
fn load(path: &Path) -> Result<(Vec<u8>, bool), ReplayError> {
    let bytes = std::fs::read(path)
        .map_err(|e| ReplayError::BadInput(format!("{}: cannot read: {e}", path.display())))?;
    let finished = bytes.len() > 2 * mcap::MAGIC.len() && bytes.ends_with(mcap::MAGIC);
    Ok((bytes, finished))
}

/// The config a record was made with, from its metadata.
pub fn recorded_config(path: &Path) -> Result<Config, ReplayError> {
    let (bytes, finished) = load(path)?;
    let reader = if finished {
        LinearReader::new(&bytes)
    } else {
        LinearReader::new_with_options(&bytes, Options::IgnoreEndMagic.into())
    }
    .map_err(|e| ReplayError::BadInput(format!("{}: not an MCAP file: {e}", path.display())))?;
    for record in reader {
        let record =
            record.map_err(|e| ReplayError::BadInput(format!("{}: {e}", path.display())))?;
        if let Record::Metadata(m) = record
            && m.name == "robovln.config"
            && let Some(text) = m.metadata.get("config_toml")
        {
            return Config::from_toml(text, "the record's robovln.config").map_err(|e| {
                ReplayError::BadInput(format!("{}: the recorded config: {e}", path.display()))
            });
        }
    }
    Err(ReplayError::BadInput(format!(
        "{}: no robovln.config metadata: not a record robovln wrote",
        path.display()
    )))
}

/// What a replay found.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// Commands compared.
    pub commands: u64,
    /// The first that differed: (episode, tick, recorded `[v, ω, stop]`, replayed).
    pub first_difference: Option<(u64, u64, [f64; 3], [f64; 3])>,
    /// The record was unfinished: the commands up to its last complete chunk were replayed.
    pub unfinished: bool,
}

/// Feeds the recorded observations (with the expert paths of their episodes) to a fresh
/// controller and compares its commands with the recorded ones, bit for bit.
pub fn replay(path: &Path) -> Result<ReplayReport, ReplayError> {
    let cfg = recorded_config(path)?;
    if cfg.run.mode == robovln_config::Mode::Realtime {
        // A real-time controller answers whichever observation is newest at its own deadline,
        // so its commands depend on timing and cannot be replayed bit for bit.
        return Err(ReplayError::BadInput(format!(
            "{}: recorded in real-time mode (run.mode = \"realtime\"); only lockstep records \
             replay bit for bit",
            path.display()
        )));
    }
    if cfg.agent.kind != robovln_config::AgentKind::Expert {
        // The learned low level reads the sub-goals' visual features, which the record leaves
        // out (512 floats a tick), so only the expert's commands can be recomputed from it.
        return Err(ReplayError::BadInput(format!(
            "{}: recorded with agent.kind = {}; replay recomputes the expert's commands only",
            path.display(),
            cfg.agent.kind.name()
        )));
    }
    let RecordContents {
        channels,
        unfinished,
    } = read_record(path)?;
    let empty = Vec::new();
    let paths: BTreeMap<u64, Vec<[f64; 2]>> = channels
        .get("/path/reference")
        .unwrap_or(&empty)
        .iter()
        .filter_map(|m| {
            let id = m["episode_id"].as_u64()?;
            let points = m["poses"]
                .as_array()?
                .iter()
                .filter_map(|p| Some([p["position"]["x"].as_f64()?, p["position"]["y"].as_f64()?]))
                .collect();
            Some((id, points))
        })
        .collect();
    let mut observations = channels.get("/observation").unwrap_or(&empty).as_slice();
    let mut commands = channels.get("/cmd").unwrap_or(&empty).as_slice();
    if unfinished {
        // The lost tail can cut between a tick's observation and its command.
        let n = observations.len().min(commands.len());
        observations = &observations[..n];
        commands = &commands[..n];
    }
    if observations.len() != commands.len() {
        return Err(ReplayError::BadInput(format!(
            "{}: {} observations but {} commands recorded",
            path.display(),
            observations.len(),
            commands.len()
        )));
    }
    let bad = |what: &str| ReplayError::BadInput(format!("{}: {what}", path.display()));
    let mut stage = ControlStage::new(&cfg).map_err(|e| bad(&e.to_string()))?;
    let mut episode = None;
    let mut report = ReplayReport {
        commands: 0,
        first_difference: None,
        unfinished,
    };
    for (o, c) in observations.iter().zip(commands) {
        let id = o["episode_id"]
            .as_u64()
            .ok_or_else(|| bad("an observation without episode_id"))?;
        let tick = o["tick"]
            .as_u64()
            .ok_or_else(|| bad("an observation without tick"))?;
        if episode != Some(id) {
            let p = paths
                .get(&id)
                .ok_or_else(|| bad(&format!("no reference path recorded for episode {id}")))?;
            stage
                .start_episode(id, p)
                .map_err(|e| bad(&e.to_string()))?;
            episode = Some(id);
        }
        let pose: Vec<f64> = o["pose"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(Value::as_f64)
            .collect();
        let [x, y, yaw] = pose[..] else {
            return Err(bad(&format!(
                "episode {id} tick {tick}: a pose is not [x, y, yaw]"
            )));
        };
        let out = stage.tick([x, y, yaw]);
        let replayed = [out.linear, out.angular, f64::from(u8::from(out.stop))];
        let recorded = [
            c["v"].as_f64().unwrap_or(f64::NAN),
            c["omega"].as_f64().unwrap_or(f64::NAN),
            f64::from(u8::from(c["stop"].as_bool().unwrap_or(false))),
        ];
        report.commands += 1;
        let same = replayed
            .iter()
            .zip(&recorded)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        if !same && report.first_difference.is_none() {
            report.first_difference = Some((id, tick, recorded, replayed));
        }
    }
    Ok(report)
}
