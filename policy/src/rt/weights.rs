//! Weights as safetensors files with PyTorch state-dict names: read with every tensor's dtype,
//! shape and values checked, and written in the same format, in f32 or, at half the size, f16.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use safetensors::{Dtype, SafeTensors, tensor::TensorView};

/// Why a weights file cannot be used. Each names the file and the tensor or key at fault.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// The file could not be read or written.
    #[error("{}: {action}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// What the OS said.
        source: std::io::Error,
    },
    /// Not a safetensors file, or cut short.
    #[error("{}: not a complete safetensors file: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A tensor the model needs is not there.
    #[error("{}: tensor {name} is missing", path.display())]
    Missing {
        /// The file.
        path: PathBuf,
        /// The tensor.
        name: String,
    },
    /// A tensor is not a float type the reader widens to f32.
    #[error("{}: tensor {name} is {dtype}, expected F32, F16 or BF16", path.display())]
    Dtype {
        /// The file.
        path: PathBuf,
        /// The tensor.
        name: String,
        /// Its dtype.
        dtype: String,
    },
    /// A tensor's shape disagrees with the others.
    #[error("{}: tensor {name} has shape {found:?}, expected {expected}", path.display())]
    Shape {
        /// The file.
        path: PathBuf,
        /// The tensor.
        name: String,
        /// Its shape.
        found: Vec<usize>,
        /// What the other tensors imply, such as `[1024, 544]`.
        expected: String,
    },
    /// A tensor holds NaN or infinity.
    #[error("{}: tensor {name} holds a non-finite value at flat index {index}", path.display())]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// The tensor.
        name: String,
        /// Where.
        index: usize,
    },
    /// A tensor's values are out of their domain, such as a sub-goal index past 4.
    #[error("{}: tensor {name}: {message}", path.display())]
    Value {
        /// The file.
        path: PathBuf,
        /// The tensor.
        name: String,
        /// What is wrong.
        message: String,
    },
    /// A `__metadata__` entry is missing or unreadable.
    #[error("{}: metadata {key}: {message}", path.display())]
    Metadata {
        /// The file.
        path: PathBuf,
        /// The key.
        key: String,
        /// What is wrong.
        message: String,
    },
}

/// The metadata key of the period a high level was trained answering at (one tick in n, as
/// `agent.reasoner_period`); files without it answered every tick. It lives here, beside
/// the reader, because the controller and the recorder resolve the run's period from it
/// and do not link the model.
pub const REASONER_PERIOD_KEY: &str = "reasoner_period";

/// How [`TensorFile::write_as`] stores the float tensors. Readers widen f16 (and bf16) to f32
/// exactly, so a file stored in f16 loads wherever an f32 one does and computes in f32; only
/// its values are rounded, once, when it is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Storage {
    /// 4 bytes a value, as training writes.
    #[default]
    F32,
    /// 2 bytes a value: about three significant digits, magnitudes up to 65504.
    F16,
}

impl Storage {
    fn dtype(self) -> Dtype {
        match self {
            Self::F32 => Dtype::F32,
            Self::F16 => Dtype::F16,
        }
    }
}

/// A tensor: its shape and its values, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    /// Dimensions.
    pub shape: Vec<usize>,
    /// Values.
    pub values: Vec<f32>,
}

/// Named f32 tensors and string metadata, as read from or written to one file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TensorFile {
    /// Where it came from, for messages.
    pub path: PathBuf,
    /// Tensors by name.
    pub tensors: BTreeMap<String, Tensor>,
    /// The `__metadata__` map.
    pub metadata: BTreeMap<String, String>,
    /// Integer (I64) tensors, kept only by [`TensorFile::read_allowing_integers`]: the
    /// sub-goal indices of a reference sequence, say.
    pub integers: BTreeMap<String, (Vec<usize>, Vec<i64>)>,
}

