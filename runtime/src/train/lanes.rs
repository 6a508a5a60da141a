//! Demonstration episodes streamed into `B` lanes of truncated-BPTT windows. Each lane plays
//! one episode window by window; when it ends, the lane takes the next episode and marks the
//! window a start (its LSTM states are zeroed). Lanes whose episode ends first are padded to
//! the window's length, and a lane with nothing left to play is all padding.

use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::rc::Rc;

use robovln_policy::feature_maps::FeatureMaps;
use robovln_policy::model::lookahead::{LOOKAHEAD, lookahead_along};
use robovln_policy::model::odometry::odometry;
use robovln_policy::model::pretrained::minilm::MiniLm;
use robovln_policy::model::top_down::{MAP_CELLS, MapSpec, TopDownMap};
use robovln_policy::model::trainer::Batch;
use robovln_policy::rt::low_level::NO_SUBGOAL;

use super::mirror::{self, Mirror};
use crate::dataset::DatasetError;
use crate::demos::{self, Chunk};

/// Episode instruction tokens by episode id, trailing padding removed.
pub type Tokens = BTreeMap<u64, Vec<u32>>;

struct Playing {
    chunk: Rc<Chunk>,
    /// The episode's first and last-plus-one step in its chunk, and the next step to play.
    from: usize,
    to: usize,
    at: usize,
    tokens: Rc<Vec<u32>>,
    /// Played left for right ([`mirror`]).
    mirrored: bool,
    /// The episode's top-down memory so far, when batches carry one.
    map: Option<TopDownMap>,
}

/// How windows are cut.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneSpec {
    /// Lanes side by side, and steps a window.
    pub lanes: usize,
    pub window: usize,
    /// Batches carry the chunks' cached RGB feature maps (which every chunk must hold).
    pub rgb_maps: bool,
    /// Batches carry the top-down memory ([`robovln_policy::model::top_down`]) built with
    /// this camera from the frames of the steps the high level answers, one in `period`, as
    /// the reasoner builds it from the frames it is sent.
    pub top_down: Option<MapSpec>,
    pub period: usize,
}

/// Episodes of a list of chunks, in a given order, played in lanes.
pub struct Lanes<'a> {
    dir: &'a Path,
    chunks: VecDeque<String>,
    pending: VecDeque<(Rc<Chunk>, usize)>,
    lanes: Vec<Option<Playing>>,
    window: usize,
    rgb_maps: bool,
    top_down: Option<MapSpec>,
    period: usize,
    tokens: &'a Tokens,
    shuffle: &'a mut dyn FnMut(&mut Vec<usize>),
    mirror: Option<Mirror<'a>>,
}

impl<'a> Lanes<'a> {
    /// `chunks` in play order; `shuffle` orders the episodes of each chunk as it is read.
    pub fn new(
        dir: &'a Path,
        chunks: &[String],
        spec: LaneSpec,
        tokens: &'a Tokens,
        shuffle: &'a mut dyn FnMut(&mut Vec<usize>),
    ) -> Self {
        Self {
            dir,
            chunks: chunks.iter().cloned().collect(),
            pending: VecDeque::new(),
            lanes: (0..spec.lanes.max(1)).map(|_| None).collect(),
            window: spec.window.max(1),
            rgb_maps: spec.rgb_maps,
            top_down: spec.top_down,
            period: spec.period.max(1),
            tokens,
            shuffle,
            mirror: None,
        }
    }

    /// Plays the episodes that `mirror.pick` picks mirrored, as each starts. Refused over
    /// cached RGB feature maps, which cannot be flipped as frames can.
    pub fn mirrored(self, mirror: Mirror<'a>) -> Result<Self, DatasetError> {
        if self.rgb_maps {
            return Err(DatasetError::BadInput(format!(
                "train.mirror_probability: {} caches MobileNetV2's feature maps, which cannot be \
                 mirrored; set it to 0",
                self.dir.display()
            )));
        }
        Ok(Self {
            mirror: Some(mirror),
            ..self
        })
    }

