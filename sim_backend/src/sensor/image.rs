//! Frames as PNG files: colour as 8-bit RGB, depth as 16-bit grayscale in millimetres (the
//! convention of depth cameras and of most RGB-D datasets).

use std::io::BufWriter;
use std::path::Path;

use crate::SimError;

fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    colour: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<(), SimError> {
    let io = |source| SimError::Io {
        path: path.to_path_buf(),
        action: "cannot write",
        source,
    };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), width, height);
    encoder.set_color(colour);
    encoder.set_depth(depth);
    let to_io = |e: png::EncodingError| io(std::io::Error::other(e));
    let mut writer = encoder.write_header().map_err(to_io)?;
    writer.write_image_data(data).map_err(to_io)?;
    writer.finish().map_err(to_io)
}

/// Writes `width × height × 3` RGB bytes.
pub fn save_rgb(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), SimError> {
    write_png(
        path,
        width,
        height,
        png::ColorType::Rgb,
        png::BitDepth::Eight,
        rgb,
    )
}

/// Writes depth [m] as 16-bit millimetres, saturating at 65.535 m.
pub fn save_depth_mm(path: &Path, width: u32, height: u32, depth: &[f32]) -> Result<(), SimError> {
    let mm: Vec<u8> = depth
        .iter()
        .flat_map(|&d| ((f64::from(d) * 1000.0).round().clamp(0.0, 65535.0) as u16).to_be_bytes())
        .collect();
    write_png(
        path,
        width,
        height,
        png::ColorType::Grayscale,
        png::BitDepth::Sixteen,
        &mm,
    )
}
