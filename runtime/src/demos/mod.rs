//! Expert demonstrations for imitation learning, as `robovln collect` writes them: every train
//! and val_seen episode driven by the expert and rendered along the way.
//!
//! A demos directory holds `manifest.json` and chunks of whole episodes,
//! `{split}-{k:04}.safetensors.zst` (safetensors, zstd-compressed: rendered indoor frames
//! shrink about 30×), each with per-step tensors: `rgb` (u8, `[T, H, W, 3]`),
//! `depth_mm` (u16 millimetres, `[T, H, W]`), `subgoal` (u8, the oracle's label, the stop
//! phase within the manifest's `oracle_stop_radius_m` of the goal and from the expert's stop
//! on), `action` (f32 `[v, ω]`, `[T, 2]`), `stop` (u8, 1 on the
//! step the expert declares done), `pose` (f32 `[x, y, yaw]`, `[T, 3]`), `expert` (u8, 1 where
//! the expert drove, so `action` and `stop` are targets; 0 where a learned agent drove and only
//! the sub-goal is, see [`along`]), and per episode `episode_id` (u64, `[E]`) and `offset`
//! (u64, `[E + 1]`, its first step). A chunk without `expert` is the expert's. Collected for an
//! agent whose RGB encoder is frozen MobileNetV2, a chunk also holds `rgb_map` (f16,
//! `[T, 1280, h, w]`), the network's last feature map of each frame, so training need not run
//! the network again; the manifest's `rgb_features` says at what input size. The manifest is
//! written last, so a collection cut short is never taken for a whole one, and it records the
//! SHA-256 of the dataset files it was made from, so demos are never trained against another
//! dataset.

pub mod along;
pub mod collect;

use std::path::{Path, PathBuf};

use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use robovln_policy::feature_maps::FeatureMaps;

use crate::dataset::{DatasetError, Split, split_file, split_gt_file};

/// The layout this module writes and reads.
pub const FORMAT: &str = "robovln-demos/1";

/// Episodes per chunk.
pub const EPISODES_PER_CHUNK: usize = 16;

/// What a demos directory holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`FORMAT`].
    pub format: String,
    /// The dataset directory collected from, as given.
    pub dataset: PathBuf,
    /// SHA-256 of the collected splits' episode and ground-truth files, in split order.
    pub dataset_sha256: String,
    /// Frame size [pixels].
    pub width: u32,
    pub height: u32,
    /// Control rate of the demonstrations [Hz].
    pub rate_hz: f64,
    /// Per split, in collection order.
    pub splits: Vec<SplitDemos>,
    /// Seconds the collection took.
    pub seconds: f64,
    /// Episodes a learned agent drove, added to the train split since (`collect --along`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub aggregated: Vec<Aggregated>,
    /// The frozen encoder whose feature maps every chunk caches; absent when none do.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rgb_features: Option<CachedRgb>,
    /// Within this geodesic distance of the goal the `subgoal` labels are the stop phase
    /// (`dataset.oracle_stop_radius_m` at collection) [m]. Demos from before it was recorded
    /// were labelled at the oracle's default.
    #[serde(default = "default_oracle_stop_radius")]
    pub oracle_stop_radius_m: f64,
    /// What drew the frames, as `eval.json` names it (`cpu`, or the wgpu adapter), over the
    /// collection and every `collect --along` since: two demos directories of one dataset and
    /// config hold the same frames only when drawn alike. Empty in demos from before it was
    /// recorded.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub renderers: Vec<String>,
}

/// The renderers of `drawn` and of `more`, each once, in order: what drew frames gathered
/// from both.
pub fn renderers_of_both(
    drawn: Vec<String>,
    more: impl IntoIterator<Item = String>,
) -> Vec<String> {
    let both: std::collections::BTreeSet<String> = drawn.into_iter().chain(more).collect();
    both.into_iter().collect()
}

fn default_oracle_stop_radius() -> f64 {
    robovln_sim::oracle::OracleSpec::default().goal_radius_m
}

/// A frozen RGB encoder's feature maps as cached in every chunk.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CachedRgb {
    /// `mobilenet_v2`.
    pub encoder: String,
    /// The side frames were resized to before the encoder [px] (`agent.rgb_input_px`).
    pub input_px: u32,
    /// Each map's channels, rows and columns.
    pub channels: u32,
    pub height: u32,
    pub width: u32,
}

