//! `robovln eval stop-grid`: what `agent.stop_phase_floor` would score, read from a record
//! instead of run. Under `agent.stop_phase_ticks = 1` the first stop phase ends an episode,
//! and a floor can only bring that stop sooner, so until it would fire the run is the recorded
//! one, tick for tick: the tick where it fires, and what a stop there scores, are exact. One
//! record answers for every floor at once, in seconds, where each would take an evaluation.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use robovln_config::{AgentKind, Config, Mode};
use robovln_sim::metrics::spl_weight;
use serde::Serialize;
use serde_json::Value;

use crate::replay;
use crate::run::RunError;

const STOP_PHASE: u64 = robovln_policy::rt::low_level::STOP_PHASE as u64;

/// How near a replayed score must be to the recorded one to be the same.
const SAME: f64 = 1e-9;

/// `agent.stop_phase_floor` and `agent.stop_phase_floor_tick`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Floor {
    pub probability: f64,
    pub from_tick: u64,
}

/// What a floor scores over a record's episodes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cell {
    /// None: the record as it ran.
    pub floor: Option<Floor>,
    pub success_strict: f64,
    pub spl: f64,
    /// Episodes that become strict successes, and that stop being ones.
    pub won: usize,
    pub lost: usize,
    /// Where each episode ends, in the record's order [ticks].
    pub steps: Vec<u64>,
}

/// Every floor asked for, beside the record as it ran.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Grid {
    pub episode_ids: Vec<u64>,
    pub recorded: Cell,
    pub cells: Vec<Cell>,
}

/// One episode as its record has it.
struct Episode {
    id: u64,
    /// Per decision of the high level: its tick and the stop phase's probability.
    decisions: Vec<(u64, f64)>,
    /// Per observed tick: the geodesic distance to the goal, and the path driven so far [m].
    at: BTreeMap<u64, (f64, f64)>,
    /// `eval.success_distance_m` of the run [m].
    radius_m: f64,
    steps: u64,
    /// The high level's last decision entered the stop phase and ended the episode.
    ended_by_stop_phase: bool,
    /// Strict success and SPL, as scored when it ran.
    recorded: [f64; 2],
}

impl Episode {
    /// Strict success, SPL and the end tick, with the stop phase also entered at `floor`.
    fn outcome(&self, floor: Option<Floor>) -> ([f64; 2], u64) {
        let fired = floor.and_then(|f| {
            self.decisions
                .iter()
                .take_while(|(tick, _)| *tick < self.steps)
                .find(|(tick, p)| *tick >= f.from_tick && *p >= f.probability)
        });
        match fired {
            Some(&(tick, _)) => (self.stopped_at(tick), tick),
            None => (self.recorded, self.steps),
        }
    }

    /// Strict success and SPL of a stop at `tick`.
    fn stopped_at(&self, tick: u64) -> [f64; 2] {
        let (geodesic, path) = self.at[&tick];
        let start = self.at.first_key_value().map_or(0.0, |(_, (g, _))| *g);
        let success = geodesic < self.radius_m;
        [
            f64::from(u8::from(success)),
            if success {
                spl_weight(start, path)
            } else {
                0.0
            },
        ]
    }
}

