//! Reading a run's MCAP back: its messages per channel, its config, and the bit-exact replay of
//! its commands through a fresh controller.

use std::collections::BTreeMap;
use std::path::Path;

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;
use mcap::read::{LinearReader, MessageStream, Options};
use mcap::records::Record;
use robovln_config::{AgentKind, Config};
use serde_json::Value;

use crate::msg::{self, SubGoal};
use crate::roles::control::{ControlStage, Goal};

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

/// Feeds the recorded observations and sub-goals (with the expert paths of their episodes) to
/// a fresh controller and compares its commands with the recorded ones, bit for bit. A learned
/// low level reads each sub-goal's recorded visual features, and a flat agent's command its
/// recorded raw (v, ω, stop), so every agent's controller replays; the reasoner does not run.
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
    let subgoals =
        recorded_subgoals(channels.get("/subgoal").unwrap_or(&empty)).map_err(|e| bad(&e))?;
    let reads_subgoals = cfg.agent.kind != AgentKind::Expert;
    let needs_direct = cfg.agent.kind.is_flat();
    let needs_features = reads_subgoals && !needs_direct;
    let period = u64::from(cfg.agent.reasoner_period.max(1));
    // A learned low level loads its weights from the recorded agent.weights_dir; its error
    // names the file.
    let mut stage = ControlStage::new(&cfg).map_err(|e| bad(&e.to_string()))?;
    let mut goal: Option<Goal> = None;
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
        // As the lockstep loop does: a fresh sub-goal on the reasoner's ticks, held between.
        if tick.is_multiple_of(period) {
            goal = match subgoals.get(&(id, tick)) {
                Some(g) if needs_features && g.feature_len == 0 => {
                    return Err(bad(&format!(
                        "episode {id} tick {tick}: the sub-goal holds no visual features, which \
                         the {} low level reads (a record from before they were kept; record \
                         the run again)",
                        cfg.agent.kind.name()
                    )));
                }
                Some(g) if needs_direct && g.has_direct == 0 => {
                    return Err(bad(&format!(
                        "episode {id} tick {tick}: the sub-goal holds no direct command, which \
                         the {} agent sends (a record from before they were kept; record the \
                         run again)",
                        cfg.agent.kind.name()
                    )));
                }
                Some(g) => Some(Goal::of(g)),
                None if reads_subgoals => {
                    return Err(bad(&format!(
                        "episode {id} tick {tick}: no sub-goal recorded for agent.kind = {}",
                        cfg.agent.kind.name()
                    )));
                }
                None => None,
            };
        }
        let raw = stage.policy([x, y, yaw], goal.as_ref());
        let out = stage.safety(raw, true);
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

/// The recorded sub-goals by (episode, tick), as the controller received them.
fn recorded_subgoals(messages: &[Value]) -> Result<BTreeMap<(u64, u64), SubGoal>, String> {
    let mut out = BTreeMap::new();
    for m in messages {
        let (Some(id), Some(tick)) = (m["episode_id"].as_u64(), m["tick"].as_u64()) else {
            return Err("a sub-goal without episode_id or tick".into());
        };
        let at = |what: &str| format!("episode {id} tick {tick}: the sub-goal's {what}");
        let mut g = SubGoal {
            version: msg::VERSION,
            subgoal: m["subgoal"]
                .as_u64()
                .and_then(|s| u32::try_from(s).ok())
                .ok_or_else(|| at("label is missing"))?,
            episode_id: id,
            tick,
            stamp_ns: 0,
            probabilities: [0.0; 4],
            has_direct: 0,
            feature_len: 0,
            direct: [0.0; 3],
            features: [0.0; msg::MAX_FEATURES],
        };
        for (p, v) in g
            .probabilities
            .iter_mut()
            .zip(m["probabilities"].as_array().into_iter().flatten())
        {
            *p = v
                .as_f64()
                .ok_or_else(|| at("probabilities are not numbers"))? as f32;
        }
        if let Some(direct) = m.get("direct") {
            let d: Vec<f64> = direct
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(Value::as_f64)
                .collect();
            g.direct = d[..]
                .try_into()
                .map_err(|_| at("direct command is not [v, ω, stop]"))?;
            g.has_direct = 1;
        }
        if let Some(data) = m["features_f32le"].as_str() {
            let bytes = BASE64
                .decode(data)
                .map_err(|e| at(&format!("features: {e}")))?;
            if bytes.len() % 4 != 0 || bytes.len() / 4 > msg::MAX_FEATURES {
                return Err(at(&format!("features are {} bytes", bytes.len())));
            }
            for (f, b) in g.features.iter_mut().zip(bytes.chunks_exact(4)) {
                *f = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            }
            g.feature_len = (bytes.len() / 4) as u32;
        }
        out.insert((id, tick), g);
    }
    Ok(out)
}