/// Computes the feature maps a demos directory caches, a chunk's frames at a time.
pub trait FrameEncoder: Sync {
    /// What it computes.
    fn cached(&self) -> CachedRgb;
    /// The maps of `n` interleaved `h × w × 3` byte frames.
    fn maps(&self, rgb: &[u8], n: usize, h: usize, w: usize) -> Result<FeatureMaps, String>;
}

/// One record's episodes, as driven by a learned agent, added to the train split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Aggregated {
    /// The record, as given.
    pub record: PathBuf,
    /// The agent that drove, and its weights directory, as the record's config names them.
    pub agent: String,
    pub weights: PathBuf,
    pub episodes: u64,
    pub steps: u64,
    /// The chunks written, also listed in the train split.
    pub chunks: Vec<String>,
    /// Seconds reading the record and rendering its episodes took.
    pub seconds: f64,
    /// Where its oracle labelled the stop phase within a wider radius than the manifest's
    /// (`collect --along --wider-stop`), that radius [m]; else the manifest's holds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub oracle_stop_radius_m: Option<f64>,
    /// Whether its poses outside the stop phase teach the low level the expert's commands
    /// from there (`collect --along --expert-commands`); else only the high level learns
    /// from them.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub expert_commands: bool,
}

/// One split's demonstrations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitDemos {
    /// `train`, `val_seen`, …
    pub split: String,
    /// Episodes and steps in all.
    pub episodes: u64,
    pub steps: u64,
    /// Chunk file names, in order.
    pub chunks: Vec<String>,
    /// Each chunk's steps, in the same order; empty in manifests written before they were
    /// counted.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub chunk_steps: Vec<u64>,
}

impl SplitDemos {
    /// The steps `chunks` (names of this split's) hold together: counted where the manifest
    /// counts each chunk's, else estimated from the split's mean per chunk.
    pub fn steps_of(&self, chunks: &[String]) -> f64 {
        if self.chunk_steps.len() == self.chunks.len() {
            let counted: Option<u64> = chunks
                .iter()
                .map(|c| {
                    let at = self.chunks.iter().position(|n| n == c)?;
                    Some(self.chunk_steps[at])
                })
                .sum();
            if let Some(steps) = counted {
                return steps as f64;
            }
        }
        self.steps as f64 * chunks.len() as f64 / self.chunks.len().max(1) as f64
    }
}

/// One chunk, read back.
#[derive(Debug, Clone, PartialEq)]
pub struct Chunk {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
    pub depth_mm: Vec<u16>,
    pub subgoal: Vec<u8>,
    pub action: Vec<[f32; 2]>,
    pub stop: Vec<u8>,
    pub pose: Vec<[f32; 3]>,
    pub expert: Vec<u8>,
    pub episode_id: Vec<u64>,
    pub offset: Vec<u64>,
    /// A frozen encoder's feature map of every frame, when cached.
    pub rgb_map: Option<FeatureMaps>,
}

impl Chunk {
    /// Steps held.
    pub fn steps(&self) -> usize {
        self.subgoal.len()
    }

