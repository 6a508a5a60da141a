//! A window's lanes cut into shares, one per training thread. Each share runs forward and
//! backward on its own lanes; the losses' denominators are the whole window's, so the shares'
//! losses add up to the window's and their gradients to its gradient. The shares are summed in
//! lane order, so a run is repeatable for a seed and a thread count (across counts the sums
//! round differently).

use std::ops::Range;

use candle_core::{Result, Tensor};
use candle_nn::rnn::LSTMState;

use super::hcm::Carried;
use super::trainer::Batch;
use crate::feature_maps::FeatureMaps;

/// `lanes` cut into at most `parts` contiguous ranges, as even as can be, the first ones the
/// longer; never an empty one.
pub fn shares(lanes: usize, parts: usize) -> Vec<Range<usize>> {
    let parts = parts.clamp(1, lanes.max(1));
    let (base, extra) = (lanes / parts, lanes % parts);
    let mut start = 0;
    (0..parts)
        .map(|k| {
            let range = start..start + base + usize::from(k < extra);
            start = range.end;
            range
        })
        .collect()
}

/// The lanes `r` of `v`, which holds `lanes` equal blocks (an empty `v` stays empty).
fn lanes_of<T: Clone>(v: &[T], lanes: usize, r: &Range<usize>) -> Vec<T> {
    if v.is_empty() {
        return Vec::new();
    }
    let per = v.len() / lanes.max(1);
    v[r.start * per..r.end * per].to_vec()
}

impl Batch {
    /// The window of lanes `r` only.
    pub fn lanes_range(&self, r: &Range<usize>) -> Batch {
        let b = self.lanes;
        Batch {
            lanes: r.len(),
            steps: self.steps,
            height: self.height,
            width: self.width,
            rgb: lanes_of(&self.rgb, b, r),
            depth_mm: lanes_of(&self.depth_mm, b, r),
            rgb_maps: self.rgb_maps.as_ref().map(|m| FeatureMaps {
                values: lanes_of(&m.values, b, r),
                ..FeatureMaps::new(m.channels, m.height, m.width)
            }),
            tokens: lanes_of(&self.tokens, b, r),
            token_len: self.token_len,
            subgoal: lanes_of(&self.subgoal, b, r),
            previous_subgoal: lanes_of(&self.previous_subgoal, b, r),
            action: lanes_of(&self.action, b, r),
            previous_action: lanes_of(&self.previous_action, b, r),
            odometry: lanes_of(&self.odometry, b, r),
            map: lanes_of(&self.map, b, r),
            stop: lanes_of(&self.stop, b, r),
            progress: lanes_of(&self.progress, b, r),
            lookahead: lanes_of(&self.lookahead, b, r),
            valid: lanes_of(&self.valid, b, r),
            expert: lanes_of(&self.expert, b, r),
            starts: self.starts[r.clone()].to_vec(),
        }
    }
}

impl Carried {
    /// The carried values of lanes `r` only.
    pub fn lanes_range(&self, r: &Range<usize>) -> Result<Carried> {
        let cut = |s: &LSTMState| -> Result<LSTMState> {
            Ok(LSTMState::new(
                s.h().narrow(0, r.start, r.len())?,
                s.c().narrow(0, r.start, r.len())?,
            ))
        };
        Ok(Carried {
            high: self.high.as_ref().map(cut).transpose()?,
            low: self
                .low
                .as_ref()
                .map(|layers| layers.iter().map(cut).collect::<Result<Vec<_>>>())
                .transpose()?,
            previous: self.previous.as_ref().map(|p| p[r.clone()].to_vec()),
        })
    }