/// The record at `path` scored as it ran and at every pair of `probabilities` and
/// `from_ticks`.
pub fn grid(path: &Path, probabilities: &[f64], from_ticks: &[u64]) -> Result<Grid, RunError> {
    let bad = |m: String| RunError::BadInput(format!("{}: {m}", path.display()));
    let cfg = replay::recorded_config(path).map_err(|e| RunError::BadInput(e.to_string()))?;
    replayable(&cfg).map_err(bad)?;
    let channels = replay::read_channels(path).map_err(|e| RunError::BadInput(e.to_string()))?;
    let episodes = episodes(&channels, cfg.eval.success_distance_m).map_err(bad)?;
    if episodes.is_empty() {
        return Err(bad("no finished episode in the record".into()));
    }
    // Stops the record made must score as they did, or no other would be right either.
    for e in episodes.iter().filter(|e| e.ended_by_stop_phase) {
        let again = e.stopped_at(e.steps);
        if (again[0] - e.recorded[0]).abs() > SAME || (again[1] - e.recorded[1]).abs() > SAME {
            return Err(RunError::Runtime(format!(
                "{}: episode {} scored strict {} and SPL {} when it ran, {} and {} replayed; \
                 the record's observations are not the ones its metrics were scored on",
                path.display(),
                e.id,
                e.recorded[0],
                e.recorded[1],
                again[0],
                again[1]
            )));
        }
    }
    let earliest = u64::from(cfg.agent.earliest_stop_tick);
    let recorded = cell(&episodes, None, &[]);
    let baseline: Vec<bool> = episodes.iter().map(|e| e.recorded[0] > 0.5).collect();
    let mut cells = Vec::new();
    // A value asked for twice is one row or column: the table counts its columns.
    for probability in first_of_each(probabilities) {
        for from_tick in first_of_each(from_ticks) {
            let floor = Floor {
                probability,
                from_tick,
            };
            // As the reasoner has it: no stop before agent.earliest_stop_tick, and the floor
            // held as the f32 it compares the probabilities with.
            let effective = Floor {
                probability: f64::from(probability as f32),
                from_tick: from_tick.max(earliest),
            };
            let mut c = cell(&episodes, Some(effective), &baseline);
            c.floor = Some(floor);
            cells.push(c);
        }
    }
    Ok(Grid {
        episode_ids: episodes.iter().map(|e| e.id).collect(),
        recorded,
        cells,
    })
}

/// `values` without their repeats, in the order given.
fn first_of_each<T: PartialEq + Copy>(values: &[T]) -> Vec<T> {
    let mut out: Vec<T> = Vec::with_capacity(values.len());
    for &v in values {
        if !out.contains(&v) {
            out.push(v);
        }
    }
    out
}

/// Only a hierarchical agent's lockstep record, ended at the stop phase's first tick, replays.
fn replayable(cfg: &Config) -> Result<(), String> {
    let a = &cfg.agent;
    if a.kind.is_flat() || a.kind == AgentKind::Expert {
        return Err(format!(
            "a record of {}; the stop phase is a hierarchical agent's high level's (hcm, \
             hcm_novision, hcm_early_fusion)",
            a.kind.name()
        ));
    }
    if cfg.run.mode != Mode::Lockstep {
        return Err(
            "recorded in real-time mode; only a lockstep run is the same tick for \
                    tick until a floor fires"
                .into(),
        );
    }
    if a.stop_phase_ticks != 1 {
        return Err(format!(
            "recorded at agent.stop_phase_ticks = {}; only at 1 does the stop phase end the \
             episode where it begins, so that the run up to a sooner stop is the recorded one",
            a.stop_phase_ticks
        ));
    }
    Ok(())
}

fn cell(episodes: &[Episode], floor: Option<Floor>, baseline: &[bool]) -> Cell {
    let mut c = Cell {
        floor,
        success_strict: 0.0,
        spl: 0.0,
        won: 0,
        lost: 0,
        steps: Vec::with_capacity(episodes.len()),
    };
    for (i, e) in episodes.iter().enumerate() {
        let ([success, spl], steps) = e.outcome(floor);
        c.success_strict += success;
        c.spl += spl;
        c.steps.push(steps);
        if let Some(&was) = baseline.get(i) {
            c.won += usize::from(success > 0.5 && !was);
            c.lost += usize::from(success < 0.5 && was);
        }
    }
    let n = episodes.len().max(1) as f64;
    c.success_strict /= n;
    c.spl /= n;
    c
}