impl TensorFile {
    /// Reads every tensor; all must be f32 (or f16 or bf16, widened) and finite.
    pub fn read(path: &Path) -> Result<Self, WeightsError> {
        let bytes = std::fs::read(path).map_err(|source| WeightsError::Io {
            path: path.into(),
            action: "cannot read",
            source,
        })?;
        Self::parse(path, &bytes, false)
    }

    /// Reads f32 tensors and, into [`TensorFile::integers`], I64 ones.
    pub fn read_allowing_integers(path: &Path) -> Result<Self, WeightsError> {
        let bytes = std::fs::read(path).map_err(|source| WeightsError::Io {
            path: path.into(),
            action: "cannot read",
            source,
        })?;
        Self::parse(path, &bytes, true)
    }

    /// Parses bytes; every tensor must be f32, f16 or bf16 (or I64 with `integers`) and finite.
    pub fn parse(path: &Path, bytes: &[u8], integers: bool) -> Result<Self, WeightsError> {
        let format = |e: safetensors::SafeTensorError| WeightsError::Format {
            path: path.into(),
            message: e.to_string(),
        };
        let (_, meta) = SafeTensors::read_metadata(bytes).map_err(format)?;
        let st = SafeTensors::deserialize(bytes).map_err(format)?;
        let mut tensors = BTreeMap::new();
        let mut ints = BTreeMap::new();
        for (name, view) in st.tensors() {
            if integers && view.dtype() == Dtype::I64 {
                let values = view
                    .data()
                    .chunks_exact(8)
                    .map(|b| i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
                    .collect();
                ints.insert(name, (view.shape().to_vec(), values));
                continue;
            }
            let data = view.data();
            let values: Vec<f32> = match view.dtype() {
                Dtype::F32 => data
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect(),
                Dtype::F16 => data
                    .chunks_exact(2)
                    .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
                    .collect(),
                Dtype::BF16 => data
                    .chunks_exact(2)
                    .map(|b| half::bf16::from_le_bytes([b[0], b[1]]).to_f32())
                    .collect(),
                other => {
                    return Err(WeightsError::Dtype {
                        path: path.into(),
                        name,
                        dtype: format!("{other:?}"),
                    });
                }
            };
            if let Some(index) = values.iter().position(|v| !v.is_finite()) {
                return Err(WeightsError::NonFinite {
                    path: path.into(),
                    name,
                    index,
                });
            }
            tensors.insert(
                name,
                Tensor {
                    shape: view.shape().to_vec(),
                    values,
                },
            );
        }
        let metadata = meta
            .metadata()
            .clone()
            .unwrap_or_default()
            .into_iter()
            .collect();
        Ok(Self {
            path: path.into(),
            tensors,
            metadata,
            integers: ints,
        })
    }

    /// Writes the tensors and metadata as one safetensors file, in f32.
    pub fn write(&self, path: &Path) -> Result<(), WeightsError> {
        self.write_as(path, Storage::F32)
    }

    /// Writes the tensors and metadata as one safetensors file, the float tensors stored as
    /// `storage` says. A value that `storage` cannot hold is refused, naming its tensor.
    pub fn write_as(&self, path: &Path, storage: Storage) -> Result<(), WeightsError> {
        let bytes: Vec<(String, Vec<u8>, Vec<usize>)> = self
            .tensors
            .iter()
            .map(|(n, t)| {
                let data = match storage {
                    Storage::F32 => t.values.iter().flat_map(|v| v.to_le_bytes()).collect(),
                    Storage::F16 => half_bytes(path, n, &t.values)?,
                };
                Ok((n.clone(), data, t.shape.clone()))
            })
            .collect::<Result<_, WeightsError>>()?;
        let int_bytes: Vec<(String, Vec<u8>, Vec<usize>)> = self
            .integers
            .iter()
            .map(|(n, (s, v))| {
                (
                    n.clone(),
                    v.iter().flat_map(|x| x.to_le_bytes()).collect(),
                    s.clone(),
                )
            })
            .collect();
        let typed = bytes
            .iter()
            .map(|t| (storage.dtype(), t))
            .chain(int_bytes.iter().map(|t| (Dtype::I64, t)));
        let views: Vec<(String, TensorView<'_>)> = typed
            .map(|(dtype, (n, b, s))| {
                TensorView::new(dtype, s.clone(), b)
                    .map(|v| (n.clone(), v))
                    .map_err(|e| WeightsError::Format {
                        path: path.into(),
                        message: e.to_string(),
                    })
            })
            .collect::<Result<_, _>>()?;
        let metadata =
            (!self.metadata.is_empty()).then(|| self.metadata.clone().into_iter().collect());
        let out = safetensors::serialize(views, metadata).map_err(|e| WeightsError::Format {
            path: path.into(),
            message: e.to_string(),
        })?;
        std::fs::write(path, out).map_err(|source| WeightsError::Io {
            path: path.into(),
            action: "cannot write",
            source,
        })
    }

    /// The tensor `name`, which must exist.
    pub fn get(&self, name: &str) -> Result<&Tensor, WeightsError> {
        self.tensors.get(name).ok_or_else(|| WeightsError::Missing {
            path: self.path.clone(),
            name: name.into(),
        })
    }

    /// The tensor `name` with exactly `shape`.
    pub fn get_shaped(&self, name: &str, shape: &[usize]) -> Result<&Tensor, WeightsError> {
        let t = self.get(name)?;
        if t.shape != shape {
            return Err(WeightsError::Shape {
                path: self.path.clone(),
                name: name.into(),
                found: t.shape.clone(),
                expected: format!("{shape:?}"),
            });
        }
        Ok(t)
    }

    /// A 2-D tensor's `[rows, cols]`.
    pub fn matrix_shape(&self, name: &str) -> Result<[usize; 2], WeightsError> {
        let t = self.get(name)?;
        match t.shape[..] {
            [r, c] if r > 0 && c > 0 => Ok([r, c]),
            _ => Err(WeightsError::Shape {
                path: self.path.clone(),
                name: name.into(),
                found: t.shape.clone(),
                expected: "[rows, cols]".into(),
            }),
        }
    }

    /// The period [`REASONER_PERIOD_KEY`] records: 1 where it records none.
    pub fn trained_period(&self) -> Result<u32, WeightsError> {
        if !self.metadata.contains_key(REASONER_PERIOD_KEY) {
            return Ok(1);
        }
        self.meta::<u32>(REASONER_PERIOD_KEY)
    }

    /// A metadata value parsed as `T`.
    pub fn meta<T: std::str::FromStr>(&self, key: &str) -> Result<T, WeightsError> {
        let raw = self
            .metadata
            .get(key)
            .ok_or_else(|| WeightsError::Metadata {
                path: self.path.clone(),
                key: key.into(),
                message: "missing".into(),
            })?;
        raw.parse().map_err(|_| WeightsError::Metadata {
            path: self.path.clone(),
            key: key.into(),
            message: format!("cannot read {raw:?}"),
        })
    }

    /// Adds a tensor.
    pub fn insert(&mut self, name: &str, shape: &[usize], values: Vec<f32>) {
        self.tensors.insert(
            name.into(),
            Tensor {
                shape: shape.to_vec(),
                values,
            },
        );
    }
}

/// `values` as little-endian f16, each rounded to the nearest; one past f16's range is
/// refused rather than stored as infinity.
fn half_bytes(path: &Path, name: &str, values: &[f32]) -> Result<Vec<u8>, WeightsError> {
    let mut out = Vec::with_capacity(values.len() * 2);
    for (index, &v) in values.iter().enumerate() {
        let h = half::f16::from_f32(v);
        if v.is_finite() && !h.is_finite() {
            return Err(WeightsError::Value {
                path: path.into(),
                name: name.into(),
                message: format!(
                    "{v} at flat index {index} is past f16's range (±{}); store it as f32",
                    half::f16::MAX
                ),
            });
        }
        out.extend(h.to_le_bytes());
    }
    Ok(out)
}
