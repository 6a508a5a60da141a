//! Expert demonstrations for imitation learning, as `robovln collect` writes them: every train
//! and val_seen episode driven by the expert and rendered along the way.
//!
//! A demos directory holds `manifest.json` and chunks of whole episodes,
//! `{split}-{k:04}.safetensors.zst` (safetensors, zstd-compressed: rendered indoor frames
//! shrink about 30×), each with per-step tensors: `rgb` (u8, `[T, H, W, 3]`),
//! `depth_mm` (u16 millimetres, `[T, H, W]`), `subgoal` (u8, the oracle's label with the stop
//! phase from the expert's stop on), `action` (f32 `[v, ω]`, `[T, 2]`), `stop` (u8, 1 on the
//! step the expert declares done), `pose` (f32 `[x, y, yaw]`, `[T, 3]`), `expert` (u8, 1 where
//! the expert drove, so `action` and `stop` are targets; 0 where a learned agent drove and only
//! the sub-goal is, see [`along`]), and per episode `episode_id` (u64, `[E]`) and `offset`
//! (u64, `[E + 1]`, its first step). A chunk without `expert` is the expert's. The manifest is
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
        }
    }

    /// Encodes the chunk as safetensors.
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let t = self.steps();
        let (w, h) = (self.width, self.height);
        let flat = |v: &[f32]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
        let action: Vec<f32> = self.action.iter().flatten().copied().collect();
        let pose: Vec<f32> = self.pose.iter().flatten().copied().collect();
        let tensors: Vec<(&str, Dtype, Vec<usize>, Vec<u8>)> = vec![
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
