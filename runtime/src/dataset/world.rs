//! A dataset scene made ready for its episodes: navigability, the robot's body and a renderer.
//! The sim role and `robovln collect` both drive episodes in one.

use std::path::Path;

use robovln_config::Config;
use robovln_sim::nav::NavGrid;
use robovln_sim::robot::{Robot, RobotSpec};
use robovln_sim::sensor::{self, Renderer};
use robovln_sim::{Scene, scene};

use super::{DatasetError, scenes_dir};

/// One scene, ready.
pub struct World {
    pub scene: Scene,
    pub grid: NavGrid,
    pub robot: Robot,
    pub renderer: Box<dyn Renderer>,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World")
            .field("scene", &self.scene.name)
            .finish()
    }
}

impl World {
    /// Loads scene `scene_id` of the dataset in `data`.
    pub fn load(cfg: &Config, data: &Path, scene_id: &str) -> Result<Self, DatasetError> {
        let bad = |e: robovln_sim::SimError| DatasetError::BadInput(e.to_string());
        let scene = scene::load(&scenes_dir(data).join(scene_id)).map_err(bad)?;
        let spec = RobotSpec::from_config(cfg);
        let grid = spec.nav_grid(&scene, cfg.scene.nav_cell_m).map_err(bad)?;
        let robot = Robot::new(spec, &scene);
        let renderer =
            sensor::open(&scene, cfg).map_err(|e| DatasetError::Runtime(e.to_string()))?;
        Ok(Self {
            scene,
            grid,
            robot,
            renderer,
        })
    }
}
