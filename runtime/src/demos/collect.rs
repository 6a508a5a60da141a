//! `robovln collect`: drives the expert through every episode of the chosen splits, renders
//! the observation at every step, and writes the demonstrations in chunks of whole episodes.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use rayon::prelude::*;

use robovln_config::Config;
use robovln_policy::rt::controller::ReferencePath;
use robovln_sim::episode::Episode;
use robovln_sim::episode::generate::EpisodeSpec;
use robovln_sim::nav::GeodesicField;
use robovln_sim::sensor::{Camera, Frame};

use super::{
    Chunk, EPISODES_PER_CHUNK, FORMAT, FrameEncoder, Manifest, SplitDemos, dataset_sha256,
    write_chunk,
};
use crate::clock::{Clock, MonotonicClock};
use crate::dataset::check::load_split;
use crate::dataset::expert::{ExpertSpec, drive};
use crate::dataset::world::World;
use crate::dataset::{DatasetError, Split};

/// What to collect.
#[derive(Debug, Clone)]
pub struct CollectPlan {
    /// The dataset directory.
    pub data: PathBuf,
    /// The demos directory to write.
    pub out: PathBuf,
    /// Splits, in order.
    pub splits: Vec<Split>,
    /// At most this many episodes per split; `None` takes them all.
    pub limit: Option<usize>,
}

/// Drives and renders `episodes` (of the split file `file`) into one chunk, and says what drew
/// its frames.
fn collect_chunk(
    cfg: &Config,
    data: &Path,
    file: &Path,
    episodes: &[Episode],
    bar: &ProgressBar,
) -> Result<(Chunk, BTreeSet<String>), DatasetError> {
    let camera = Camera::from_config(cfg);
    let (w, h) = (camera.width as usize, camera.height as usize);
    let episode_spec = EpisodeSpec::from_config(cfg);
    let expert = ExpertSpec::from_config(cfg);
    let mut chunk = Chunk::new(w, h);
    let mut scenes = Scenes::new(cfg, data);
    let mut frames = Frames::new(&camera);
    for e in episodes {
        let wd = scenes.get(&e.scene_id)?;
        let bad = |what: &str| {
            DatasetError::BadInput(format!(
                "{}: episode {}: {what}",
                file.display(),
                e.episode_id
            ))
        };
        let field = GeodesicField::toward(&wd.grid, &e.goal_xy())
            .ok_or_else(|| bad("the goal lies off the navigable area"))?;
        let points = episode_spec
            .expert_points(&wd.grid, &e.start_xy(), &e.goal_xy())
            .ok_or_else(|| bad("no path from the start to the goal"))?;
        let path = ReferencePath::new(&points).map_err(|er| bad(&er.to_string()))?;
        let track = drive(
            &wd.robot,
            &wd.grid,
            &field,
            &expert,
            &path,
            e.start_xy(),
            e.start_yaw(),
        );
        let steps = track.actions.len();
        for t in 0..steps {
            let (p, yaw) = (track.locations[t], track.headings[t]);
            frames.push(&mut chunk, wd, p.x, p.y, yaw)?;
            chunk.subgoal.push(track.labels[t] as u8);
            chunk
                .action
                .push([track.actions[t][0] as f32, track.actions[t][1] as f32]);
            chunk.stop.push(u8::from(track.arrived && t + 1 == steps));
            chunk.pose.push([p.x as f32, p.y as f32, yaw as f32]);
            chunk.expert.push(1);
        }
        chunk.episode_id.push(e.episode_id);
        chunk.offset.push(chunk.steps() as u64);
        bar.inc(1);
    }
    Ok((chunk, scenes.renderers))
}