    /// An empty chunk for frames of `width × height`.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            rgb: Vec::new(),
            depth_mm: Vec::new(),
            subgoal: Vec::new(),
            action: Vec::new(),
            stop: Vec::new(),
            pose: Vec::new(),
            expert: Vec::new(),
            episode_id: Vec::new(),
            offset: vec![0],
            rgb_map: None,
        }
    }

    /// With `encoder`, computes and holds the feature maps of its frames; an error names the
    /// chunk as `what`.
    pub fn cache_maps(
        &mut self,
        encoder: Option<&dyn FrameEncoder>,
        what: &str,
    ) -> Result<(), DatasetError> {
        let Some(e) = encoder else { return Ok(()) };
        self.encode_frames(e).map_err(|why| {
            DatasetError::Runtime(format!("{what}: cannot encode its frames: {why}"))
        })
    }

    /// Computes and holds the feature maps of its frames with `encoder`, a few frames at a
    /// time so the encoder's activations stay small.
    fn encode_frames(&mut self, encoder: &dyn FrameEncoder) -> Result<(), String> {
        const FRAMES_AT_ONCE: usize = 64;
        let c = encoder.cached();
        let (channels, height, width) = (c.channels as usize, c.height as usize, c.width as usize);
        let mut all = FeatureMaps::new(channels, height, width);
        let frame = self.width * self.height * 3;
        for (k, frames) in self.rgb.chunks(FRAMES_AT_ONCE * frame).enumerate() {
            let n = frames.len() / frame;
            let maps = encoder.maps(frames, n, self.height, self.width)?;
            if (maps.channels, maps.height, maps.width, maps.len()) != (channels, height, width, n)
            {
                return Err(format!(
                    "the encoder gave {} maps of {}×{}×{} for frames {}..{}, expected {n} of \
                     {channels}×{height}×{width}",
                    maps.len(),
                    maps.channels,
                    maps.height,
                    maps.width,
                    k * FRAMES_AT_ONCE,
                    k * FRAMES_AT_ONCE + n
                ));
            }
            all.values.extend_from_slice(&maps.values);
        }
        self.rgb_map = Some(all);
        Ok(())
    }

    /// Encodes the chunk as safetensors.
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let t = self.steps();
        let (w, h) = (self.width, self.height);
        let flat = |v: &[f32]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
        let action: Vec<f32> = self.action.iter().flatten().copied().collect();
        let pose: Vec<f32> = self.pose.iter().flatten().copied().collect();
        let mut tensors: Vec<(&str, Dtype, Vec<usize>, Vec<u8>)> = vec![
            ("rgb", Dtype::U8, vec![t, h, w, 3], self.rgb.clone()),
            (
                "depth_mm",
                Dtype::U16,
                vec![t, h, w],
                self.depth_mm.iter().flat_map(|d| d.to_le_bytes()).collect(),
            ),
            ("subgoal", Dtype::U8, vec![t], self.subgoal.clone()),
            ("action", Dtype::F32, vec![t, 2], flat(&action)),
            ("stop", Dtype::U8, vec![t], self.stop.clone()),
            ("pose", Dtype::F32, vec![t, 3], flat(&pose)),
            ("expert", Dtype::U8, vec![t], self.expert.clone()),
            (
                "episode_id",
                Dtype::U64,
                vec![self.episode_id.len()],
                self.episode_id
                    .iter()
                    .flat_map(|x| x.to_le_bytes())
                    .collect(),
            ),
            (
                "offset",
                Dtype::U64,
                vec![self.offset.len()],
                self.offset.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ),
        ];
        if let Some(m) = &self.rgb_map {
            tensors.push((
                "rgb_map",
                Dtype::F16,
                vec![m.len(), m.channels, m.height, m.width],
                m.values.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ));
        }
        let views: Vec<(&str, TensorView<'_>)> = tensors
            .iter()
            .map(|(name, dtype, shape, bytes)| {
                TensorView::new(*dtype, shape.clone(), bytes)
                    .map(|v| (*name, v))
                    .map_err(|e| format!("tensor {name}: {e}"))
            })
            .collect::<Result<_, _>>()?;
        safetensors::serialize(views, None).map_err(|e| e.to_string())
    }

    /// Decodes a chunk written by [`Chunk::to_bytes`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        let st = SafeTensors::deserialize(bytes).map_err(|e| e.to_string())?;
        let get = |name: &str, dtype: Dtype| -> Result<(Vec<usize>, &[u8]), String> {
            let v = st.tensor(name).map_err(|e| format!("tensor {name}: {e}"))?;
            if v.dtype() != dtype {
                return Err(format!(
                    "tensor {name}: {:?}, expected {dtype:?}",
                    v.dtype()
                ));
            }
            Ok((v.shape().to_vec(), v.data()))
        };
        let (shape, rgb) = get("rgb", Dtype::U8)?;
        let [_, height, width, 3] = shape[..] else {
            return Err(format!(
                "tensor rgb: shape {shape:?}, expected [T, H, W, 3]"
            ));
        };
        let words = |b: &[u8]| -> Vec<u16> {
            b.chunks_exact(2)
                .map(|c| u16::from_le_bytes([c[0], c[1]]))
                .collect()
        };
        let floats = |b: &[u8]| -> Vec<f32> {
            b.chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()
        };
        let longs = |b: &[u8]| -> Vec<u64> {
            b.chunks_exact(8)
                .map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                .collect()
        };
        let action = floats(get("action", Dtype::F32)?.1);
        let pose = floats(get("pose", Dtype::F32)?.1);
        let subgoal = get("subgoal", Dtype::U8)?.1.to_vec();
        // Chunks from before learner-driven ones existed are all the expert's.
        let expert = if st.tensor("expert").is_ok() {
            get("expert", Dtype::U8)?.1.to_vec()
        } else {
            vec![1; subgoal.len()]
        };
        let rgb_map = match st.tensor("rgb_map") {
            Err(_) => None,
            Ok(_) => {
                let (shape, bytes) = get("rgb_map", Dtype::F16)?;
                let [n, channels, h, w] = shape[..] else {
                    return Err(format!(
                        "tensor rgb_map: shape {shape:?}, expected [T, C, H, W]"
                    ));
                };
                if n != subgoal.len() {
                    return Err(format!(
                        "tensor rgb_map: {n} maps for {} steps",
                        subgoal.len()
                    ));
                }
                Some(FeatureMaps {
                    channels,
                    height: h,
                    width: w,
                    values: words(bytes).into_iter().map(half::f16::from_bits).collect(),
                })
            }
        };
        let chunk = Self {
            width,
            height,
            rgb: rgb.to_vec(),
            depth_mm: words(get("depth_mm", Dtype::U16)?.1),
            subgoal,
            action: action.chunks_exact(2).map(|c| [c[0], c[1]]).collect(),
            stop: get("stop", Dtype::U8)?.1.to_vec(),
            pose: pose.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
            expert,
            episode_id: longs(get("episode_id", Dtype::U64)?.1),
            offset: longs(get("offset", Dtype::U64)?.1),
            rgb_map,
        };
        let t = chunk.steps();
        let consistent = chunk.rgb.len() == t * height * width * 3
            && chunk.depth_mm.len() == t * height * width
            && chunk.action.len() == t
            && chunk.stop.len() == t
            && chunk.pose.len() == t
            && chunk.expert.len() == t
            && chunk.offset.len() == chunk.episode_id.len() + 1
            && chunk.offset.last().copied() == Some(t as u64);
        if !consistent {
            return Err("its tensors disagree on the number of steps or episodes".into());
        }
        Ok(chunk)
    }
}