    /// The next episode to start, reading the next chunk when the last is used up.
    fn next_episode(&mut self) -> Result<Option<Playing>, DatasetError> {
        while self.pending.is_empty() {
            let Some(name) = self.chunks.pop_front() else {
                return Ok(None);
            };
            let chunk = Rc::new(demos::read_chunk(self.dir, &name)?);
            if self.rgb_maps && chunk.rgb_map.is_none() {
                return Err(DatasetError::BadInput(format!(
                    "{}: caches no RGB feature maps, though the manifest says its chunks do",
                    self.dir.join(&name).display()
                )));
            }
            let mut order: Vec<usize> = (0..chunk.episode_id.len()).collect();
            (self.shuffle)(&mut order);
            self.pending
                .extend(order.into_iter().map(|e| (Rc::clone(&chunk), e)));
        }
        let Some((chunk, e)) = self.pending.pop_front() else {
            return Ok(None);
        };
        let id = chunk.episode_id[e];
        let mirrored = self.mirror.as_mut().is_some_and(|m| (m.pick)());
        let tokens = match (&self.mirror, mirrored) {
            (Some(m), true) => m.tokens,
            _ => self.tokens,
        };
        let tokens = tokens.get(&id).ok_or_else(|| {
            DatasetError::BadInput(format!(
                "{}: episode {id} is not in the dataset's split",
                self.dir.display()
            ))
        })?;
        let (from, to) = (chunk.offset[e] as usize, chunk.offset[e + 1] as usize);
        Ok(Some(Playing {
            chunk,
            from,
            to,
            at: from,
            tokens: Rc::new(tokens.clone()),
            mirrored,
            map: self.top_down.map(TopDownMap::new),
        }))
    }

