//! Where the route goes next, as an auxiliary target for the high level: the expert's
//! position a short and a longer while later, in the robot's frame now. The sub-goal labels
//! say only which way to turn at this instant, and they flip between left and right as the
//! heading wavers about the route; where the robot will be a few metres on says which door
//! the route takes, which is what a failed episode gets wrong (docs/results.md).

use super::odometry::relative;

/// How far ahead each target looks [ticks]: at the default 30 Hz, one second and three.
pub const LOOKAHEAD_TICKS: [usize; 2] = [30, 90];

/// Metres that read as 1 in each target: about as far as the expert drives in its horizon.
pub const LOOKAHEAD_SCALE_M: [f64; 2] = [1.0, 3.0];

/// Values a step: forward and leftward displacement at each horizon.
pub const LOOKAHEAD: usize = 2 * LOOKAHEAD_TICKS.len();

/// The targets at pose `now` `[x, y, yaw]`, given `later[i]`, the expert's pose
/// `LOOKAHEAD_TICKS[i]` ticks on (its last pose where the episode ends sooner) [m, m, rad].
pub fn lookahead(now: [f64; 3], later: [[f64; 3]; LOOKAHEAD_TICKS.len()]) -> [f32; LOOKAHEAD] {
    let mut out = [0.0; LOOKAHEAD];
    for (i, (pose, scale)) in later.iter().zip(LOOKAHEAD_SCALE_M).enumerate() {
        let moved = relative(now, *pose).translation;
        out[2 * i] = (moved.x / scale) as f32;
        out[2 * i + 1] = (moved.y / scale) as f32;
    }
    out
}

/// [`lookahead`] at tick `at` of an episode whose poses `pose(t)` run to tick `last`.
pub fn lookahead_along(
    at: usize,
    last: usize,
    pose: impl Fn(usize) -> [f64; 3],
) -> [f32; LOOKAHEAD] {
    let later = LOOKAHEAD_TICKS.map(|k| pose((at + k).min(last)));
    lookahead(pose(at), later)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f32; LOOKAHEAD], b: [f32; LOOKAHEAD]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6)
    }

    #[test]
    fn targets_read_in_the_robot_frame_and_stop_at_the_episode_end() {
        let half_pi = std::f64::consts::FRAC_PI_2;
        // Facing +y: 1 m along +y is 1 m ahead; 3 m along −x is 3 m to the left.
        let now = [2.0, 1.0, half_pi];
        let t = lookahead(now, [[2.0, 2.0, 0.0], [-1.0, 1.0, 0.0]]);
        assert!(close(t, [1.0, 0.0, 0.0, 1.0]), "{t:?}");
        // A route along +x at 0.05 m a tick, facing +x: 1.5 m and 4.5 m ahead, each over
        // its scale; near the end both horizons read the last pose.
        let along = |t: usize| [0.05 * t as f64, 0.0, 0.0];
        let t = lookahead_along(0, 200, along);
        assert!(close(t, [1.5, 0.0, 1.5, 0.0]), "{t:?}");
        let t = lookahead_along(190, 200, along);
        assert!(close(t, [0.5, 0.0, 0.5 / 3.0, 0.0]), "{t:?}");
        let t = lookahead_along(200, 200, along);
        assert!(close(t, [0.0; LOOKAHEAD]), "{t:?}");
    }
}
