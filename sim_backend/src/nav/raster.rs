//! Conservative rasterisation of mesh triangles onto the grid.

use nalgebra::Point3;

/// Clips a triangle to the slab `lo <= z <= hi` and returns the outline of what is left,
/// projected on the floor plane; empty when nothing is left.
pub fn clip_to_slab(tri: [Point3<f32>; 3], lo: f64, hi: f64) -> Vec<[f64; 2]> {
    let mut poly: Vec<[f64; 3]> = tri
        .iter()
        .map(|p| [f64::from(p.x), f64::from(p.y), f64::from(p.z)])
        .collect();
    poly = clip(&poly, |p| p[2] - lo);
    poly = clip(&poly, |p| hi - p[2]);
    poly.iter().map(|p| [p[0], p[1]]).collect()
}

/// Sutherland–Hodgman against one plane: keeps the side where `side(p) >= 0`.
fn clip(poly: &[[f64; 3]], side: impl Fn(&[f64; 3]) -> f64) -> Vec<[f64; 3]> {
    let mut out = Vec::with_capacity(poly.len() + 2);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let (da, db) = (side(&a), side(&b));
        if da >= 0.0 {
            out.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            let t = da / (da - db);
            out.push([0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t));
        }
    }
    out
}

/// The x extent of a convex outline within the band `y0 <= y <= y1`, if it reaches the band.
pub fn x_range_in_band(poly: &[[f64; 2]], y0: f64, y1: f64) -> Option<(f64, f64)> {
    let mut range: Option<(f64, f64)> = None;
    let mut take = |x: f64| {
        range = Some(range.map_or((x, x), |(lo, hi)| (lo.min(x), hi.max(x))));
    };
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if a[1] >= y0 && a[1] <= y1 {
            take(a[0]);
        }
        for y in [y0, y1] {
            if (a[1] - y) * (b[1] - y) < 0.0 {
                take(a[0] + (b[0] - a[0]) * (y - a[1]) / (b[1] - a[1]));
            }
        }
    }
    range
}

/// Whether `p` lies inside (or on) the triangle `t`, on the floor plane.
pub fn in_triangle(t: [[f64; 2]; 3], p: [f64; 2]) -> bool {
    let cross = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
        (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    };
    let d = [
        cross(t[0], t[1], p),
        cross(t[1], t[2], p),
        cross(t[2], t[0], p),
    ];
    let neg = d.iter().any(|&v| v < 0.0);
    let pos = d.iter().any(|&v| v > 0.0);
    !(neg && pos)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slab_clipping_keeps_the_middle_of_a_wall() {
        let tri = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
            Point3::new(0.0, 0.0, 2.0),
        ];
        let poly = clip_to_slab(tri, 0.5, 1.0);
        assert!(!poly.is_empty());
        let xs: Vec<f64> = poly.iter().map(|p| p[0]).collect();
        let max = xs.iter().cloned().fold(f64::MIN, f64::max);
        assert!((max - 1.5).abs() < 1e-9, "widest at z = 0.5: {xs:?}");
        assert!(clip_to_slab(tri, 2.5, 3.0).is_empty());
    }

    #[test]
    fn band_range_of_a_diagonal_segment() {
        let seg = [[0.0, 0.0], [10.0, 10.0]];
        let (lo, hi) = x_range_in_band(&seg, 2.0, 3.0).unwrap();
        assert!((lo - 2.0).abs() < 1e-9 && (hi - 3.0).abs() < 1e-9);
        assert!(x_range_in_band(&seg, 11.0, 12.0).is_none());
    }
}
