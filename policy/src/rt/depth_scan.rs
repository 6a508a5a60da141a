//! A planar range scan from a depth frame, as `depthimage_to_laserscan` makes one for a ROS
//! robot: for each of a few bands of image columns, how far the nearest thing the robot's body
//! could hit lies. Pixels whose hit is floor (below [`FLOOR_BAND_M`]) or above the robot are
//! left out, so a table top at 0.7 m counts and the floor under it does not.
//!
//! The HCM's low level reads it beside its global features: the frame's CNN features say what
//! the scene is, the scan says where the furniture next to the robot is.

/// Hits lower than this above the floor are floor [m].
pub const FLOOR_BAND_M: f32 = 0.1;
/// Ranges are clipped to this and read as a share of it, 1 meaning nothing nearer [m].
pub const RANGE_M: f32 = 3.0;
/// The most bands a scan may have.
pub const MAX_BINS: usize = 64;

/// The bands a scan has and the camera it is measured with; weights record it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanSpec {
    /// Bands of image columns, left to right in the image (from the robot's left).
    pub bins: usize,
    /// Horizontal field of view [°]; pixels are square.
    pub hfov_deg: f64,
    /// Optical centre above the floor [m].
    pub camera_height_m: f64,
    /// Hits higher than this above the floor are above the robot [m].
    pub top_m: f64,
}

/// The scan of one `h × w` depth frame, `depth_m(pixel)` the depth along the optical axis [m]
/// of pixel `v·w + u`, into `out` (`spec.bins` values in [0, 1]: the nearest range in each band
/// over [`RANGE_M`]). Depths that are not positive and finite are left out. Allocates nothing.
pub fn scan(spec: &ScanSpec, depth_m: impl Fn(usize) -> f32, h: usize, w: usize, out: &mut [f32]) {
    out.fill(1.0);
    let bins = out.len().min(spec.bins);
    if bins == 0 || w == 0 {
        return;
    }
    let f = w as f32 / 2.0 / (spec.hfov_deg.to_radians() as f32 / 2.0).tan();
    let (camera, top) = (spec.camera_height_m as f32, spec.top_m as f32);
    for v in 0..h {
        let down = (v as f32 + 0.5 - h as f32 / 2.0) / f;
        for u in 0..w {
            let d = depth_m(v * w + u);
            if !(d.is_finite() && d > 0.0) {
                continue;
            }
            let height = camera - d * down;
            if !(FLOOR_BAND_M..=top).contains(&height) {
                continue;
            }
            let across = d * (u as f32 + 0.5 - w as f32 / 2.0) / f;
            let range = (d * d + across * across).sqrt() / RANGE_M;
            let bin = &mut out[u * bins / w];
            *bin = bin.min(range);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: ScanSpec = ScanSpec {
        bins: 4,
        hfov_deg: 90.0,
        camera_height_m: 1.25,
        top_m: 1.5,
    };

    /// The depth a flat floor gives pixel row `v` of an `h`-row frame at 90° (infinite above
    /// the horizon).
    fn floor_depth(v: usize, h: usize) -> f32 {
        let down = (v as f32 + 0.5 - h as f32 / 2.0) / (h as f32 / 2.0);
        if down > 0.0 {
            1.25 / down
        } else {
            f32::INFINITY
        }
    }

    #[test]
    fn an_empty_floor_reads_as_nothing_near() {
        let (h, w) = (32, 32);
        let mut out = [0.0; 4];
        scan(&SPEC, |i| floor_depth(i / w, h), h, w, &mut out);
        assert_eq!(out, [1.0; 4]);
    }

    #[test]
    fn a_box_on_the_right_shows_in_the_right_bands_at_its_range() {
        let (h, w) = (32, 32);
        // A wall 1.2 m ahead filling the right half of the frame, floor on the left.
        let depth = |i: usize| {
            let (v, u) = (i / w, i % w);
            if u >= w / 2 { 1.2 } else { floor_depth(v, h) }
        };
        let mut out = [0.0; 4];
        scan(&SPEC, depth, h, w, &mut out);
        assert_eq!(&out[..2], [1.0, 1.0]);
        // The nearest column of band 2 sits just right of the centre: almost straight ahead.
        assert!((out[2] * RANGE_M - 1.2).abs() < 0.01, "{out:?}");
        assert!(
            out[3] * RANGE_M > 1.2 && out[3] * RANGE_M < 1.2 * 2f32.sqrt(),
            "{out:?}"
        );
    }

    #[test]
    fn hits_above_the_robot_and_bad_depths_are_left_out() {
        let (h, w) = (16, 16);
        // Everything 0.5 m ahead, but only the rows above the robot's top, plus NaN and 0.
        let depth = |i: usize| match i % 3 {
            0 => f32::NAN,
            1 => 0.0,
            _ => {
                let v = i / w;
                let down = (v as f32 + 0.5 - 8.0) / 8.0;
                if 1.25 - 0.5 * down > 1.5 {
                    0.5
                } else {
                    f32::INFINITY
                }
            }
        };
        let mut out = [0.0; 4];
        scan(&SPEC, depth, h, w, &mut out);
        assert_eq!(out, [1.0; 4]);
    }

    #[test]
    fn ranges_past_the_limit_clip_to_one() {
        let mut out = [0.0; 2];
        scan(&ScanSpec { bins: 2, ..SPEC }, |_| 9.0, 8, 8, &mut out);
        assert_eq!(out, [1.0, 1.0]);
    }
}
