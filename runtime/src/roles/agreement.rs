//! How often a high level's own sub-goal matches the oracle's label of the same observation,
//! counted by the reasoner per episode and written as `reasoner.json`. Training measures this
//! only along the expert's path; here it is measured along the agent's own, where its mistakes
//! have taken it.

use std::collections::BTreeMap;

use serde_json::{Value, json};

use crate::dataset::stats::ACTIONS as CLASSES;

/// Decisions counted by the oracle's label (rows) and the high level's choice (columns).
pub type Confusion = [[u64; 4]; 4];

/// The share of `c`'s decisions on its diagonal; `None` with no decisions.
pub fn agreement(c: &Confusion) -> Option<f64> {
    let total: u64 = c.iter().flatten().sum();
    let agreed: u64 = (0..4).map(|k| c[k][k]).sum();
    (total > 0).then(|| agreed as f64 / total as f64)
}

/// The confusion of every episode, in the order they ran.
#[derive(Debug, Clone, Default)]
pub struct Agreement {
    order: Vec<u64>,
    episodes: BTreeMap<u64, Confusion>,
}

impl Agreement {
    /// Counts one decision; labels outside the four (no choice made) are not decisions.
    pub fn count(&mut self, episode: u64, oracle: usize, chosen: usize) {
        if oracle >= CLASSES.len() || chosen >= CLASSES.len() {
            return;
        }
        let c = self.episodes.entry(episode).or_insert_with(|| {
            self.order.push(episode);
            [[0; 4]; 4]
        });
        c[oracle][chosen] += 1;
    }

    /// `reasoner.json`'s `subgoals`: per episode and over all of them.
    pub fn to_json(&self) -> Value {
        let mut total: Confusion = [[0; 4]; 4];
        let episodes: Vec<Value> = self
            .order
            .iter()
            .map(|id| {
                let c = &self.episodes[id];
                for (t, row) in total.iter_mut().zip(c) {
                    for (t, n) in t.iter_mut().zip(row) {
                        *t += n;
                    }
                }
                json!({ "episode_id": id, "confusion": c, "agreement": agreement(c) })
            })
            .collect();
        json!({
            "classes": CLASSES,
            "rows": "the oracle's label",
            "columns": "the high level's choice",
            "confusion": total,
            "agreement": agreement(&total),
            "episodes": episodes,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agreement_is_the_diagonal_share_and_non_choices_do_not_count() {
        let mut a = Agreement::default();
        a.count(7, 0, 0);
        a.count(7, 1, 2);
        a.count(3, 3, 3);
        a.count(3, 2, 4); // a flat agent's "no choice"
        let j = a.to_json();
        assert_eq!(j["agreement"].as_f64(), Some(2.0 / 3.0));
        assert_eq!(j["confusion"][1][2], 1);
        let order: Vec<u64> = j["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["episode_id"].as_u64().unwrap())
            .collect();
        assert_eq!(order, [7, 3], "in the order they ran");
        assert_eq!(j["episodes"][0]["agreement"].as_f64(), Some(0.5));
        assert_eq!(agreement(&[[0; 4]; 4]), None);
    }
}