    /// The next window of every lane; `None` once every episode has been played.
    pub fn next_batch(&mut self) -> Result<Option<Batch>, DatasetError> {
        let mut starts = vec![false; self.lanes.len()];
        for (k, start) in starts.iter_mut().enumerate() {
            if self.lanes[k].as_ref().is_none_or(|p| p.at >= p.to) {
                self.lanes[k] = self.next_episode()?;
                *start = true;
            }
        }
        let steps = self
            .lanes
            .iter()
            .flatten()
            .map(|p| (p.to - p.at).min(self.window))
            .max()
            .unwrap_or(0);
        if steps == 0 {
            return Ok(None);
        }
        let Some(first) = self.lanes.iter().flatten().next() else {
            return Ok(None);
        };
        let (h, w) = (first.chunk.height, first.chunk.width);
        let px = h * w;
        let b = self.lanes.len();
        let token_len = self
            .lanes
            .iter()
            .flatten()
            .map(|p| p.tokens.len())
            .max()
            .unwrap_or(1)
            .max(1);
        let rgb_maps = match (&first.chunk.rgb_map, self.rgb_maps) {
            (Some(m), true) => Some(FeatureMaps {
                values: vec![half::f16::ZERO; b * steps * m.per_map()],
                ..FeatureMaps::new(m.channels, m.height, m.width)
            }),
            _ => None,
        };
        let mut batch = Batch {
            lanes: b,
            steps,
            height: h,
            width: w,
            rgb: vec![0; b * steps * px * 3],
            depth_mm: vec![0; b * steps * px],
            rgb_maps,
            tokens: vec![0; b * token_len],
            token_len,
            subgoal: vec![0; b * steps],
            previous_subgoal: vec![NO_SUBGOAL as u32; b * steps],
            action: vec![[0.0; 2]; b * steps],
            previous_action: vec![[0.0; 2]; b * steps],
            odometry: vec![odometry([0.0; 3], [0.0; 3], 0); b * steps],
            map: match self.top_down {
                Some(spec) => vec![0.0; b * steps * MAP_CELLS * spec.channels()],
                None => Vec::new(),
            },
            stop: vec![0.0; b * steps],
            progress: vec![0.0; b * steps],
            lookahead: vec![[0.0; LOOKAHEAD]; b * steps],
            valid: vec![0.0; b * steps],
            expert: vec![0.0; b * steps],
            starts,
        };
        for (lane, slot) in self.lanes.iter_mut().enumerate() {
            let Some(p) = slot else { continue };
            let n = (p.to - p.at).min(steps);
            let c = &p.chunk;
            let last = (p.to - p.from).saturating_sub(1).max(1) as f32;
            let m = p.mirrored;
            let pose = |t: usize| {
                if m {
                    mirror::pose(c.pose[t])
                } else {
                    c.pose[t]
                }
                .map(f64::from)
            };
            let action = |t: usize| {
                if m {
                    mirror::action(c.action[t])
                } else {
                    c.action[t]
                }
            };
            let subgoal = |t: usize| {
                u32::from(if m {
                    mirror::subgoal(c.subgoal[t])
                } else {
                    c.subgoal[t]
                })
            };
            let start = pose(p.from);
            batch.tokens[lane * token_len..lane * token_len + p.tokens.len()]
                .copy_from_slice(&p.tokens);
            for k in 0..n {
                let (src, dst) = (p.at + k, lane * steps + k);
                let rgb = &mut batch.rgb[dst * px * 3..(dst + 1) * px * 3];
                rgb.copy_from_slice(&c.rgb[src * px * 3..(src + 1) * px * 3]);
                let depth = &mut batch.depth_mm[dst * px..(dst + 1) * px];
                depth.copy_from_slice(&c.depth_mm[src * px..(src + 1) * px]);
                if m {
                    mirror::flip_rows(rgb, w, 3);
                    mirror::flip_rows(depth, w, 1);
                }
                if let (Some(to), Some(from)) = (batch.rgb_maps.as_mut(), c.rgb_map.as_ref()) {
                    let per = to.per_map();
                    if from.per_map() != per {
                        return Err(DatasetError::BadInput(format!(
                            "{}: chunks cache RGB feature maps of different shapes",
                            self.dir.display()
                        )));
                    }
                    to.values[dst * per..(dst + 1) * per].copy_from_slice(from.map(src));
                }
                batch.subgoal[dst] = subgoal(src);
                batch.action[dst] = action(src);
                batch.stop[dst] = f32::from(c.stop[src]);
                batch.progress[dst] = (src - p.from) as f32 / last;
                batch.lookahead[dst] = lookahead_along(src, p.to - 1, pose);
                batch.odometry[dst] = odometry(start, pose(src), (src - p.from) as u64);
                if let Some(map) = p.map.as_mut()
                    && (src - p.from).is_multiple_of(self.period)
                {
                    let per = MAP_CELLS * map.spec().channels();
                    let depth = &batch.depth_mm[dst * px..(dst + 1) * px];
                    let rgb = &batch.rgb[dst * px * 3..(dst + 1) * px * 3];
                    map.observe(pose(src), rgb, |i| f64::from(depth[i]) / 1000.0, h, w);
                    map.egocentric(pose(src), &mut batch.map[dst * per..(dst + 1) * per]);
                }
                batch.valid[dst] = 1.0;
                batch.expert[dst] = f32::from(c.expert[src]);
                if src > p.from {
                    batch.previous_subgoal[dst] = subgoal(src - 1);
                    batch.previous_action[dst] = action(src - 1);
                }
            }
            p.at += n;
        }
        Ok(Some(batch))
    }
}

