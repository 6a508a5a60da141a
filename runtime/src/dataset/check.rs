//! Loading a dataset's split for use, and checking it: every episode's scene is on disk and
//! every start lies on the navigable area. Each failure names the file and the episode id.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use robovln_config::Config;
use robovln_sim::episode::vlnce::{self, EpisodeFile};
use robovln_sim::episode::{Episode, GroundTruth};
use robovln_sim::robot::RobotSpec;

use super::build::load_scene;
use super::{DatasetError, Split, scenes_dir, split_file, split_gt_file};

/// A split as read from disk.
#[derive(Debug, Clone)]
pub struct LoadedSplit {
    /// The split file.
    pub file: PathBuf,
    /// Its episodes and vocabulary.
    pub episodes: EpisodeFile,
    /// The ground truth by episode id, when the split has a `_gt` file.
    pub ground_truth: Option<BTreeMap<u64, GroundTruth>>,
}

/// Reads a split and its ground truth, if any.
pub fn load_split(dir: &Path, split: Split) -> Result<LoadedSplit, DatasetError> {
    let file = split_file(dir, split);
    if !file.exists() {
        return Err(DatasetError::BadInput(format!(
            "{}: no such file: the dataset has no {} split",
            file.display(),
            split.name()
        )));
    }
    let episodes = vlnce::read_episodes(&file)?;
    let gt_file = split_gt_file(dir, split);
    let ground_truth = if gt_file.exists() {
        Some(vlnce::read_ground_truth(&gt_file)?.into_iter().collect())
    } else {
        None
    };
    Ok(LoadedSplit {
        file,
        episodes,
        ground_truth,
    })
}

/// What a check found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CheckReport {
    /// Episodes checked.
    pub episodes: usize,
    /// Distinct scenes they use.
    pub scenes: usize,
    /// Episodes with ground truth.
    pub with_ground_truth: usize,
}

/// Checks every episode of `split` in `dir`: its scene loads from the dataset's scene directory
/// and its start lies on the navigable area of that scene for the configured robot.
pub fn check_split(cfg: &Config, dir: &Path, split: Split) -> Result<CheckReport, DatasetError> {
    let loaded = load_split(dir, split)?;
    let file = loaded.file.display();
    let mut by_scene: BTreeMap<&str, Vec<&Episode>> = BTreeMap::new();
    for e in &loaded.episodes.episodes {
        by_scene.entry(e.scene_id.as_str()).or_default().push(e);
    }
    let scenes = scenes_dir(dir);
    let spec = RobotSpec::from_config(cfg);
    for (scene_id, episodes) in &by_scene {
        let path = scenes.join(scene_id);
        if !path.exists() {
            return Err(DatasetError::BadInput(format!(
                "{file}: episode {}: scene {scene_id:?} is absent (looked for {})",
                episodes[0].episode_id,
                path.display()
            )));
        }
        let scene = load_scene(&scenes, scene_id)?;
        let grid = spec.nav_grid(&scene, cfg.scene.nav_cell_m)?;
        for e in episodes {
            let start = e.start_xy();
            // A start within one cell of the navigable area is on it: files round positions.
            if grid.nearest_navigable(&start, grid.cell).is_none() {
                return Err(DatasetError::BadInput(format!(
                    "{file}: episode {}: start ({:.3}, {:.3}) lies outside the navigable area \
                     of {scene_id}",
                    e.episode_id, start.x, start.y
                )));
            }
        }
    }
    if let Some(gt) = &loaded.ground_truth
        && let Some(e) = loaded
            .episodes
            .episodes
            .iter()
            .find(|e| !gt.contains_key(&e.episode_id))
    {
        return Err(DatasetError::BadInput(format!(
            "{}: episode {} has no ground truth",
            split_gt_file(dir, split).display(),
            e.episode_id
        )));
    }
    Ok(CheckReport {
        episodes: loaded.episodes.episodes.len(),
        scenes: by_scene.len(),
        with_ground_truth: loaded.ground_truth.as_ref().map_or(0, BTreeMap::len),
    })
}