/// The record's finished episodes, in the order they ran, scored at a success radius of
/// `radius_m`.
fn episodes(
    channels: &BTreeMap<String, Vec<Value>>,
    radius_m: f64,
) -> Result<Vec<Episode>, String> {
    let none = Vec::new();
    let on = |topic: &str| channels.get(topic).unwrap_or(&none);
    let u = |v: &Value, key: &str| {
        v[key]
            .as_u64()
            .ok_or_else(|| format!("a message without {key}: {v}"))
    };
    let f = |v: &Value, key: &str| {
        v[key]
            .as_f64()
            .ok_or_else(|| format!("a message without {key}: {v}"))
    };
    let ended: Vec<&Value> = on("/episode")
        .iter()
        .filter(|m| m["event"].as_str() == Some("end"))
        .collect();
    let mut decisions: BTreeMap<u64, Vec<(u64, u64, f64)>> = BTreeMap::new();
    for m in on("/subgoal") {
        if m.get("direct").is_some() {
            return Err("its sub-goals carry direct commands: a flat agent's record".into());
        }
        let p = m["probabilities"][STOP_PHASE as usize]
            .as_f64()
            .ok_or_else(|| format!("a sub-goal without the stop phase's probability: {m}"))?;
        decisions.entry(u(m, "episode_id")?).or_default().push((
            u(m, "tick")?,
            u(m, "subgoal")?,
            p,
        ));
    }
    let mut observed: BTreeMap<u64, Vec<(u64, f64, [f64; 2])>> = BTreeMap::new();
    for m in on("/observation") {
        let pose = &m["pose"];
        let xy = [0, 1].map(|i| pose[i].as_f64());
        let [Some(x), Some(y)] = xy else {
            return Err(format!("an observation without a pose: {m}"));
        };
        observed.entry(u(m, "episode_id")?).or_default().push((
            u(m, "tick")?,
            f(m, "geodesic_m")?,
            [x, y],
        ));
    }
    let mut out = Vec::new();
    for end in ended {
        let id = u(end, "episode_id")?;
        let metrics = &end["metrics"];
        let mut at = BTreeMap::new();
        let mut path = 0.0;
        let mut last: Option<[f64; 2]> = None;
        for &(tick, geodesic, xy) in observed.get(&id).unwrap_or(&Vec::new()) {
            if let Some(p) = last {
                path += (xy[0] - p[0]).hypot(xy[1] - p[1]);
            }
            last = Some(xy);
            at.insert(tick, (geodesic, path));
        }
        let steps = u(end, "steps")?;
        let decided = decisions.remove(&id).unwrap_or_default();
        let ended_by_stop_phase = decided
            .last()
            .is_some_and(|&(tick, subgoal, _)| tick == steps && subgoal == STOP_PHASE);
        // A stop can come at any decision up to the end, and each answered an observation.
        if let Some(&(tick, _, _)) = decided
            .iter()
            .find(|(tick, _, _)| *tick <= steps && !at.contains_key(tick))
        {
            return Err(format!(
                "episode {id} decided at tick {tick}, and no observation of that tick was \
                 recorded"
            ));
        }
        out.push(Episode {
            id,
            decisions: decided.into_iter().map(|(t, _, p)| (t, p)).collect(),
            at,
            radius_m,
            steps,
            ended_by_stop_phase,
            recorded: [f(metrics, "success_strict")?, f(metrics, "spl")?],
        });
    }
    Ok(out)
}

