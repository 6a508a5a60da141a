use std::path::PathBuf;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::validate::{Rule, ensure, positive, within_int};

/// The benchmark: which scenes, how many episodes, and the expert replay that filters them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct DatasetConfig {
    /// Dataset directory in the VLN-CE layout; the main job builds the default benchmark here on
    /// first use [path].
    pub dir: PathBuf,
    /// Sweet Home 3D homes (`.xml` or `.sh3d`) for the `test_homes` split; empty uses the
    /// example homes `robovln assets fetch` unpacks under `run.assets_dir`, and leaves the split
    /// out when they are not there [path].
    pub homes_dir: PathBuf,
    /// Seed of the benchmark: scenes, episodes and instructions [integer].
    pub seed: u64,
    /// Procedural scenes shared by `train` and `val_seen` [scenes].
    pub seen_scenes: u32,
    /// Held-out procedural scenes for `val_unseen` [scenes].
    pub unseen_scenes: u32,
    /// `train` episodes kept per seen scene; candidates are drawn and replayed by the expert
    /// until this many pass the filter, at most four times as many [episodes].
    pub train_per_scene: u32,
    /// `val_seen` episodes kept per seen scene, drawn as `train` ones are [episodes].
    pub val_seen_per_scene: u32,
    /// `val_unseen` episodes kept per unseen scene, drawn as `train` ones are [episodes].
    pub val_unseen_per_scene: u32,
    /// `test_homes` episodes kept per Sweet Home 3D home, drawn as `train` ones are [episodes].
    pub homes_per_scene: u32,
    /// Shortest geodesic start-to-goal distance of an episode [m].
    pub min_geodesic_m: f64,
    /// Longest geodesic start-to-goal distance of an episode [m].
    pub max_geodesic_m: f64,
    /// Spacing of reference waypoints along the path, as R2R viewpoints are [m].
    pub waypoint_spacing_m: f64,
    /// Goal radius written into each episode [m].
    pub goal_radius_m: f64,
    /// The oracle labels the stop phase within this geodesic distance of the goal, on the
    /// expert's demonstrations and along any path it labels; the demos' manifest records it.
    /// The expert drives on to about 0.2 m. Wider, more of the expert's braking is labelled
    /// the stop phase: at 2 m the HCM learned to stop at an episode's start, while the robot
    /// is still at rest (docs/results.md) [m].
    pub oracle_stop_radius_m: f64,
    /// The expert counts as stuck on a step that moves it less than this [m].
    pub stuck_distance_m: f64,
    /// An episode is dropped when the expert is stuck on this many steps in all [steps].
    pub stuck_steps: u32,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        Self {
            dir: ".robovln/benchmark".into(),
            homes_dir: PathBuf::new(),
            seed: 1,
            seen_scenes: 40,
            unseen_scenes: 10,
            train_per_scene: 52,
            val_seen_per_scene: 6,
            val_unseen_per_scene: 32,
            homes_per_scene: 20,
            min_geodesic_m: 5.0,
            max_geodesic_m: 30.0,
            waypoint_spacing_m: 2.0,
            goal_radius_m: 3.0,
            oracle_stop_radius_m: 0.5,
            stuck_distance_m: 1e-4,
            stuck_steps: 150,
        }
    }
}

impl DatasetConfig {
    pub(crate) fn validate(&self) -> Rule {
        ensure(
            !self.dir.as_os_str().is_empty(),
            "dataset.dir",
            "\"\"",
            "must not be empty",
        )?;
        within_int("dataset.seen_scenes", self.seen_scenes, 1, 100_000)?;
        within_int("dataset.unseen_scenes", self.unseen_scenes, 0, 100_000)?;
        positive("dataset.min_geodesic_m", self.min_geodesic_m)?;
        ensure(
            self.max_geodesic_m.is_finite() && self.max_geodesic_m >= self.min_geodesic_m,
            "dataset.max_geodesic_m",
            self.max_geodesic_m,
            format_args!(
                "must be at least dataset.min_geodesic_m ({})",
                self.min_geodesic_m
            ),
        )?;
        positive("dataset.waypoint_spacing_m", self.waypoint_spacing_m)?;
        positive("dataset.goal_radius_m", self.goal_radius_m)?;
        positive("dataset.oracle_stop_radius_m", self.oracle_stop_radius_m)?;
        positive("dataset.stuck_distance_m", self.stuck_distance_m)?;
        within_int("dataset.stuck_steps", self.stuck_steps, 1, u32::MAX)
    }
}