/// SHA-256 of the episode and ground-truth files of `splits` in `data`, in order: what a
/// demos directory was collected from.
pub fn dataset_sha256(data: &Path, splits: &[Split]) -> Result<String, DatasetError> {
    let mut h = Sha256::new();
    for &split in splits {
        for file in [split_file(data, split), split_gt_file(data, split)] {
            let bytes = std::fs::read(&file).map_err(|e| {
                DatasetError::BadInput(format!("{}: cannot read: {e}", file.display()))
            })?;
            h.update(
                file.file_name()
                    .map(|n| n.as_encoded_bytes())
                    .unwrap_or_default(),
            );
            h.update(&bytes);
        }
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// Reads a demos directory's manifest, checking it was collected from `data` as it is now.
pub fn open(demos: &Path, data: &Path) -> Result<Manifest, DatasetError> {
    let file = demos.join("manifest.json");
    let text = std::fs::read_to_string(&file).map_err(|e| {
        DatasetError::BadInput(format!(
            "{}: cannot read: {e} (is it a directory `robovln collect` finished?)",
            file.display()
        ))
    })?;
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| DatasetError::BadInput(format!("{}: {e}", file.display())))?;
    if m.format != FORMAT {
        return Err(DatasetError::BadInput(format!(
            "{}: format {:?}, expected {FORMAT:?}",
            file.display(),
            m.format
        )));
    }
    let splits: Vec<Split> = m
        .splits
        .iter()
        .filter_map(|s| Split::parse(&s.split))
        .collect();
    let now = dataset_sha256(data, &splits)?;
    if now != m.dataset_sha256 {
        return Err(DatasetError::BadInput(format!(
            "{}: collected from another dataset (SHA-256 {}), not {} ({now}); collect again \
             with `robovln collect --data {} --out {}`",
            file.display(),
            m.dataset_sha256,
            data.display(),
            data.display(),
            demos.display()
        )));
    }
    Ok(m)
}

/// Writes `manifest.json` into `demos` through a temporary file, so a crash leaves the old
/// manifest or the new one, never half of one.
pub fn write_manifest(demos: &Path, manifest: &Manifest) -> Result<(), DatasetError> {
    let file = demos.join("manifest.json");
    let tmp = demos.join(".manifest.json.partial");
    let text = serde_json::to_string_pretty(manifest)
        .map_err(|e| DatasetError::Runtime(format!("cannot encode the manifest: {e}")))?;
    std::fs::write(&tmp, text + "\n")
        .and_then(|()| std::fs::rename(&tmp, &file))
        .map_err(|e| DatasetError::Runtime(format!("{}: cannot write: {e}", file.display())))
}

/// zstd level of the chunks: fast, and rendered frames compress well at any level.
const ZSTD_LEVEL: i32 = 3;

/// Reads one chunk of a demos directory.
pub fn read_chunk(demos: &Path, name: &str) -> Result<Chunk, DatasetError> {
    let file = demos.join(name);
    let bad = |what: String| DatasetError::BadInput(format!("{}: {what}", file.display()));
    let packed = std::fs::read(&file).map_err(|e| bad(format!("cannot read: {e}")))?;
    let bytes = zstd::decode_all(packed.as_slice()).map_err(|e| bad(format!("not zstd: {e}")))?;
    Chunk::from_bytes(&bytes).map_err(bad)
}

/// Writes a chunk of `split` through a temporary file, so a crash never leaves half a chunk
/// under its name. Returns the name.
pub fn write_chunk(
    demos: &Path,
    split: &str,
    index: usize,
    chunk: &Chunk,
) -> Result<String, DatasetError> {
    let name = format!("{split}-{index:04}.safetensors.zst");
    let file = demos.join(&name);
    let tmp = demos.join(format!(".{name}.partial"));
    let fail = |what: String| DatasetError::Runtime(format!("{}: {what}", file.display()));
    let bytes = chunk.to_bytes().map_err(fail)?;
    let packed = zstd::encode_all(bytes.as_slice(), ZSTD_LEVEL)
        .map_err(|e| fail(format!("cannot compress: {e}")))?;
    std::fs::write(&tmp, packed)
        .and_then(|()| std::fs::rename(&tmp, &file))
        .map_err(|e| fail(format!("cannot write: {e}")))?;
    Ok(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_split_counts_its_chunks_steps_where_recorded_and_estimates_them_where_not() {
        let names = |n: &[&str]| n.iter().map(|&c| c.to_owned()).collect::<Vec<_>>();
        let mut split = SplitDemos {
            split: "train".into(),
            episodes: 48,
            steps: 600,
            chunks: names(&["a", "b", "c"]),
            chunk_steps: vec![100, 200, 300],
        };
        // Counted, each chunk's own (the mean per chunk is 200).
        assert_eq!(split.steps_of(&names(&["c", "b"])), 500.0);
        assert_eq!(split.steps_of(&names(&["c", "c"])), 600.0, "taken twice");
        assert_eq!(split.steps_of(&[]), 0.0);
        // A name the split does not hold, or a manifest without the counts: the mean.
        assert_eq!(split.steps_of(&names(&["c", "z"])), 400.0);
        split.chunk_steps.clear();
        assert_eq!(split.steps_of(&names(&["c", "b"])), 400.0);
        split.chunk_steps = vec![100, 200];
        assert_eq!(split.steps_of(&names(&["c"])), 200.0, "counts of a part");
    }

    #[test]
    fn a_chunk_with_cached_feature_maps_reads_back_as_written() {
        let mut c = Chunk::new(2, 1);
        for t in 0..3u8 {
            c.rgb.extend([t; 6]);
            c.depth_mm.extend([u16::from(t); 2]);
            c.subgoal.push(t);
            c.action.push([0.1, -0.2]);
            c.stop.push(0);
            c.pose.push([1.0, 2.0, 3.0]);
            c.expert.push(1);
        }
        c.episode_id.push(7);
        c.offset.push(3);
        let plain = Chunk::from_bytes(&c.to_bytes().unwrap()).unwrap();
        assert_eq!(plain, c);
        assert!(plain.rgb_map.is_none());
        let maps = FeatureMaps {
            values: (0..3 * 4 * 2)
                .map(|k| half::f16::from_f32(k as f32 * 0.37 - 2.0))
                .collect(),
            ..FeatureMaps::new(4, 1, 2)
        };
        c.rgb_map = Some(maps);
        let back = Chunk::from_bytes(&c.to_bytes().unwrap()).unwrap();
        assert_eq!(back, c);
        assert_eq!(
            back.rgb_map.as_ref().unwrap().map(2)[0],
            half::f16::from_f32(16.0 * 0.37 - 2.0)
        );
        // Maps that do not match the steps are refused.
        c.rgb_map.as_mut().unwrap().values.truncate(16);
        let err = Chunk::from_bytes(&c.to_bytes().unwrap()).unwrap_err();
        assert!(err.contains("2 maps for 3 steps"), "{err}");
    }
}
