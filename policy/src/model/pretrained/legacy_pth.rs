//! PyTorch's legacy (pre-1.6, not zip) checkpoint format, as torchvision's
//! `mobilenet_v2-b0353104.pth` uses it: five things one after another — a pickled magic
//! number, the protocol version, system information, the pickled state dict whose tensors
//! name their storages by key, the pickled list of storage keys — then each storage's raw
//! bytes, in that list's order, after its element count (u64, little-endian).
//!
//! candle reads the zip format only; its pickle machine reads the pickles here.

use std::collections::HashMap;
use std::io::{Cursor, Read};
use std::path::Path;

use candle_core::DType;
use candle_core::pickle::{Object, Stack};

use super::PretrainedError;

/// The first pickle: protocol 2, `LONG1` of the ten bytes of 0x1950a86a20f9469cfc6c, `STOP`.
const MAGIC: [u8; 15] = [
    0x80, 0x02, 0x8a, 0x0a, 0x6c, 0xfc, 0x9c, 0x46, 0xf9, 0x20, 0x6a, 0xa8, 0x50, 0x19, 0x2e,
];
/// The protocol version the format's second pickle holds.
const PROTOCOL: i64 = 1001;

/// One tensor, contiguous, as f32.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedTensor {
    pub name: String,
    pub shape: Vec<usize>,
    pub values: Vec<f32>,
}

/// Every floating-point tensor of the state dict in `path`, in file order. Integer tensors
/// (BatchNorm's `num_batches_tracked`) are left out.
pub fn read(path: &Path) -> Result<Vec<LoadedTensor>, PretrainedError> {
    let bad = |why: String| PretrainedError::Unreadable {
        path: path.to_owned(),
        why,
    };
    let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
    if bytes.get(..MAGIC.len()) != Some(&MAGIC[..]) {
        return Err(bad(
            "not a legacy PyTorch checkpoint (no magic number; a zip-format one reads with \
             candle's own reader)"
                .into(),
        ));
    }
    let mut r = Cursor::new(&bytes[MAGIC.len()..]);
    let mut pickle = |what: &str| -> Result<Object, PretrainedError> {
        let mut stack = Stack::empty();
        stack
            .read_loop(&mut r)
            .and_then(|()| stack.finalize())
            .map_err(|e| bad(format!("{what}: {e}")))
    };
    let protocol = pickle("protocol version")?;
    if protocol.clone().int_or_long().ok() != Some(PROTOCOL) {
        return Err(bad(format!("protocol {protocol:?}, expected {PROTOCOL}")));
    }
    pickle("system information")?;
    let Object::Dict(entries) = pickle("state dict")? else {
        return Err(bad("the state dict is not a dict".into()));
    };
    let mut infos = Vec::new();
    for (name, value) in entries {
        if let Some(info) = value
            .into_tensor_info(name, Path::new(""))
            .map_err(|e| bad(format!("a tensor: {e}")))?
        {
            infos.push(info);
        }
    }
    let keys: Vec<String> = match pickle("storage keys")? {
        Object::List(items) => items.into_iter().filter_map(|k| k.unicode().ok()).collect(),
        other => return Err(bad(format!("storage keys: {other:?}"))),
    };
    let key_of = |path: &str| path.trim_start_matches('/').to_owned();
    let size_of: HashMap<String, usize> = infos
        .iter()
        .map(|i| (key_of(&i.path), i.dtype.size_in_bytes()))
        .collect();
    let rest = &bytes[MAGIC.len() + r.position() as usize..];
    let mut r = Cursor::new(rest);
    let mut storages: HashMap<String, Vec<u8>> = HashMap::new();
    for key in keys {
        let mut count = [0u8; 8];
        r.read_exact(&mut count)
            .map_err(|e| bad(format!("storage {key}: {e}")))?;
        let elem = size_of.get(&key).copied().unwrap_or(4);
        let len = (u64::from_le_bytes(count) as usize)
            .checked_mul(elem)
            .ok_or_else(|| bad(format!("storage {key}: too large")))?;
        let mut data = vec![0u8; len];
        r.read_exact(&mut data)
            .map_err(|e| bad(format!("storage {key}: {e}")))?;
        storages.insert(key, data);
    }
    let mut out = Vec::new();
    for info in infos {
        if info.dtype != DType::F32 {
            continue;
        }
        let key = key_of(&info.path);
        let data = storages
            .get(&key)
            .ok_or_else(|| bad(format!("{}: storage {key} missing", info.name)))?;
        let shape = info.layout.dims().to_vec();
        let stride = info.layout.stride().to_vec();
        let offset = info.layout.start_offset() / 4;
        let count: usize = shape.iter().product();
        let mut values = Vec::with_capacity(count);
        for flat in 0..count {
            // The element's place in the storage, from its index in row-major order.
            let (mut rem, mut at) = (flat, offset);
            for (dim, st) in shape.iter().zip(&stride).rev() {
                at += (rem % dim) * st;
                rem /= dim;
            }
            let b = data
                .get(at * 4..at * 4 + 4)
                .ok_or_else(|| bad(format!("{}: past the end of its storage", info.name)))?;
            values.push(f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        }
        out.push(LoadedTensor {
            name: info.name,
            shape,
            values,
        });
    }
    Ok(out)
}