    /// The shares' carried values side by side again, in lane order, their gradients cut (the
    /// next window cuts them anyway, and holding them would keep each share's graph alive).
    pub fn joined(shares: &[Carried]) -> Result<Carried> {
        let cat = |states: Vec<&LSTMState>| -> Result<LSTMState> {
            let h: Vec<Tensor> = states.iter().map(|s| s.h().detach()).collect();
            let c: Vec<Tensor> = states.iter().map(|s| s.c().detach()).collect();
            Ok(LSTMState::new(Tensor::cat(&h, 0)?, Tensor::cat(&c, 0)?))
        };
        let Some(first) = shares.first() else {
            return Ok(Carried::default());
        };
        let high = match &first.high {
            Some(_) => Some(cat(shares.iter().flat_map(|s| &s.high).collect())?),
            None => None,
        };
        let low = match &first.low {
            Some(layers) => Some(
                (0..layers.len())
                    .map(|l| {
                        cat(shares
                            .iter()
                            .flat_map(|s| s.low.as_ref().map(|v| &v[l]))
                            .collect())
                    })
                    .collect::<Result<Vec<_>>>()?,
            ),
            None => None,
        };
        let previous = first.previous.as_ref().map(|_| {
            shares
                .iter()
                .flat_map(|s| s.previous.iter().flatten().copied())
                .collect()
        });
        Ok(Carried {
            high,
            low,
            previous,
        })
    }
}

#[cfg(test)]
mod tests {
    use candle_core::Device;

    use super::*;
    use crate::model::trainer::tests::batch;

    #[test]
    fn shares_cover_the_lanes_in_order_and_none_is_empty() {
        let ranges = |lanes, parts| {
            shares(lanes, parts)
                .into_iter()
                .map(|r| (r.start, r.end))
                .collect::<Vec<_>>()
        };
        assert_eq!(ranges(8, 2), [(0, 4), (4, 8)]);
        assert_eq!(ranges(7, 3), [(0, 3), (3, 5), (5, 7)]);
        assert_eq!(
            ranges(2, 4),
            [(0, 1), (1, 2)],
            "never more shares than lanes"
        );
        assert_eq!(ranges(5, 1), [(0, 5)]);
        assert_eq!(ranges(0, 2), [(0, 0)]);
    }

    #[test]
    fn a_batch_cut_by_lanes_holds_each_lane_as_it_was() {
        let whole = batch(3);
        let (t, px) = (whole.steps, whole.height * whole.width);
        let second = whole.lanes_range(&(1..2));
        assert_eq!(second.lanes, 1);
        assert_eq!(second.rgb, whole.rgb[t * px * 3..]);
        assert_eq!(second.depth_mm, whole.depth_mm[t * px..]);
        assert_eq!(second.tokens, whole.tokens[whole.token_len..]);
        assert_eq!(second.subgoal, whole.subgoal[t..]);
        assert_eq!(second.valid, whole.valid[t..]);
        assert_eq!(second.lookahead, whole.lookahead[t..]);
        assert_eq!(second.starts, [true]);
        assert!(second.map.is_empty());
    }

    #[test]
    fn carried_values_cut_and_joined_are_the_same_values() {
        let d = &Device::Cpu;
        let lstm = |base: f32| {
            let h = Tensor::from_vec((0..6).map(|v| base + v as f32).collect(), (3, 2), d);
            let c = Tensor::from_vec((0..6).map(|v| -base - v as f32).collect(), (3, 2), d);
            LSTMState::new(h.unwrap(), c.unwrap())
        };
        let whole = Carried {
            high: Some(lstm(0.0)),
            low: Some(vec![lstm(10.0), lstm(20.0)]),
            previous: Some(vec![0, 3, 4]),
        };
        let parts: Vec<Carried> = shares(3, 2)
            .iter()
            .map(|r| whole.lanes_range(r).unwrap())
            .collect();
        assert_eq!(parts[0].previous.as_deref(), Some(&[0, 3][..]));
        let joined = Carried::joined(&parts).unwrap();
        let values = |s: &LSTMState| {
            [s.h(), s.c()].map(|t| t.flatten_all().unwrap().to_vec1::<f32>().unwrap())
        };
        assert_eq!(
            values(joined.high.as_ref().unwrap()),
            values(whole.high.as_ref().unwrap())
        );
        for (j, w) in joined.low.iter().flatten().zip(whole.low.iter().flatten()) {
            assert_eq!(values(j), values(w));
        }
        assert_eq!(joined.low.map(|l| l.len()), Some(2));
        assert_eq!(joined.previous, whole.previous);
        let empty = Carried::joined(&[Carried::default(), Carried::default()]).unwrap();
        assert!(empty.high.is_none() && empty.low.is_none() && empty.previous.is_none());
    }
}
