//! Base-colour textures: decoded texels with a glTF sampler's wrap and filter modes, and the one
//! texel lookup both renderers compute (the wgpu shader repeats it line for line).

use std::io::Cursor;

/// The texture index of a triangle that has none.
pub const NO_TEXTURE: u32 = u32::MAX;
/// The widest or tallest texture image a scene may hold [px].
pub const MAX_TEXTURE_SIDE: u32 = 4096;
/// The most textures one scene may hold.
pub const MAX_TEXTURES: usize = 4096;
/// The most texels all of a scene's textures may hold together (256 MiB of RGBA).
pub const MAX_SCENE_TEXELS: u64 = 1 << 26;

/// How texture coordinates outside [0, 1] map onto the image, as glTF's sampler names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wrap {
    /// The image tiles.
    Repeat,
    /// The edge texels stretch outward.
    ClampToEdge,
    /// The image tiles, every other copy mirrored.
    MirroredRepeat,
}

/// How a texel is looked up between texel centres.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Filter {
    /// The texel the coordinate falls in.
    Nearest,
    /// Bilinear between the four nearest texel centres.
    Linear,
}

/// A decoded image and how it is sampled. Static: made once at load, read by every frame.
#[derive(Clone, PartialEq)]
pub struct Texture {
    /// Where it came from: the image's name or URI, or the model file's texture path.
    pub name: String,
    /// Width [px].
    pub width: u32,
    /// Height [px].
    pub height: u32,
    /// sRGB texels, 4 bytes each (alpha kept, not used), row by row from the image's top left.
    pub rgba: Vec<u8>,
    /// Wrap along u, then along v.
    pub wrap: [Wrap; 2],
    /// The lookup.
    pub filter: Filter,
}

impl std::fmt::Debug for Texture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Texture")
            .field("name", &self.name)
            .field("size", &(self.width, self.height))
            .field("wrap", &self.wrap)
            .field("filter", &self.filter)
            .finish_non_exhaustive()
    }
}

impl Texture {
    /// Decodes a PNG or JPEG image, refusing one wider or taller than [`MAX_TEXTURE_SIDE`]
    /// before its texels are allocated. The error says what is wrong, without the file name.
    pub fn decode(
        name: &str,
        bytes: &[u8],
        wrap: [Wrap; 2],
        filter: Filter,
    ) -> Result<Self, String> {
        let mut reader = image::ImageReader::new(Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| format!("cannot read the image: {e}"))?;
        match reader.format() {
            Some(image::ImageFormat::Png | image::ImageFormat::Jpeg) => {}
            Some(other) => return Err(format!("a {other:?} image; textures are PNG or JPEG")),
            None => return Err("not a PNG or JPEG image".into()),
        }
        let mut limits = image::Limits::default();
        limits.max_image_width = Some(MAX_TEXTURE_SIDE);
        limits.max_image_height = Some(MAX_TEXTURE_SIDE);
        limits.max_alloc = Some(u64::from(MAX_TEXTURE_SIDE).pow(2) * 8);
        reader.limits(limits);
        let decoded = reader.decode().map_err(|e| match e {
            image::ImageError::Limits(_) => {
                format!("the image is over the {MAX_TEXTURE_SIDE} px a side textures may have")
            }
            e => format!("a corrupt image: {e}"),
        })?;
        let rgba = decoded.to_rgba8();
        let (width, height) = rgba.dimensions();
        if width == 0 || height == 0 {
            return Err("an empty image".into());
        }
        Ok(Self {
            name: name.to_owned(),
            width,
            height,
            rgba: rgba.into_raw(),
            wrap,
            filter,
        })
    }

    /// Texels held.
    pub fn texels(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }

    /// The texel at integer coordinates inside the image, as 0–255 values.
    fn texel(&self, x: i32, y: i32) -> [f32; 3] {
        let at = (y as usize * self.width as usize + x as usize) * 4;
        [0, 1, 2].map(|k| f32::from(self.rgba[at + k]))
    }

    /// The colour at texture coordinate `uv` (u across, v down from the top left, as glTF has
    /// it), as 0–255 values. f32 throughout, in the order `render.wgsl` computes it.
    pub fn sample(&self, uv: [f32; 2]) -> [f32; 3] {
        let (w, h) = (self.width as i32, self.height as i32);
        let x = reduce(self.wrap[0], uv[0]) * w as f32;
        let y = reduce(self.wrap[1], uv[1]) * h as f32;
        if self.filter == Filter::Nearest {
            return self.texel(
                wrap(self.wrap[0], floor(x) as i32, w),
                wrap(self.wrap[1], floor(y) as i32, h),
            );
        }
        let (x, y) = (x - 0.5, y - 0.5);
        let (x0, y0) = (floor(x), floor(y));
        let (ax, ay) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i32, y0 as i32);
        let (xa, xb) = (wrap(self.wrap[0], x0, w), wrap(self.wrap[0], x0 + 1, w));
        let (ya, yb) = (wrap(self.wrap[1], y0, h), wrap(self.wrap[1], y0 + 1, h));
        let top = lerp3(self.texel(xa, ya), self.texel(xb, ya), ax);
        let bottom = lerp3(self.texel(xa, yb), self.texel(xb, yb), ax);
        lerp3(top, bottom, ay)
    }
}

/// `x.floor()` (equal in value; -0 comes back as 0), without the library call it costs on the baseline x86-64 target
/// (which has no SSE4.1 rounding instruction): every f32 of magnitude 2²³ or more is an
/// integer already.
fn floor(x: f32) -> f32 {
    if x.abs() < 8_388_608.0 {
        let t = x as i32 as f32;
        if t > x { t - 1.0 } else { t }
    } else {
        x
    }
}

fn lerp3(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t)
}