/// The grid as Markdown: a row per floor, a column per tick it applies from.
pub fn markdown(g: &Grid, record: &Path) -> String {
    let mut t = format!(
        "{} episodes of {}; as recorded: strict SR {:.3}, SPL {:.3}.\n\n\
         Each cell: strict SR / SPL (episodes won, lost) with the stop phase also entered at \
         `agent.stop_phase_floor` (rows) from `agent.stop_phase_floor_tick` (columns).\n\n",
        g.episode_ids.len(),
        record.display(),
        g.recorded.success_strict,
        g.recorded.spl
    );
    let mut ticks: Vec<u64> = Vec::new();
    for c in &g.cells {
        if let Some(f) = c.floor
            && !ticks.contains(&f.from_tick)
        {
            ticks.push(f.from_tick);
        }
    }
    t.push_str("| floor |");
    for tick in &ticks {
        let _ = write!(t, " from tick {tick} |");
    }
    t.push_str("\n|---:|");
    for _ in &ticks {
        t.push_str("---|");
    }
    for (i, c) in g.cells.iter().enumerate() {
        let Some(f) = c.floor else { continue };
        if i % ticks.len().max(1) == 0 {
            let _ = write!(t, "\n| {} |", f.probability);
        }
        let _ = write!(
            t,
            " {:.3} / {:.3} (+{} −{}) |",
            c.success_strict, c.spl, c.won, c.lost
        );
    }
    t.push('\n');
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An episode of five decisions three ticks apart, the robot 0.75 m nearer the goal every
    /// tick from 10 m off, in a 3 m radius; recorded as a stop phase at tick 12.
    fn episode() -> Episode {
        let at = (0..=12u64)
            .map(|t| (t, (10.0 - t as f64 * 0.75, t as f64 * 0.75)))
            .collect();
        Episode {
            id: 7,
            decisions: vec![(0, 0.3), (3, 0.01), (6, 0.05), (9, 0.2), (12, 0.9)],
            at,
            radius_m: 3.0,
            steps: 12,
            ended_by_stop_phase: true,
            recorded: [1.0, 1.0],
        }
    }

    fn floor(probability: f64, from_tick: u64) -> Option<Floor> {
        Some(Floor {
            probability,
            from_tick,
        })
    }

    #[test]
    fn a_floor_stops_at_its_first_decision_from_its_tick() {
        let e = episode();
        assert_eq!(e.outcome(None), ([1.0, 1.0], 12));
        // 0.3 at tick 0 fires at once, 7.5 m short; from tick 1, 0.2 fires at tick 9, 3.25 m
        // short: still outside the radius.
        assert_eq!(e.outcome(floor(0.1, 0)), ([0.0, 0.0], 0));
        assert_eq!(e.outcome(floor(0.1, 1)), ([0.0, 0.0], 9));
        // A floor that nothing before the recorded stop reaches leaves the episode as it ran.
        assert_eq!(e.outcome(floor(0.5, 0)), ([1.0, 1.0], 12));
        assert_eq!(e.outcome(floor(0.01, 13)), ([1.0, 1.0], 12));
    }

    #[test]
    fn a_stop_inside_the_radius_scores_its_path_against_the_start_distance() {
        let mut e = episode();
        e.radius_m = 4.0;
        // At tick 9: 3.25 m from the goal, 6.75 m driven of 10 m: success, SPL 1.
        assert_eq!(e.outcome(floor(0.1, 1)), ([1.0, 1.0], 9));
        // Driven twice as far as the geodesic: SPL 0.5.
        e.at.insert(9, (3.25, 20.0));
        assert_eq!(e.outcome(floor(0.1, 1)), ([1.0, 0.5], 9));
    }

    #[test]
    fn a_value_asked_for_twice_is_scored_once() {
        assert_eq!(first_of_each(&[0.1, 0.2, 0.1]), vec![0.1, 0.2]);
        assert_eq!(first_of_each(&[0u64, 0, 30]), vec![0, 30]);
    }

    #[test]
    fn cells_count_the_episodes_won_and_lost() {
        let mut near = episode();
        near.radius_m = 4.0;
        near.recorded = [0.0, 0.0];
        let episodes = [episode(), near];
        let baseline = [true, false];
        let c = cell(&episodes, floor(0.1, 1), &baseline);
        assert_eq!((c.won, c.lost), (1, 1));
        assert_eq!(c.steps, vec![9, 9]);
        assert!((c.success_strict - 0.5).abs() < 1e-12);
    }
}
