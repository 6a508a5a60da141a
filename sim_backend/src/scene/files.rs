//! Reading the files a scene is made of, each refused over a size before it is read.

use std::path::Path;

use crate::SimError;

/// The largest scene file or external glTF buffer read [bytes]: above the largest HM3D and
/// Matterport3D GLBs.
pub const MAX_SCENE_FILE_BYTES: u64 = 1 << 30;

/// The file at `path`, refused over `max` bytes before it is read.
pub fn read_capped(path: &Path, max: u64) -> Result<Vec<u8>, SimError> {
    let meta = std::fs::metadata(path).map_err(|e| SimError::io(path, "cannot read", e))?;
    if meta.len() > max {
        return Err(SimError::format(
            path,
            format!("{} bytes, over the {max} this file may have", meta.len()),
        ));
    }
    std::fs::read(path).map_err(|e| SimError::io(path, "cannot read", e))
}
