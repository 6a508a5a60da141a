//! `robovln dataset build`: scenes, candidate episodes, the expert filter, and the files.
//!
//! Work is split by scene. Each scene's episodes come from random generators seeded by the
//! dataset seed, the scene's place and the split, so the output does not depend on how many
//! threads ran or in which order they finished.

use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::ProgressBar;
use nalgebra::{Point2, Point3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use robovln_config::Config;
use robovln_config::capacity::INSTRUCTION_MAX_TOKENS;
use robovln_policy::rt::controller::ReferencePath;
use robovln_sim::episode::generate::{Candidate, EpisodeSpec, Sampler};
use robovln_sim::episode::vlnce::{self, EpisodeFile};
use robovln_sim::episode::vocab::Vocabulary;
use robovln_sim::episode::{Episode, GroundTruth, GroundTruthActions, instruction};
use robovln_sim::nav::NavGrid;
use robovln_sim::robot::{Robot, RobotSpec};
use robovln_sim::scene::procedural::FurnitureLibrary;
use robovln_sim::scene::{self, glb, procedural, sh3d};
use robovln_sim::{Scene, SimError};

use super::expert::{ExpertSpec, ExpertTrack, drive};
use super::stats::{BuildStats, SplitTally};
use super::{DatasetError, SPLITS, Split, scenes_dir, split_file, split_gt_file};

/// Candidates replayed per episode wanted, at most.
const REPLAYS_PER_EPISODE: u32 = 4;
/// Draws (most fail the geodesic range) per episode wanted, at most.
const DRAWS_PER_EPISODE: u32 = 40;

/// What to build, resolved from the config and the command line.
#[derive(Debug, Clone)]
pub struct BuildPlan {
    /// Output directory.
    pub out: PathBuf,
    /// Procedural scenes shared by `train` and `val_seen`.
    pub seen_scenes: u32,
    /// Held-out procedural scenes for `val_unseen`.
    pub unseen_scenes: u32,
    /// Sweet Home 3D homes for `test_homes`, in order.
    pub homes: Vec<PathBuf>,
    /// Threads to build with.
    pub threads: usize,
    /// The vocabulary to encode every split with, as another dataset's `vocab.json` gives it
    /// (`dataset build --vocab`), so that weights trained on one dataset read the other's
    /// tokens; `None` takes every word of this dataset's train instructions.
    pub vocabulary: Option<Vocabulary>,
}

/// Where a scene comes from.
#[derive(Debug, Clone)]
enum Source {
    Procedural(u64),
    Home(PathBuf),
}

/// Names the train words a given vocabulary lacks: they encode as the unknown word.
fn warn_of_unknown_words(train: &Vocabulary, given: &Vocabulary) {
    let missing: Vec<&str> = train.words[2..]
        .iter()
        .filter(|w| given.index(w) == robovln_sim::episode::vocab::UNK)
        .map(String::as_str)
        .collect();
    if !missing.is_empty() {
        tracing::warn!(
            "{} train words are not in the given vocabulary and encode as {}: {}",
            missing.len(),
            robovln_sim::episode::vocab::UNK_WORD,
            missing.join(", ")
        );
    }
}

/// One scene and the episodes wanted in it.
#[derive(Debug, Clone)]
struct Job {
    /// Place in the plan; seeds the scene's generators.
    index: u64,
    source: Source,
    /// Episodes wanted per split.
    wanted: Vec<(Split, u32)>,
}

/// An episode that passed the filter, before ids and tokens are given out.
#[derive(Debug)]
struct Kept {
    split: Split,
    scene_id: String,
    floor_z: f64,
    candidate: Candidate,
    text: String,
    track: ExpertTrack,
}

/// What one scene gave.
#[derive(Debug, Default)]
struct JobResult {
    kept: Vec<Kept>,
    tallies: Vec<(Split, SplitTally)>,
    skipped: Option<String>,
}

/// Builds the dataset of `plan` and returns its statistics, which are also in `stats.json`.
pub fn build(cfg: &Config, plan: &BuildPlan) -> Result<BuildStats, DatasetError> {
    let began = Instant::now();
    let jobs = jobs(cfg, plan);
    let wanted: u64 = jobs
        .iter()
        .flat_map(|j| j.wanted.iter().map(|w| u64::from(w.1)))
        .sum();
    let bar = crate::progress::bar(wanted, "episodes", "building");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(plan.threads)
        .build()
        .map_err(|e| {
            DatasetError::Runtime(format!("cannot start {} threads: {e}", plan.threads))
        })?;
    let library = super::furniture::library(cfg)?;
    let results: Vec<Result<JobResult, DatasetError>> = pool.install(|| {
        jobs.par_iter()
            .map(|job| run_job(cfg, plan, library.as_ref(), job, &bar))
            .collect()
    });
    bar.finish_and_clear();
    let results = results.into_iter().collect::<Result<Vec<_>, _>>()?;

    let mut stats = BuildStats::new(cfg.dataset.seed, plan.threads);
    for r in &results {
        if let Some(why) = &r.skipped {
            stats.skipped_scenes.push(why.clone());
        }
        for (split, tally) in &r.tallies {
            stats.tally_mut(*split).add(tally);
        }
    }
    let kept: Vec<Kept> = results.into_iter().flat_map(|r| r.kept).collect();
    let train_words = Vocabulary::from_texts(
        kept.iter()
            .filter(|k| k.split == Split::Train)
            .map(|k| k.text.as_str()),
    );
    let vocabulary = match &plan.vocabulary {
        Some(given) => {
            warn_of_unknown_words(&train_words, given);
            given.clone()
        }
        None => train_words,
    };
    for split in SPLITS {
        let mine: Vec<&Kept> = kept.iter().filter(|k| k.split == split).collect();
        if mine.is_empty() && split == Split::TestHomes {
            continue;
        }
        write_split(cfg, &plan.out, split, &mine, &vocabulary, &mut stats)?;
    }
    vlnce::write_json(
        &plan.out.join("vocab.json"),
        &serde_json::json!({ "word_list": vocabulary.words }),
    )?;
    stats.vocabulary = vocabulary.len();
    stats.scenes = jobs.len();
    stats.build_seconds = began.elapsed().as_secs_f64();
    stats.finish();
    stats.save(&plan.out.join("stats.json"))?;
    Ok(stats)
}

fn jobs(cfg: &Config, plan: &BuildPlan) -> Vec<Job> {
    let d = &cfg.dataset;
    let seeds = procedural_seeds(d.seed, (plan.seen_scenes + plan.unseen_scenes) as usize);
    let mut jobs = Vec::new();
    for (i, &seed) in seeds.iter().enumerate() {
        let wanted = if i < plan.seen_scenes as usize {
            vec![
                (Split::Train, d.train_per_scene),
                (Split::ValSeen, d.val_seen_per_scene),
            ]
        } else {
            vec![(Split::ValUnseen, d.val_unseen_per_scene)]
        };
        jobs.push(Job {
            index: jobs.len() as u64,
            source: Source::Procedural(seed),
            wanted,
        });
    }
    for home in &plan.homes {
        jobs.push(Job {
            index: jobs.len() as u64,
            source: Source::Home(home.clone()),
            wanted: vec![(Split::TestHomes, d.homes_per_scene)],
        });
    }
    jobs
}

/// The benchmark's `total` distinct procedural scene seeds, drawn from the dataset seed: seen
/// scenes first, then unseen.
pub fn procedural_seeds(dataset_seed: u64, total: usize) -> Vec<u64> {
    let mut rng = ChaCha8Rng::seed_from_u64(dataset_seed);
    let mut seeds: Vec<u64> = Vec::with_capacity(total);
    while seeds.len() < total {
        let s = rng.random_range(0..=procedural::MAX_SEED);
        if !seeds.contains(&s) {
            seeds.push(s);
        }
    }
    seeds
}

/// A job's scene, its id under `D/scenes/` and its navigation grid.
struct JobScene {
    scene: Scene,
    id: String,
    grid: NavGrid,
}

/// The job's scene, saved under the benchmark; `Ok(Err(why))` for a home that cannot be
/// imported or has no navigable floor, whose episodes are left out.
fn job_scene(
    cfg: &Config,
    plan: &BuildPlan,
    library: Option<&FurnitureLibrary>,
    job: &Job,
    spec: &RobotSpec,
) -> Result<Result<JobScene, String>, DatasetError> {
    let (scene, scene_id) = match &job.source {
        Source::Procedural(seed) => {
            let scene = procedural::generate_with(*seed, &cfg.scene, library)?;
            let id = format!("procedural/{}.glb", scene.name);
            (scene, id)
        }
        Source::Home(path) => match sh3d::load(path) {
            Ok(scene) => {
                let id = format!("homes/{}.glb", scene.name);
                (scene, id)
            }
            Err(e) => return Ok(Err(e.to_string())),
        },
    };
    let scene_file = scenes_dir(&plan.out).join(&scene_id);
    if let Some(dir) = scene_file.parent() {
        std::fs::create_dir_all(dir)
            .map_err(|e| DatasetError::Runtime(format!("{}: cannot create: {e}", dir.display())))?;
    }
    glb::save(&scene, &scene_file)?;
    match spec.nav_grid(&scene, cfg.scene.nav_cell_m) {
        Ok(grid) => Ok(Ok(JobScene {
            scene,
            id: scene_id,
            grid,
        })),
        Err(e @ SimError::NoNavigableFloor { .. }) if matches!(job.source, Source::Home(_)) => {
            Ok(Err(e.to_string()))
        }
        Err(e) => Err(e.into()),
    }
}

/// Makes the job's scene, saves it, and draws and replays its episodes.
fn run_job(
    cfg: &Config,
    plan: &BuildPlan,
    library: Option<&FurnitureLibrary>,
    job: &Job,
    bar: &ProgressBar,
) -> Result<JobResult, DatasetError> {
    let wanted: u64 = job.wanted.iter().map(|w| u64::from(w.1)).sum();
    let spec = RobotSpec::from_config(cfg);
    let JobScene {
        scene,
        id: scene_id,
        grid,
    } = match job_scene(cfg, plan, library, job, &spec)? {
        Ok(loaded) => loaded,
        Err(why) => {
            bar.inc(wanted);
            return Ok(skipped(job, why));
        }
    };
    let robot = Robot::new(spec, &scene);
    let sampler = Sampler::new(&scene, &grid, EpisodeSpec::from_config(cfg));
    let expert = ExpertSpec::from_config(cfg);
    let mut result = JobResult::default();
    for (split_no, &(split, want)) in job.wanted.iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(
            cfg.dataset
                .seed
                .wrapping_mul(0x9e37_79b9_7f4a_7c15)
                .wrapping_add(job.index * 8 + split_no as u64),
        );
        let mut tally = SplitTally::default();
        let mut draws = 0;
        while tally.kept < want
            && tally.replayed < want * REPLAYS_PER_EPISODE
            && draws < want * DRAWS_PER_EPISODE
        {
            draws += 1;
            let Some(candidate) = sampler.sample(&mut rng) else {
                continue;
            };
            let Ok(path) = ReferencePath::new(&candidate.route.points) else {
                continue;
            };
            tally.replayed += 1;
            let track = drive(
                &robot,
                &grid,
                &candidate.field,
                &expert,
                &path,
                candidate.start,
                candidate.start_yaw,
            );
            if track.stuck_steps >= cfg.dataset.stuck_steps {
                tally.dropped_stuck += 1;
                continue;
            }
            if !track.arrived {
                tally.dropped_never_arrived += 1;
                continue;
            }
            let text = instruction::write(&scene, &candidate.route, &mut rng);
            tally.kept += 1;
            bar.inc(1);
            result.kept.push(Kept {
                split,
                scene_id: scene_id.clone(),
                floor_z: scene.floor_z,
                candidate,
                text,
                track,
            });
        }
        bar.inc(u64::from(want - tally.kept));
        result.tallies.push((split, tally));
    }
    Ok(result)
}