/// The instruction tokens of every episode of a dataset split, cut to `max_tokens`, and the
/// size of the dataset's vocabulary: its word indices, or with `wordpiece` MiniLM's ids of the
/// instruction's text. `mirrored` swaps "left" and "right" in every instruction first.
pub fn split_tokens(
    data: &Path,
    split: crate::dataset::Split,
    max_tokens: usize,
    wordpiece: Option<&MiniLm>,
    mirrored: bool,
) -> Result<(Tokens, usize), DatasetError> {
    let loaded = crate::dataset::check::load_split(data, split)?;
    let words = loaded
        .episodes
        .vocabulary
        .as_ref()
        .map_or(&[][..], |v| &v.words[..]);
    let vocabulary = words.len();
    if vocabulary < 2 {
        return Err(DatasetError::BadInput(format!(
            "{}: no vocabulary; rebuild the dataset with `robovln dataset build`",
            loaded.file.display()
        )));
    }
    let swap = if mirrored {
        let index = |word| word_index(words, word, &loaded.file);
        Some((index(mirror::LEFT)?, index(mirror::RIGHT)?))
    } else {
        None
    };
    if let Some(m) = wordpiece {
        let tokens = loaded
            .episodes
            .episodes
            .iter()
            .map(|e| {
                let text = if mirrored {
                    mirror::swap_words(&e.instruction_text)
                } else {
                    e.instruction_text.clone()
                };
                m.tokens(&text, max_tokens)
                    .map(|t| (e.episode_id, t))
                    .map_err(|err| {
                        DatasetError::Runtime(format!("episode {}: {err}", e.episode_id))
                    })
            })
            .collect::<Result<_, _>>()?;
        return Ok((tokens, vocabulary));
    }
    let tokens = loaded
        .episodes
        .episodes
        .iter()
        .map(|e| {
            let mut t: Vec<u32> = e
                .instruction_tokens
                .iter()
                .take(max_tokens)
                .map(|&t| swap.map_or(t, |pair| mirror::swap_token(t, pair)))
                .collect();
            while t.last() == Some(&0) {
                t.pop();
            }
            (e.episode_id, t)
        })
        .collect();
    Ok((tokens, vocabulary))
}

