//! What the robot's own motion tells the high level: where it is and which way it faces in the
//! frame of its episode's start pose, and how long the episode has run. A robot has this from
//! its wheel odometry; the frames alone leave the high level guessing whether a turn the
//! instruction names is done or the room it names is near.

use nalgebra::{Isometry2, Vector2};

/// Features a step: forward and leftward displacement from the start, the sine and cosine of
/// the heading turned since, and the ticks elapsed.
pub const ODOMETRY: usize = 5;

/// Metres of displacement that read as 1: about half an episode's path.
pub const DISPLACEMENT_SCALE_M: f64 = 5.0;

/// Ticks that read as 1: about an expert episode's length.
pub const TICK_SCALE: f64 = 500.0;

/// The features of pose `pose` `[x, y, yaw]` at tick `tick` of an episode that began at
/// `start` [m, m, rad].
pub fn odometry(start: [f64; 3], pose: [f64; 3], tick: u64) -> [f32; ODOMETRY] {
    let moved = relative(start, pose);
    let turned = moved.rotation.angle();
    [
        (moved.translation.x / DISPLACEMENT_SCALE_M) as f32,
        (moved.translation.y / DISPLACEMENT_SCALE_M) as f32,
        turned.sin() as f32,
        turned.cos() as f32,
        (tick as f64 / TICK_SCALE) as f32,
    ]
}

/// Pose `to` `[x, y, yaw]` in the frame of pose `from` (x forward, y to the left).
pub fn relative(from: [f64; 3], to: [f64; 3]) -> Isometry2<f64> {
    let frame = |p: [f64; 3]| Isometry2::new(Vector2::new(p[0], p[1]), p[2]);
    frame(from).inverse() * frame(to)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f32; ODOMETRY], b: [f32; ODOMETRY]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6)
    }

    #[test]
    fn motion_reads_in_the_start_frame() {
        let half_pi = std::f64::consts::FRAC_PI_2;
        // At the start: nothing moved, nothing turned.
        let start = [3.0, -2.0, half_pi];
        assert!(close(odometry(start, start, 0), [0.0, 0.0, 0.0, 1.0, 0.0]));
        // Facing +y, 5 m along +y is 5 m ahead; 5 m along −x is 5 m to the left.
        let ahead = odometry(start, [3.0, 3.0, half_pi], 250);
        assert!(close(ahead, [1.0, 0.0, 0.0, 1.0, 0.5]), "{ahead:?}");
        let left = odometry(start, [-2.0, -2.0, 0.0], 500);
        assert!(close(left, [0.0, 1.0, -1.0, 0.0, 1.0]), "{left:?}");
        // The same motion from anywhere else reads the same.
        let elsewhere = odometry([0.0, 0.0, 0.0], [0.0, 5.0, -half_pi], 500);
        assert!(close(elsewhere, left), "{elsewhere:?}");
    }
}
