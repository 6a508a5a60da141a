//! Fits a furniture model into the box its placement gives it, as Sweet Home 3D does: the
//! model (y up, any units) is turned by its model rotation, stretched so its bounds fill the
//! box, mirrored if asked, and turned about the vertical.

use nalgebra::{Point2, Point3};

use super::obj::ObjModel;

/// The identity model rotation, row-major.
pub const NO_ROTATION: [f64; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

/// Where a model goes, in the world frame (z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// The box's centre on the floor plan [m].
    pub centre: Point2<f64>,
    /// Turn about z, counter-clockwise [rad]; at 0 the model's front (+z in the file) faces -y.
    pub yaw: f64,
    /// Width (along the model's x), depth (its z) and height (its y) [m].
    pub size: [f64; 3],
    /// Height of the box's bottom [m].
    pub bottom: f64,
    /// Mirrors the model along its width.
    pub mirrored: bool,
    /// The model's own rotation, row-major, applied before the fit.
    pub rotation: [f64; 9],
}

/// The model's positions placed by `fit`, in the order of `model.positions`.
pub fn place(model: &ObjModel, fit: &Fit) -> Vec<Point3<f64>> {
    let r = &fit.rotation;
    let rotated: Vec<[f64; 3]> = model
        .positions
        .iter()
        .map(|p| [0, 1, 2].map(|k| r[3 * k] * p[0] + r[3 * k + 1] * p[1] + r[3 * k + 2] * p[2]))
        .collect();
    let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
    for p in &rotated {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let [width, depth, height] = fit.size;
    let (s, c) = fit.yaw.sin_cos();
    rotated
        .iter()
        .map(|p| {
            let unit = [0, 1, 2].map(|k| {
                if hi[k] > lo[k] {
                    (p[k] - lo[k]) / (hi[k] - lo[k])
                } else {
                    0.5
                }
            });
            let mut x = (unit[0] - 0.5) * width;
            if fit.mirrored {
                x = -x;
            }
            // The file's +z (the front) is the world's -y before the turn.
            let y = -(unit[2] - 0.5) * depth;
            Point3::new(
                fit.centre.x + x * c - y * s,
                fit.centre.y + x * s + y * c,
                fit.bottom + unit[1] * height,
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn corner_model() -> ObjModel {
        ObjModel {
            positions: vec![[0.0, 0.0, 0.0], [10.0, 5.0, 2.0]],
            ..ObjModel::default()
        }
    }

    #[test]
    fn the_bounds_fill_the_box() {
        let fit = Fit {
            centre: Point2::new(1.0, 2.0),
            yaw: 0.0,
            size: [2.0, 1.0, 0.5],
            bottom: 0.1,
            mirrored: false,
            rotation: NO_ROTATION,
        };
        let p = place(&corner_model(), &fit);
        assert_eq!(p[0], Point3::new(0.0, 2.5, 0.1));
        assert_eq!(p[1], Point3::new(2.0, 1.5, 0.6));
    }

    #[test]
    fn a_quarter_turn_and_a_mirror() {
        let fit = Fit {
            centre: Point2::new(0.0, 0.0),
            yaw: std::f64::consts::FRAC_PI_2,
            size: [2.0, 1.0, 1.0],
            bottom: 0.0,
            mirrored: true,
            rotation: NO_ROTATION,
        };
        let p = place(&corner_model(), &fit);
        // Mirrored: the file's low x lands at +1 along the width, which the turn sends to +y.
        assert!(
            (p[0] - Point3::new(-0.5, 1.0, 0.0)).norm() < 1e-12,
            "{:?}",
            p[0]
        );
    }
}
