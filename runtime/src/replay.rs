//! Reading a run's MCAP back: its messages per channel, its config, and the bit-exact replay of
//! its commands through a fresh controller.

use std::collections::BTreeMap;
use std::path::Path;

use mcap::read::{LinearReader, MessageStream};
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

/// A record's decoded JSON messages, per channel, in file order.
pub fn read_channels(path: &Path) -> Result<BTreeMap<String, Vec<Value>>, ReplayError> {
    let bytes = std::fs::read(path)
        .map_err(|e| ReplayError::BadInput(format!("{}: cannot read: {e}", path.display())))?;
    let mut channels: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    let stream = MessageStream::new(&bytes)
        .map_err(|e| ReplayError::BadInput(format!("{}: not an MCAP file: {e}", path.display())))?;
    for m in stream {
        let m = m.map_err(|e| ReplayError::BadInput(format!("{}: {e}", path.display())))?;
        let value: Value = serde_json::from_slice(&m.data).map_err(|e| {
            ReplayError::BadInput(format!(
                "{}: a message on {} is not JSON: {e}",
                path.display(),
                m.channel.topic
            ))
        })?;
        channels
            .entry(m.channel.topic.clone())
            .or_default()
            .push(value);
    }
    Ok(channels)
}

/// The config a record was made with, from its metadata.
pub fn recorded_config(path: &Path) -> Result<Config, ReplayError> {
    let bytes = std::fs::read(path)
        .map_err(|e| ReplayError::BadInput(format!("{}: cannot read: {e}", path.display())))?;
    let reader = LinearReader::new(&bytes)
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
    let channels = read_channels(path)?;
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
    let observations = channels.get("/observation").unwrap_or(&empty);
    let commands = channels.get("/cmd").unwrap_or(&empty);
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
