//! The VLN-CE / Robo-VLN files: `{split}.json.gz` with `episodes[]` and `instruction_vocab`,
//! and `{split}_gt.json.gz` with the dense expert ground truth per episode id. Coordinates in
//! the files are y-up; [`habitat`] converts them, exactly both ways.
//!
//! Reading tolerates keys it does not know, so a file of the published VLN-CE layout loads as
//! it is. A missing key or a wrong type is reported with the episode id and the key's path.

use std::io::{Read, Write};
use std::path::Path;

use flate2::Compression;
use flate2::read::GzDecoder;
use flate2::write::GzEncoder;
use serde::Deserialize;
use serde_json::{Map, Value, json};

use super::vocab::{PAD, PAD_WORD, UNK, UNK_WORD, Vocabulary};
use super::{Episode, GroundTruth, GroundTruthActions};
use crate::SimError;
use crate::scene::habitat::{from_y_up, to_y_up};

/// What a split file holds.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeFile {
    /// The episodes, in file order.
    pub episodes: Vec<Episode>,
    /// The vocabulary the instruction tokens index, when the file carries one.
    pub vocabulary: Option<Vocabulary>,
}

/// Writes a split file, gzip-compressed when the name ends in `.gz`.
pub fn write_episodes(path: &Path, file: &EpisodeFile) -> Result<(), SimError> {
    let episodes: Vec<Value> = file.episodes.iter().map(episode_json).collect();
    let mut root = Map::new();
    root.insert("episodes".into(), Value::Array(episodes));
    if let Some(v) = &file.vocabulary {
        root.insert("instruction_vocab".into(), vocab_json(v));
    }
    write_json(path, &Value::Object(root))
}

/// Reads a split file (gzip or plain JSON).
pub fn read_episodes(path: &Path) -> Result<EpisodeFile, SimError> {
    let root = read_json(path)?;
    let Some(list) = root.get("episodes") else {
        return Err(SimError::format(path, "missing key `episodes`"));
    };
    let Some(list) = list.as_array() else {
        return Err(SimError::format(path, "key `episodes` must be an array"));
    };
    let episodes = list
        .iter()
        .enumerate()
        .map(|(i, v)| parse_episode(path, i, v))
        .collect::<Result<Vec<_>, _>>()?;
    let vocabulary = match root.get("instruction_vocab") {
        None | Some(Value::Null) => None,
        Some(v) => Some(parse_vocab(path, v)?),
    };
    Ok(EpisodeFile {
        episodes,
        vocabulary,
    })
}

/// Writes a ground-truth file: one entry per episode id, in the order given.
pub fn write_ground_truth(path: &Path, truth: &[(u64, GroundTruth)]) -> Result<(), SimError> {
    let mut root = Map::new();
    for (id, gt) in truth {
        let actions = match &gt.actions {
            GroundTruthActions::Velocity(a) => json!(a),
            GroundTruthActions::Discrete(a) => json!(a),
        };
        let locations: Vec<[f64; 3]> = gt.locations.iter().map(to_y_up).collect();
        root.insert(
            id.to_string(),
            json!({
                "locations": locations,
                "actions": actions,
                "forward_steps": gt.forward_steps,
            }),
        );
    }
    write_json(path, &Value::Object(root))
}

/// Reads a ground-truth file, in file order.
pub fn read_ground_truth(path: &Path) -> Result<Vec<(u64, GroundTruth)>, SimError> {
    #[derive(Deserialize)]
    struct Raw {
        locations: Vec<[f64; 3]>,
        actions: RawActions,
        forward_steps: u64,
    }
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum RawActions {
        Velocity(Vec<[f64; 2]>),
        Discrete(Vec<i64>),
    }
    let root = read_json(path)?;
    let Some(entries) = root.as_object() else {
        return Err(SimError::format(
            path,
            "a ground-truth file must be an object keyed by episode id",
        ));
    };
    entries
        .iter()
        .map(|(key, v)| {
            let id: u64 = key
                .parse()
                .map_err(|_| SimError::format(path, format!("key {key:?} is not an episode id")))?;
            let raw: Raw = serde_path_to_error::deserialize(v)
                .map_err(|e| SimError::format(path, describe(Some(id), None, &e)))?;
            let actions = match raw.actions {
                RawActions::Velocity(a) => GroundTruthActions::Velocity(a),
                RawActions::Discrete(a) => GroundTruthActions::Discrete(a),
            };
            Ok((
                id,
                GroundTruth {
                    locations: raw.locations.into_iter().map(from_y_up).collect(),
                    actions,
                    forward_steps: raw.forward_steps,
                },
            ))
        })
        .collect()
}

fn episode_json(e: &Episode) -> Value {
    let path: Vec<[f64; 3]> = e.reference_path.iter().map(to_y_up).collect();
    json!({
        "episode_id": e.episode_id,
        "trajectory_id": e.trajectory_id,
        "scene_id": e.scene_id,
        "start_position": to_y_up(&e.start_position),
        "start_rotation": e.start_rotation,
        "info": {"geodesic_distance": e.geodesic_distance},
        "goals": [{"position": to_y_up(&e.goal_position), "radius": e.goal_radius}],
        "instruction": {
            "instruction_text": e.instruction_text,
            "instruction_tokens": e.instruction_tokens,
        },
        "reference_path": path,
    })
}

#[derive(Deserialize)]
struct RawEpisode {
    episode_id: u64,
    trajectory_id: u64,
    scene_id: String,
    start_position: [f64; 3],
    start_rotation: [f64; 4],
    info: RawInfo,
    goals: Vec<RawGoal>,
    instruction: RawInstruction,
    reference_path: Vec<[f64; 3]>,
}