fn skipped(job: &Job, why: String) -> JobResult {
    tracing::warn!("{why}; its episodes are left out");
    JobResult {
        kept: Vec::new(),
        tallies: job
            .wanted
            .iter()
            .map(|&(s, _)| (s, SplitTally::default()))
            .collect(),
        skipped: Some(why),
    }
}

fn write_split(
    cfg: &Config,
    out: &Path,
    split: Split,
    kept: &[&Kept],
    vocabulary: &Vocabulary,
    stats: &mut BuildStats,
) -> Result<(), DatasetError> {
    let at = |p: &Point2<f64>, z: f64| Point3::new(p.x, p.y, z);
    let mut episodes = Vec::with_capacity(kept.len());
    let mut truth = Vec::with_capacity(kept.len());
    for (i, k) in kept.iter().enumerate() {
        let id = i as u64 + 1;
        let c = &k.candidate;
        episodes.push(Episode {
            episode_id: id,
            trajectory_id: id,
            scene_id: k.scene_id.clone(),
            start_position: at(&c.start, k.floor_z),
            start_rotation: c.start_rotation,
            goal_position: at(&c.goal, k.floor_z),
            goal_radius: cfg.dataset.goal_radius_m,
            reference_path: c.waypoints.iter().map(|p| at(p, k.floor_z)).collect(),
            instruction_text: k.text.clone(),
            instruction_tokens: vocabulary.encode(&k.text, INSTRUCTION_MAX_TOKENS as usize),
            geodesic_distance: c.geodesic_m,
        });
        truth.push((
            id,
            GroundTruth {
                locations: k.track.locations.iter().map(|p| at(p, k.floor_z)).collect(),
                actions: GroundTruthActions::Velocity(k.track.actions.clone()),
                forward_steps: k.track.forward_steps(),
            },
        ));
        stats.tally_mut(split).record(
            k.track.actions.len(),
            &k.text,
            c.geodesic_m,
            &k.track.labels,
        );
    }
    let file = EpisodeFile {
        episodes,
        vocabulary: Some(vocabulary.clone()),
    };
    vlnce::write_episodes(&split_file(out, split), &file)?;
    vlnce::write_ground_truth(&split_gt_file(out, split), &truth)?;
    Ok(())
}

/// The homes of `dir`: its `.xml` and `.sh3d` files, sorted by name.
pub fn homes_in(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| DatasetError::BadInput(format!("{}: cannot read: {e}", dir.display())))?;
    let mut homes: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("xml") || e.eq_ignore_ascii_case("sh3d"))
        })
        .collect();
    homes.sort();
    Ok(homes)
}

/// Loads a scene of a dataset by its `scene_id`.
pub fn load_scene(scenes_dir: &Path, scene_id: &str) -> Result<Scene, SimError> {
    scene::load(&scenes_dir.join(scene_id))
}
