//! A demonstration played mirrored, left for right (`train.mirror_probability`). Mirroring
//! the world about the robot's heading at the start flips every frame's columns, swaps the
//! left and right turns, negates the turn rate and the sideways part of the motion, and
//! swaps "left" and "right" in the instruction; everything else reads the same. The camera
//! looks along the robot's heading, centred, so a mirrored frame is what the mirrored scene
//! renders.

use robovln_sim::oracle::HighLevelAction;

use super::lanes::Tokens;

/// The words a mirror swaps.
pub const LEFT: &str = "left";
pub const RIGHT: &str = "right";

/// What a stream of lanes needs to play some episodes mirrored.
pub struct Mirror<'a> {
    /// Every episode's instruction tokens with "left" and "right" swapped.
    pub tokens: &'a Tokens,
    /// Whether the next episode to start is mirrored.
    pub pick: &'a mut dyn FnMut() -> bool,
}

/// Reverses the pixel order of every row of `frame`, rows of `width` pixels of `channels`
/// values each.
pub fn flip_rows<T: Copy>(frame: &mut [T], width: usize, channels: usize) {
    for row in frame.chunks_exact_mut(width * channels) {
        for x in 0..width / 2 {
            let (a, b) = (x * channels, (width - 1 - x) * channels);
            for c in 0..channels {
                row.swap(a + c, b + c);
            }
        }
    }
}

/// The oracle's label in the mirrored world.
pub fn subgoal(label: u8) -> u8 {
    const L: u8 = HighLevelAction::Left as u8;
    const R: u8 = HighLevelAction::Right as u8;
    match label {
        L => R,
        R => L,
        other => other,
    }
}

/// `[v, ω]` in the mirrored world.
pub fn action([v, w]: [f32; 2]) -> [f32; 2] {
    [v, -w]
}

/// A pose `[x, y, yaw]` mirrored about the world's x axis. Odometry reads motion relative to
/// the start pose, so mirroring both about any one line mirrors it about the start heading.
pub fn pose([x, y, yaw]: [f32; 3]) -> [f32; 3] {
    [x, -y, -yaw]
}

/// Token `t` of an instruction with the indices `(left, right)` of the two words swapped.
pub fn swap_token(t: u32, (left, right): (u32, u32)) -> u32 {
    if t == left {
        right
    } else if t == right {
        left
    } else {
        t
    }
}

/// `text` with the whole words "left" and "right" swapped, in any case.
pub fn swap_words(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut word = String::new();
    let flush = |word: &mut String, out: &mut String| {
        let swapped = match word.to_ascii_lowercase().as_str() {
            LEFT => Some(RIGHT),
            RIGHT => Some(LEFT),
            _ => None,
        };
        match swapped {
            Some(w) if word.starts_with(|c: char| c.is_ascii_uppercase()) => {
                out.push_str(&w[..1].to_ascii_uppercase());
                out.push_str(&w[1..]);
            }
            Some(w) => out.push_str(w),
            None => out.push_str(word),
        }
        word.clear();
    };
    for c in text.chars() {
        if c.is_alphanumeric() {
            word.push(c);
        } else {
            flush(&mut word, &mut out);
            out.push(c);
        }
    }
    flush(&mut word, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_flips_column_for_column_and_keeps_its_channels_together() {
        // Two rows of three RGB pixels, pixel p of row r is [10r + p; 3] with channel offsets.
        let mut rgb: Vec<u8> = (0..2u8)
            .flat_map(|r| (0..3u8).flat_map(move |p| [10 * r + p, 100 + p, 200 + p]))
            .collect();
        flip_rows(&mut rgb, 3, 3);
        let want: Vec<u8> = (0..2u8)
            .flat_map(|r| {
                (0..3u8)
                    .rev()
                    .flat_map(move |p| [10 * r + p, 100 + p, 200 + p])
            })
            .collect();
        assert_eq!(rgb, want);
        let mut depth = vec![1u16, 2, 3, 4, 5, 6, 7, 8];
        flip_rows(&mut depth, 4, 1);
        assert_eq!(depth, [4, 3, 2, 1, 8, 7, 6, 5]);
        flip_rows(&mut depth, 4, 1);
        assert_eq!(depth, [1, 2, 3, 4, 5, 6, 7, 8], "twice is the identity");
    }

    #[test]
    fn turns_swap_and_the_rest_stays() {
        use HighLevelAction::*;
        for (a, b) in [
            (Forward, Forward),
            (Left, Right),
            (Right, Left),
            (Stop, Stop),
        ] {
            assert_eq!(subgoal(a as u8), b as u8);
        }
        assert_eq!(action([0.5, 0.25]), [0.5, -0.25]);
        assert_eq!(pose([1.0, 2.0, 0.5]), [1.0, -2.0, -0.5]);
    }

    #[test]
    fn a_mirrored_start_reads_turns_and_sideways_motion_negated() {
        use robovln_policy::model::odometry::odometry;
        let start = [3.0f32, -2.0, 0.7];
        let here = [4.0f32, -1.0, 1.9];
        let f = |p: [f32; 3]| p.map(f64::from);
        let plain = odometry(f(start), f(here), 40);
        let mirrored = odometry(f(pose(start)), f(pose(here)), 40);
        let want = [plain[0], -plain[1], -plain[2], plain[3], plain[4]];
        for (m, w) in mirrored.iter().zip(want) {
            assert!((m - w).abs() < 1e-6, "{mirrored:?} against {want:?}");
        }
    }

    #[test]
    fn the_two_word_indices_swap_and_no_other() {
        let tokens = [57, 4, 75, 94, 3, 55, 0];
        let swapped: Vec<u32> = tokens.iter().map(|&t| swap_token(t, (55, 75))).collect();
        assert_eq!(swapped, [57, 4, 55, 94, 3, 75, 0]);
    }

    #[test]
    fn only_the_whole_words_swap() {
        assert_eq!(
            swap_words("Turn left, then bear right into the leftover room. Left!"),
            "Turn right, then bear left into the leftover room. Right!"
        );
        assert_eq!(swap_words(""), "");
    }
}