#[derive(Deserialize)]
struct RawInfo {
    geodesic_distance: f64,
}

#[derive(Deserialize)]
struct RawGoal {
    position: [f64; 3],
    radius: f64,
}

#[derive(Deserialize)]
struct RawInstruction {
    instruction_text: String,
    instruction_tokens: Vec<u32>,
}

fn parse_episode(path: &Path, index: usize, v: &Value) -> Result<Episode, SimError> {
    let id = v.get("episode_id").and_then(Value::as_u64);
    let raw: RawEpisode = serde_path_to_error::deserialize(v)
        .map_err(|e| SimError::format(path, describe(id, Some(index), &e)))?;
    let Some(goal) = raw.goals.first() else {
        return Err(SimError::format(
            path,
            format!(
                "episode {} (episodes[{index}]), key `goals`: needs at least one goal",
                raw.episode_id
            ),
        ));
    };
    Ok(Episode {
        episode_id: raw.episode_id,
        trajectory_id: raw.trajectory_id,
        scene_id: raw.scene_id,
        start_position: from_y_up(raw.start_position),
        start_rotation: raw.start_rotation,
        goal_position: from_y_up(goal.position),
        goal_radius: goal.radius,
        reference_path: raw.reference_path.into_iter().map(from_y_up).collect(),
        instruction_text: raw.instruction.instruction_text,
        instruction_tokens: raw.instruction.instruction_tokens,
        geodesic_distance: raw.info.geodesic_distance,
    })
}

/// One line naming the episode and the key at fault, such as
/// "episode 17 (episodes[3]), key `goals[0].position`: invalid type: string, expected an array".
fn describe(
    id: Option<u64>,
    index: Option<usize>,
    e: &serde_path_to_error::Error<serde_json::Error>,
) -> String {
    let who = id.map_or_else(
        || "episode without an id".to_owned(),
        |id| format!("episode {id}"),
    );
    let at = index.map_or(String::new(), |i| format!(" (episodes[{i}])"));
    let key = e.path().to_string();
    let inner = e.inner().to_string();
    // serde_json appends "at line L column C", meaningless for a value already parsed.
    let inner = inner
        .split(" at line ")
        .next()
        .unwrap_or(&inner)
        .replace("missing field", "missing key");
    if key == "." {
        format!("{who}{at}: {inner}")
    } else {
        format!("{who}{at}, key `{key}`: {inner}")
    }
}

fn vocab_json(v: &Vocabulary) -> Value {
    let index: Map<String, Value> = v
        .words
        .iter()
        .enumerate()
        .map(|(i, w)| (w.clone(), json!(i)))
        .collect();
    json!({
        "word_list": v.words,
        "word2idx_dict": index,
        "itos": v.words,
        "stoi": index,
        "num_vocab": v.words.len(),
        "UNK_INDEX": UNK,
        "PAD_INDEX": PAD,
    })
}

fn parse_vocab(path: &Path, v: &Value) -> Result<Vocabulary, SimError> {
    let words = v
        .get("word_list")
        .or_else(|| v.get("itos"))
        .and_then(Value::as_array)
        .ok_or_else(|| {
            SimError::format(
                path,
                "key `instruction_vocab.word_list`: missing or not a list",
            )
        })?;
    let words = words
        .iter()
        .map(|w| w.as_str().map(str::to_owned))
        .collect::<Option<Vec<String>>>()
        .ok_or_else(|| {
            SimError::format(
                path,
                "key `instruction_vocab.word_list`: every word must be a string",
            )
        })?;
    if words.first().map(String::as_str) != Some(PAD_WORD)
        || words.get(1).map(String::as_str) != Some(UNK_WORD)
    {
        return Err(SimError::format(
            path,
            format!(
                "key `instruction_vocab.word_list`: must begin with {PAD_WORD:?}, {UNK_WORD:?}"
            ),
        ));
    }
    Ok(Vocabulary { words })
}

/// Writes JSON, gzip-compressed when the name ends in `.gz`. The gzip header carries no time
/// or name, so equal contents give equal bytes.
pub fn write_json(path: &Path, value: &Value) -> Result<(), SimError> {
    let text = serde_json::to_vec(value)
        .map_err(|e| SimError::format(path, format!("cannot encode JSON: {e}")))?;
    let bytes = if path.extension().is_some_and(|e| e == "gz") {
        let mut gz = GzEncoder::new(Vec::new(), Compression::default());
        gz.write_all(&text)
            .and_then(|()| gz.finish())
            .map_err(|e| SimError::io(path, "cannot compress", e))?
    } else {
        text
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| SimError::io(dir, "cannot create", e))?;
    }
    // Written beside and renamed over, so a crash never leaves half a file under the name.
    let partial = path.with_extension("partial");
    std::fs::write(&partial, bytes).map_err(|e| SimError::io(&partial, "cannot write", e))?;
    std::fs::rename(&partial, path).map_err(|e| SimError::io(path, "cannot write", e))
}

/// Reads JSON, decompressing gzip by its magic bytes.
pub fn read_json(path: &Path) -> Result<Value, SimError> {
    let bytes = std::fs::read(path).map_err(|e| SimError::io(path, "cannot read", e))?;
    let text = if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::new();
        GzDecoder::new(bytes.as_slice())
            .read_to_end(&mut out)
            .map_err(|e| SimError::format(path, format!("not valid gzip: {e}")))?;
        out
    } else {
        bytes
    };
    serde_json::from_slice(&text)
        .map_err(|e| SimError::format(path, format!("not valid JSON: {e}")))
}
