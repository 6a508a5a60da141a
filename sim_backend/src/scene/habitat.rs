//! The one place y-up coordinates (glTF, Habitat, VLN-CE) meet the world's z up.
//!
//! A world point (x, y, z) is `[x, z, -y]` y-up. Habitat's agent looks down its local -z axis,
//! so a world yaw θ (counter-clockwise from +x) is a rotation of θ − 90° about +y.

use nalgebra::{Point3, Quaternion, UnitQuaternion, Vector3};

/// A world point as y-up `[x, y, z]`.
pub fn to_y_up(p: &Point3<f64>) -> [f64; 3] {
    [p.x, p.z, -p.y]
}

/// A y-up `[x, y, z]` as a world point.
pub fn from_y_up(p: [f64; 3]) -> Point3<f64> {
    Point3::new(p[0], -p[2], p[1])
}

/// A world yaw [rad] as a Habitat rotation quaternion `[x, y, z, w]`.
pub fn yaw_to_quaternion(yaw: f64) -> [f64; 4] {
    let half = (yaw - std::f64::consts::FRAC_PI_2) / 2.0;
    [0.0, half.sin(), 0.0, half.cos()]
}

/// A Habitat rotation quaternion `[x, y, z, w]` as a world yaw in (-π, π] [rad]: the heading of
/// the agent's forward axis on the floor, so a quaternion with some tilt still gives its yaw.
pub fn quaternion_to_yaw(q: [f64; 4]) -> f64 {
    let rotation = UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]));
    let forward = rotation * Vector3::new(0.0, 0.0, -1.0);
    (-forward.z).atan2(forward.x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_round_trip_exactly() {
        for p in [
            Point3::new(1.25, -3.5, 0.75),
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(-7.1, 2.2, 1.5),
        ] {
            assert_eq!(from_y_up(to_y_up(&p)), p);
        }
        // Up is up in both.
        assert_eq!(to_y_up(&Point3::new(0.0, 0.0, 2.0)), [0.0, 2.0, -0.0]);
    }

    #[test]
    fn yaw_round_trips_through_quaternions() {
        for i in -17..=17 {
            let yaw = f64::from(i) * 0.18;
            let back = quaternion_to_yaw(yaw_to_quaternion(yaw));
            let diff = (back - yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(diff.abs() < 1e-12, "{yaw} -> {back}");
        }
    }

    #[test]
    fn identity_quaternion_faces_world_plus_y() {
        // Habitat's identity looks down -z (y-up), which is world +y: a yaw of 90°.
        let yaw = quaternion_to_yaw([0.0, 0.0, 0.0, 1.0]);
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