/// The index of `word` in a vocabulary read from `file`, which mirroring needs.
fn word_index(words: &[String], word: &str, file: &Path) -> Result<u32, DatasetError> {
    let found = words.iter().position(|w| w == word);
    found.map(|i| i as u32).ok_or_else(|| {
        DatasetError::BadInput(format!(
            "{}: no \"{word}\" in the vocabulary, so instructions cannot be mirrored; set \
             train.mirror_probability = 0",
            file.display()
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use robovln_policy::model::odometry::{DISPLACEMENT_SCALE_M, TICK_SCALE};

    /// A chunk of two episodes, 3 and 5 steps, whose step `t` has action `[t, 0]`, every
    /// value of its map `t`, and its pose `t` metres along x.
    fn chunk() -> Chunk {
        let mut c = Chunk::new(1, 1);
        let mut maps = FeatureMaps::new(2, 1, 1);
        for t in 0..8u8 {
            c.rgb.extend([t; 3]);
            c.depth_mm.push(u16::from(t));
            c.subgoal.push(0);
            c.action.push([f32::from(t), 0.0]);
            c.stop.push(0);
            c.pose.push([f32::from(t), 0.0, 0.0]);
            c.expert.push(1);
            maps.values.extend([half::f16::from_f32(f32::from(t)); 2]);
        }
        c.episode_id = vec![10, 11];
        c.offset = vec![0, 3, 8];
        c.rgb_map = Some(maps);
        c
    }

    #[test]
    fn every_step_of_a_window_carries_its_own_cached_map_and_padding_none() {
        let dir = tempfile::tempdir().unwrap();
        let name = demos::write_chunk(dir.path(), "train", 0, &chunk()).unwrap();
        let tokens: Tokens = [(10, vec![1]), (11, vec![2])].into_iter().collect();
        let mut keep = |_: &mut Vec<usize>| {};
        let spec = LaneSpec {
            lanes: 2,
            window: 2,
            rgb_maps: true,
            top_down: None,
            period: 1,
        };
        let mut lanes = Lanes::new(dir.path(), &[name], spec, &tokens, &mut keep);
        let mut seen = 0;
        let mut ticks_seen = Vec::new();
        while let Some(b) = lanes.next_batch().unwrap() {
            let maps = b.rgb_maps.as_ref().unwrap();
            assert_eq!(maps.len(), b.lanes * b.steps);
            for k in 0..b.lanes * b.steps {
                let want = if b.valid[k] > 0.0 {
                    b.action[k][0]
                } else {
                    0.0
                };
                assert!(maps.map(k).iter().all(|v| v.to_f32() == want), "slot {k}");
                // A metre a tick from the episode's own start, in whichever window.
                let [ahead, _, _, _, ticks] = b.odometry[k];
                let (metres, ticks) = (
                    f64::from(ahead) * DISPLACEMENT_SCALE_M,
                    f64::from(ticks) * TICK_SCALE,
                );
                assert!((metres - ticks).abs() < 1e-4, "slot {k}");
                seen += usize::from(b.valid[k] > 0.0);
                if b.valid[k] > 0.0 {
                    ticks_seen.push(ticks);
                }
            }
        }
        assert_eq!(seen, 8);
        // Ticks 0–2 of the first episode and 0–4 of the second: each counts from its own.
        let ticks: f64 = ticks_seen.iter().sum();
        assert!((ticks - 13.0).abs() < 1e-3, "{ticks_seen:?}");
        // Without `rgb_maps` the batches carry none, and a chunk without maps is refused
        // when they are asked for.
        let mut plain = chunk();
        plain.rgb_map = None;
        let name = demos::write_chunk(dir.path(), "train", 1, &plain).unwrap();
        let mut lanes = Lanes::new(
            dir.path(),
            std::slice::from_ref(&name),
            spec,
            &tokens,
            &mut keep,
        );
        let err = lanes.next_batch().unwrap_err().to_string();
        assert!(
            err.contains(&name) && err.contains("caches no RGB feature maps"),
            "{err}"
        );
        let spec = LaneSpec {
            rgb_maps: false,
            ..spec
        };
        let mut lanes = Lanes::new(dir.path(), &[name], spec, &tokens, &mut keep);
        assert!(lanes.next_batch().unwrap().unwrap().rgb_maps.is_none());
    }

    #[test]
    fn a_mirrored_episode_plays_left_for_right_and_the_next_as_it_was() {
        use robovln_sim::oracle::HighLevelAction::{Forward, Left, Right};
        // Two episodes of two steps in frames one row of two pixels: the left pixel dark,
        // the right one bright. Both turn left while driving along a curve to the left.
        let mut c = Chunk::new(2, 1);
        for t in 0..4u8 {
            c.rgb.extend([10, 11, 12, 200, 201, 202]);
            c.depth_mm.extend([1000, 3000]);
            c.subgoal
                .push(if t % 2 == 0 { Left } else { Forward } as u8);
            c.action.push([0.5, 0.25]);
            c.stop.push(0);
            let s = f32::from(t % 2);
            c.pose.push([s, 0.5 * s, 0.3 * s]);
            c.expert.push(1);
        }
        c.episode_id = vec![10, 11];
        c.offset = vec![0, 2, 4];
        let dir = tempfile::tempdir().unwrap();
        let name = demos::write_chunk(dir.path(), "train", 0, &c).unwrap();
        let tokens: Tokens = [(10, vec![5]), (11, vec![5])].into_iter().collect();
        let swapped: Tokens = [(10, vec![6]), (11, vec![6])].into_iter().collect();
        let mut keep = |_: &mut Vec<usize>| {};
        let mut first = true;
        let mut pick = || std::mem::replace(&mut first, false);
        let spec = LaneSpec {
            lanes: 1,
            window: 2,
            rgb_maps: false,
            top_down: None,
            period: 1,
        };
        let mut lanes = Lanes::new(dir.path(), &[name], spec, &tokens, &mut keep)
            .mirrored(super::Mirror {
                tokens: &swapped,
                pick: &mut pick,
            })
            .unwrap();
        let mirrored = lanes.next_batch().unwrap().unwrap();
        assert_eq!(mirrored.tokens, [6]);
        assert_eq!(&mirrored.rgb[..6], [200, 201, 202, 10, 11, 12]);
        assert_eq!(&mirrored.depth_mm[..2], [3000, 1000]);
        assert_eq!(mirrored.subgoal, [Right as u32, Forward as u32]);
        assert_eq!(mirrored.previous_subgoal[1], Right as u32);
        assert_eq!(mirrored.action, [[0.5, -0.25]; 2]);
        assert_eq!(mirrored.previous_action[1], [0.5, -0.25]);
        let [ahead, leftward, sin, cos, _] = mirrored.odometry[1];
        let plain = odometry([0.0; 3], [1.0, 0.5, 0.3], 1);
        assert!((ahead - plain[0]).abs() < 1e-6 && (cos - plain[3]).abs() < 1e-6);
        assert!(
            leftward < 0.0 && (leftward + plain[1]).abs() < 1e-6,
            "it moved to the right"
        );
        assert!(
            sin < 0.0 && (sin + plain[2]).abs() < 1e-6,
            "it turned to the right"
        );
        let plain_batch = lanes.next_batch().unwrap().unwrap();
        assert_eq!(plain_batch.tokens, [5]);
        assert_eq!(&plain_batch.rgb[..6], [10, 11, 12, 200, 201, 202]);
        assert_eq!(plain_batch.subgoal, [Left as u32, Forward as u32]);
        assert_eq!(plain_batch.action, [[0.5, 0.25]; 2]);
        assert!((plain_batch.odometry[1][1] - plain[1]).abs() < 1e-6);
    }

    #[test]
    fn the_top_down_memory_takes_the_answered_frames_and_lasts_the_episode() {
        // One episode of 1 × 1 frames, each a hit 2 m ahead, driven 0.5 m a step along x.
        let mut c = Chunk::new(1, 1);
        let pose = |t: u8| [f32::from(t) * 0.5, 0.0, 0.0];
        for t in 0..4u8 {
            c.rgb.extend([t * 50; 3]);
            c.depth_mm.push(2000);
            c.subgoal.push(0);
            c.action.push([0.5, 0.0]);
            c.stop.push(0);
            c.pose.push(pose(t));
            c.expert.push(1);
        }
        c.episode_id = vec![10];
        c.offset = vec![0, 4];
        let dir = tempfile::tempdir().unwrap();
        let name = demos::write_chunk(dir.path(), "train", 0, &c).unwrap();
        let tokens: Tokens = [(10, vec![1])].into_iter().collect();
        let mut keep = |_: &mut Vec<usize>| {};
        let camera = MapSpec {
            hfov_deg: 90.0,
            height_m: 1.25,
            floor_colour: false,
        };
        let spec = LaneSpec {
            lanes: 1,
            window: 2,
            rgb_maps: false,
            top_down: Some(camera),
            period: 2,
        };
        let mut lanes = Lanes::new(dir.path(), &[name], spec, &tokens, &mut keep);
        let per = MAP_CELLS * camera.channels();
        // The reasoner at a period of 2 is sent the frames of steps 0 and 2 only.
        let mut reasoner = TopDownMap::new(camera);
        let mut every_step = TopDownMap::new(camera);
        let mut want = vec![0.0; per];
        let mut unwanted = vec![0.0; per];
        for window in 0..2u8 {
            let b = lanes.next_batch().unwrap().unwrap();
            assert_eq!(b.map.len(), 2 * per);
            let (answered, between) = (2 * window, 2 * window + 1);
            for t in [answered, between] {
                let p = pose(t).map(f64::from);
                every_step.observe(p, &[t * 50; 3], |_| 2.0, 1, 1);
            }
            let p = pose(answered).map(f64::from);
            reasoner.observe(p, &[answered * 50; 3], |_| 2.0, 1, 1);
            reasoner.egocentric(p, &mut want);
            every_step.egocentric(p, &mut unwanted);
            assert_eq!(&b.map[..per], &want[..], "window {window}");
            assert!(b.map[per..].iter().all(|&v| v == 0.0), "between answers");
        }
        assert_ne!(want, unwanted, "the frame between the answers is left out");
        assert!(lanes.next_batch().unwrap().is_none());
    }
}