/// A coordinate brought into one period of the wrap, [0, 1) for repeat and [0, 2) for
/// mirrored repeat (up to rounding at the top), [-1, 2] for clamp, so the texel indices
/// [`wrap`] folds lie within one period of the image either side.
fn reduce(mode: Wrap, u: f32) -> f32 {
    match mode {
        Wrap::Repeat => u - floor(u),
        Wrap::MirroredRepeat => u - 2.0 * floor(u * 0.5),
        Wrap::ClampToEdge => u.clamp(-1.0, 2.0),
    }
}

/// A texel index from a [`reduce`]d coordinate, at most one period outside `0..n`, folded into
/// `0..n` by the wrap mode.
fn wrap(mode: Wrap, i: i32, n: i32) -> i32 {
    let period = |i: i32, p: i32| {
        if i < 0 {
            i + p
        } else if i >= p {
            i - p
        } else {
            i
        }
    };
    match mode {
        Wrap::Repeat => period(i, n),
        Wrap::ClampToEdge => i.clamp(0, n - 1),
        Wrap::MirroredRepeat => {
            let m = period(i, 2 * n);
            if m >= n { 2 * n - 1 - m } else { m }
        }
    }
}

/// A 2×2 PNG of one colour, for tests that need an image file.
#[cfg(test)]
#[allow(clippy::unwrap_used)] // encoding four pixels into memory cannot fail
pub(crate) fn solid_png(rgb: [u8; 3]) -> Vec<u8> {
    let mut out = Vec::new();
    image::RgbImage::from_pixel(2, 2, image::Rgb(rgb))
        .write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .unwrap();
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn two_by_one(wrap: Wrap, filter: Filter) -> Texture {
        Texture {
            name: "t".into(),
            width: 2,
            height: 1,
            rgba: vec![0, 0, 0, 255, 200, 100, 50, 255],
            wrap: [wrap; 2],
            filter,
        }
    }

    #[test]
    fn nearest_picks_the_texel_and_wraps() {
        let t = two_by_one(Wrap::Repeat, Filter::Nearest);
        assert_eq!(t.sample([0.25, 0.5]), [0.0; 3]);
        assert_eq!(t.sample([0.75, 0.5]), [200.0, 100.0, 50.0]);
        assert_eq!(t.sample([1.25, 0.5]), [0.0; 3], "repeat");
        assert_eq!(
            t.sample([-0.25, 0.5]),
            [200.0, 100.0, 50.0],
            "repeat below 0"
        );
        let c = two_by_one(Wrap::ClampToEdge, Filter::Nearest);
        assert_eq!(c.sample([7.0, 0.5]), [200.0, 100.0, 50.0]);
        assert_eq!(c.sample([-7.0, 0.5]), [0.0; 3]);
        let m = two_by_one(Wrap::MirroredRepeat, Filter::Nearest);
        assert_eq!(m.sample([1.25, 0.5]), [200.0, 100.0, 50.0], "mirrored");
        assert_eq!(m.sample([1.75, 0.5]), [0.0; 3], "mirrored");
    }

    #[test]
    fn floor_is_the_librarys() {
        for x in [
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.999_999_8,
            -2.999_999_8,
            8_388_607.5,
            -8_388_607.5,
            8_388_608.0,
            1e20,
            -1e20,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
        ] {
            assert_eq!(floor(x), x.floor(), "{x}");
        }
        assert!(floor(f32::NAN).is_nan());
        assert_eq!(floor(f32::NEG_INFINITY), f32::NEG_INFINITY);
    }

    #[test]
    fn linear_blends_between_texel_centres() {
        let t = two_by_one(Wrap::ClampToEdge, Filter::Linear);
        assert_eq!(t.sample([0.25, 0.5]), [0.0; 3], "at the first centre");
        assert_eq!(t.sample([0.5, 0.5]), [100.0, 50.0, 25.0], "half way");
        assert_eq!(t.sample([0.75, 0.5]), [200.0, 100.0, 50.0]);
        let r = two_by_one(Wrap::Repeat, Filter::Linear);
        assert_eq!(
            r.sample([0.0, 0.5]),
            [100.0, 50.0, 25.0],
            "wraps to the last texel"
        );
    }

    #[test]
    fn decode_reads_png_and_refuses_junk_and_giants() {
        let mut png_bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut png_bytes, 2, 1);
            enc.set_color(png::ColorType::Rgb);
            let mut w = enc.write_header().unwrap();
            w.write_image_data(&[1, 2, 3, 4, 5, 6]).unwrap();
        }
        let t = Texture::decode("a.png", &png_bytes, [Wrap::Repeat; 2], Filter::Linear).unwrap();
        assert_eq!((t.width, t.height), (2, 1));
        assert_eq!(t.rgba, vec![1, 2, 3, 255, 4, 5, 6, 255]);
        let junk = Texture::decode("j", b"not an image", [Wrap::Repeat; 2], Filter::Linear);
        assert!(junk.unwrap_err().contains("not a PNG or JPEG"));
        let truncated = Texture::decode(
            "c",
            &png_bytes[..png_bytes.len() - 12],
            [Wrap::Repeat; 2],
            Filter::Linear,
        );
        assert!(truncated.unwrap_err().contains("corrupt"));
        // A PNG one texel wider than the limit: refused from its header.
        let mut giant = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut giant, MAX_TEXTURE_SIDE + 1, 1);
            enc.set_color(png::ColorType::Grayscale);
            let mut w = enc.write_header().unwrap();
            w.write_image_data(&vec![0; MAX_TEXTURE_SIDE as usize + 1])
                .unwrap();
        }
        let err = Texture::decode("g", &giant, [Wrap::Repeat; 2], Filter::Linear).unwrap_err();
        assert!(err.contains("4096 px a side"), "{err}");
    }
}