/// Collects the demonstrations of `plan`, a chunk per thread at a time (`run.threads`), and
/// writes their manifest last. With `encoder`, every chunk also caches its feature maps.
pub fn collect(
    cfg: &Config,
    plan: &CollectPlan,
    encoder: Option<&dyn FrameEncoder>,
) -> Result<Manifest, DatasetError> {
    let clock = MonotonicClock;
    let began = clock.now_ns();
    let sha = dataset_sha256(&plan.data, &plan.splits)?;
    std::fs::create_dir_all(&plan.out).map_err(|e| {
        DatasetError::Runtime(format!("{}: cannot create: {e}", plan.out.display()))
    })?;
    // A manifest left from an earlier collection would describe chunks about to be replaced.
    let _ = std::fs::remove_file(plan.out.join("manifest.json"));
    let loaded: Vec<_> = plan
        .splits
        .iter()
        .map(|&s| load_split(&plan.data, s).map(|l| (s, l)))
        .collect::<Result<_, _>>()?;
    let total: usize = loaded
        .iter()
        .map(|(_, l)| {
            plan.limit.map_or(l.episodes.episodes.len(), |n| {
                n.min(l.episodes.episodes.len())
            })
        })
        .sum();
    let bar = crate::progress::bar(total as u64, "episodes", "collecting");
    let camera = Camera::from_config(cfg);
    let threads = crate::run::threads(cfg);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| DatasetError::Runtime(format!("cannot start {threads} threads: {e}")))?;
    let mut splits = Vec::new();
    let mut renderers = BTreeSet::new();
    for (split, l) in &loaded {
        bar.set_message(split.name());
        let take = plan.limit.map_or(l.episodes.episodes.len(), |n| {
            n.min(l.episodes.episodes.len())
        });
        // Each chunk is made and written on its own, so the files are the same on any number
        // of threads.
        let groups: Vec<&[Episode]> = l.episodes.episodes[..take]
            .chunks(EPISODES_PER_CHUNK)
            .collect();
        type Written = (String, u64, BTreeSet<String>);
        let written: Vec<Result<Written, DatasetError>> = pool.install(|| {
            groups
                .par_iter()
                .enumerate()
                .map(|(index, group)| {
                    let (mut chunk, drawn_by) =
                        collect_chunk(cfg, &plan.data, &l.file, group, &bar)?;
                    chunk.cache_maps(encoder, &format!("{} chunk {index}", split.name()))?;
                    let name = write_chunk(&plan.out, split.name(), index, &chunk)?;
                    Ok((name, chunk.steps() as u64, drawn_by))
                })
                .collect()
        });
        let mut demos = SplitDemos {
            split: split.name().to_owned(),
            episodes: take as u64,
            steps: 0,
            chunks: Vec::new(),
            chunk_steps: Vec::new(),
        };
        for w in written {
            let (name, steps, drawn_by) = w?;
            demos.chunks.push(name);
            demos.chunk_steps.push(steps);
            demos.steps += steps;
            renderers.extend(drawn_by);
        }
        splits.push(demos);
    }
    bar.finish_and_clear();
    let manifest = Manifest {
        format: FORMAT.to_owned(),
        dataset: plan.data.clone(),
        dataset_sha256: sha,
        width: camera.width,
        height: camera.height,
        rate_hz: cfg.timing.rate_hz,
        splits,
        seconds: (clock.now_ns() - began) as f64 / 1e9,
        aggregated: Vec::new(),
        rgb_features: encoder.map(|e| e.cached()),
        oracle_stop_radius_m: cfg.dataset.oracle_stop_radius_m,
        renderers: renderers.into_iter().collect(),
    };
    super::write_manifest(&plan.out, &manifest)?;
    Ok(manifest)
}

/// The scenes of a run of episodes, each loaded when its first episode comes and dropped when
/// another scene's does (episodes come grouped by scene).
pub(super) struct Scenes<'a> {
    cfg: &'a Config,
    data: &'a Path,
    loaded: Option<(String, World)>,
    /// What drew each scene loaded so far.
    pub(super) renderers: BTreeSet<String>,
}

impl<'a> Scenes<'a> {
    pub(super) fn new(cfg: &'a Config, data: &'a Path) -> Self {
        Self {
            cfg,
            data,
            loaded: None,
            renderers: BTreeSet::new(),
        }
    }

    /// Scene `id`, loading it unless it is the one held.
    pub(super) fn get(&mut self, id: &str) -> Result<&mut World, DatasetError> {
        if self.loaded.as_ref().is_none_or(|(held, _)| held != id) {
            drop(self.loaded.take());
            let world = World::load(self.cfg, self.data, id)?;
            self.renderers.insert(world.renderer.info().frames_from());
            self.loaded = Some((id.to_owned(), world));
        }
        match self.loaded.as_mut() {
            Some((_, world)) => Ok(world),
            None => Err(DatasetError::Runtime("no scene loaded".into())),
        }
    }
}

/// Renders views into a chunk's frames, through one pair of buffers.
pub(super) struct Frames {
    camera: Camera,
    rgb: Vec<u8>,
    depth: Vec<f32>,
}

impl Frames {
    pub(super) fn new(camera: &Camera) -> Self {
        let px = camera.width as usize * camera.height as usize;
        Self {
            camera: camera.clone(),
            rgb: vec![0; px * 3],
            depth: vec![0.0; px],
        }
    }

    /// Renders the view from `(x, y)` facing `yaw` in `world` and appends it to `chunk`'s RGB
    /// and depth (whole millimetres).
    pub(super) fn push(
        &mut self,
        chunk: &mut Chunk,
        world: &mut World,
        x: f64,
        y: f64,
        yaw: f64,
    ) -> Result<(), DatasetError> {
        let view = self.camera.view(world.scene.floor_z, x, y, yaw);
        let mut frame = Frame::new(&self.camera, &mut self.rgb, &mut self.depth)
            .map_err(|er| DatasetError::Runtime(er.to_string()))?;
        world
            .renderer
            .render(&view, &mut frame)
            .map_err(|er| DatasetError::Runtime(er.to_string()))?;
        chunk.rgb.extend_from_slice(&self.rgb);
        chunk.depth_mm.extend(
            self.depth
                .iter()
                .map(|d| (d * 1000.0).round().clamp(0.0, 65535.0) as u16),
        );
        Ok(())
    }
}
