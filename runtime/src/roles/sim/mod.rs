//! The sim role: loads the episodes, steps the world with the commands it receives, renders
//! every observation straight into a loaned shared-memory sample, and scores each episode.

mod pacing;

pub use pacing::WatchdogStats;

use std::mem::MaybeUninit;

use nalgebra::Point2;
use robovln_config::Mode;
use robovln_sim::episode::generate::EpisodeSpec;
use robovln_sim::metrics::{self, DrivenTrajectory, EpisodeMetrics, MetricSpec};
use robovln_sim::nav::GeodesicField;
use robovln_sim::oracle::{HighLevelAction, Oracle};
use robovln_sim::robot::RobotState;
use robovln_sim::sensor::{Camera, Frame, Renderer};
use serde_json::json;

use self::pacing::Pacing;
use super::{RoleContext, RoleError, topic, write_summary};
use crate::clock::{Clock, MonotonicClock};
use crate::dataset::Split;
use crate::dataset::check::load_split;
use crate::dataset::expert::oracle_spec;
use crate::dataset::world::World;
use crate::ipc::{Domain, Sender, wait_until};
use crate::msg::{self, Command, EpisodeEnd, EpisodeStart, Observation, RecorderAck};

/// What one episode gave.
#[derive(Debug, Clone)]
pub struct EpisodeOutcome {
    /// The episode's id.
    pub episode_id: u64,
    /// Its scene.
    pub scene_id: String,
    /// The task metrics.
    pub metrics: EpisodeMetrics,
    /// Positions driven, the start first.
    pub driven: Vec<Point2<f64>>,
    /// Steps on which the body touched an obstacle.
    pub collisions: u64,
    /// The robot's velocity `[v, ω]` when the episode ended.
    pub final_velocity: [f64; 2],
}

/// Runs the sim role to the end of the configured episodes.
pub fn run(ctx: &RoleContext) -> Result<Vec<EpisodeOutcome>, RoleError> {
    let cfg = &ctx.cfg;
    let dir = cfg.dataset.dir.clone();
    let split = Split::parse(&cfg.run.split).ok_or_else(|| {
        RoleError::BadInput(format!(
            "run.split = {:?}: unknown split; expected train, val_seen, val_unseen or test_homes",
            cfg.run.split
        ))
    })?;
    let loaded = load_split(&dir, split)?;
    let gt = loaded.ground_truth.unwrap_or_default();
    let after_skip = loaded
        .episodes
        .episodes
        .get(cfg.run.skip_episodes as usize..)
        .unwrap_or_default();
    let take = match cfg.run.episodes {
        0 => after_skip.len(),
        n => (n as usize).min(after_skip.len()),
    };
    let (index, count) = (
        cfg.run.shard_index as usize,
        cfg.run.shard_count.max(1) as usize,
    );
    let episodes: Vec<_> = after_skip[..take]
        .iter()
        .skip(index)
        .step_by(count)
        .cloned()
        .collect();
    let episodes = episodes.as_slice();
    if episodes.is_empty() {
        return Err(RoleError::BadInput(format!(
            "{}: no episodes to run (it holds {}; run.skip_episodes = {})",
            loaded.file.display(),
            loaded.episodes.episodes.len(),
            cfg.run.skip_episodes
        )));
    }

    let domain = Domain::join(&ctx.domain, &cfg.ipc, "sim")?;
    let obs_tx = domain.sender::<Observation>(topic::OBSERVATION)?;
    let start_tx = domain.sender::<EpisodeStart>(topic::EPISODE_START)?;
    let end_tx = domain.sender::<EpisodeEnd>(topic::EPISODE_END)?;
    let cmd_rx = domain.latest_reader::<Command>(topic::COMMAND, ctx.startup_timeout())?;
    let recording = cfg.record.enabled;
    let ack_rx = if recording {
        Some(domain.latest_reader::<RecorderAck>(topic::RECORDER_ACK, ctx.startup_timeout())?)
    } else {
        None
    };
    // Lockstep needs every peer listening before the first message.
    let peers = 2 + usize::from(recording);
    wait_until(
        "the reasoner, the controller and the recorder",
        ctx.startup_timeout(),
        || {
            obs_tx.subscribers() >= peers
                && start_tx.subscribers() >= peers
                && end_tx.subscribers() >= peers
        },
    )?;

    let camera = Camera::from_config(cfg);
    let spec = EpisodeSpec::from_config(cfg);
    let metric_spec = MetricSpec::from_config(cfg);
    let mut pacing = Pacing::new(cfg, ack_rx);
    // Episodes come scene by scene, so one scene (with its renderer) is kept at a time.
    let mut loaded_world: Option<(String, World)> = None;
    // What drew the frames, so evaluations made on other renderers are told apart.
    let mut renderers = std::collections::BTreeSet::new();
    let mut outcomes = Vec::with_capacity(episodes.len());
    let mut sim_time_ns = 0u64;
    let bar = crate::progress::bar(episodes.len() as u64, "episodes", split.name());
    for (index, e) in episodes.iter().enumerate() {
        if loaded_world
            .as_ref()
            .is_none_or(|(id, _)| *id != e.scene_id)
        {
            // The old scene's renderer goes before the new one is made.
            drop(loaded_world.take());
            let world = World::load(cfg, &dir, &e.scene_id)?;
            renderers.insert(world.renderer.info().frames_from());
            loaded_world = Some((e.scene_id.clone(), world));
        }
        let Some((_, w)) = loaded_world.as_mut() else {
            return Err(RoleError::Runtime("no scene loaded".into()));
        };
        let field = GeodesicField::toward(&w.grid, &e.goal_xy()).ok_or_else(|| {
            RoleError::BadInput(format!(
                "{}: episode {}: the goal lies off the navigable area",
                loaded.file.display(),
                e.episode_id
            ))
        })?;
        let path = spec
            .expert_points(&w.grid, &e.start_xy(), &e.goal_xy())
            .ok_or_else(|| {
                RoleError::BadInput(format!(
                    "{}: episode {}: no path from the start to the goal",
                    loaded.file.display(),
                    e.episode_id
                ))
            })?;
        send_start(&start_tx, e, index, &path)?;
        tracing::info!(
            "episode {} ({}/{}) starts in {}",
            e.episode_id,
            index + 1,
            episodes.len(),
            e.scene_id
        );
        sim_time_ns = pacing.start_episode(sim_time_ns);

        let oracle = Oracle::new(&w.grid, &field, oracle_spec(cfg));
        let mut state = RobotState::at(e.start_xy(), e.start_yaw());
        let mut driven = vec![state.position];
        let mut label: Option<HighLevelAction> = None;
        let mut stopped = false;
        let mut collisions = 0u64;
        for tick in 0..u64::from(cfg.eval.max_steps) {
            let l = oracle.label(&state.position, state.yaw, label);
            label = Some(l);
            let geodesic = field.at(&w.grid, &state.position);
            send_observation(
                &obs_tx,
                &camera,
                w.scene.floor_z,
                &mut *w.renderer,
                &state,
                ObservationHeader {
                    episode_id: e.episode_id,
                    tick,
                    sim_time_ns,
                    oracle: l as u8,
                    geodesic,
                },
            )?;
            let (cmd, next_time_ns) =
                pacing.command(ctx, &cmd_rx, e.episode_id, tick, sim_time_ns)?;
            if cmd.stop {
                stopped = true;
                break;
            }
            w.robot.step(&mut state, cmd.linear, cmd.angular);
            collisions += u64::from(state.collided);
            sim_time_ns = next_time_ns;
            driven.push(state.position);
        }
        let reference: Vec<Point2<f64>> = gt
            .get(&e.episode_id)
            .map(|g| g.locations.iter().map(|p| p.xy()).collect())
            .unwrap_or_default();
        let m = metrics::evaluate(
            &DrivenTrajectory {
                positions: driven.clone(),
                stopped,
            },
            e.geodesic_distance,
            &reference,
            metrics::geodesic(&w.grid, &field),
            metric_spec,
        );
        end_tx.send(EpisodeEnd {
            version: msg::VERSION,
            stopped: u32::from(stopped),
            last: u32::from(index + 1 == episodes.len()),
            _pad: 0,
            episode_id: e.episode_id,
            index: index as u64,
            steps: driven.len() as u64 - 1,
            metrics: [
                m.ne,
                m.success_paper,
                m.success_strict,
                m.os,
                m.spl,
                m.spl_paper,
                m.tl,
                m.ndtw,
                m.sdtw,
            ],
            collisions,
        })?;
        tracing::info!(
            "episode {} ({}/{}): {} steps, NE {:.2} m, success {}",
            e.episode_id,
            index + 1,
            episodes.len(),
            driven.len() - 1,
            m.ne,
            m.success_strict
        );
        outcomes.push(EpisodeOutcome {
            episode_id: e.episode_id,
            scene_id: e.scene_id.clone(),
            metrics: m,
            driven,
            collisions,
            final_velocity: [state.linear, state.angular],
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    // Wake peers waiting on an observation, so they see the last episode end, and stay until
    // they have read it: a sample is gone with its publisher.
    // Peers that died hold their subscriptions until their resources are cleaned up.
    obs_tx.notify()?;
    let patience = match cfg.run.mode {
        Mode::Lockstep => ctx.startup_timeout(),
        Mode::Realtime => std::time::Duration::from_secs(5),
    };
    domain.clean_up_dead_peers();
    if wait_until("the peers to finish", patience, || {
        obs_tx.subscribers() == 0
    })
    .is_err()
    {
        tracing::warn!("the reasoner or the controller did not finish after the last episode");
    }
    let summary: Vec<serde_json::Value> = outcomes
        .iter()
        .map(|o| {
            json!({
                "episode_id": o.episode_id,
                "scene_id": o.scene_id,
                "metrics": o.metrics,
                "collisions": o.collisions,
                "final_velocity": o.final_velocity,
                "driven": o.driven.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
            })
        })
        .collect();
    write_summary(
        ctx,
        "sim.json",
        &json!({
            "split": split.name(),
            "watchdog": pacing.watchdog(),
            "renderers": renderers,
            "episodes": summary,
        }),
    )?;
    Ok(outcomes)
}

/// The small fields of an observation.
#[derive(Debug, Clone, Copy)]
struct ObservationHeader {
    episode_id: u64,
    tick: u64,
    sim_time_ns: u64,
    oracle: u8,
    geodesic: f64,
}

/// Zeroes a loaned sample so every byte of the message is initialised, and hands it back as a
/// message to fill in place. Messages hold only integers and floats, for which zero bytes are a
/// valid value.
fn zeroed<T>(slot: &mut MaybeUninit<T>) -> &mut T {
    // SAFETY: every message type is `repr(C)` plain data (integers, floats, arrays of them, a
    // `repr(u8)` enum whose zero is a variant), so the all-zero bit pattern is a valid value.
    unsafe {
        slot.as_mut_ptr().write_bytes(0, 1);
        slot.assume_init_mut()
    }
}

fn send_observation(
    tx: &Sender<Observation>,
    camera: &Camera,
    floor_z: f64,
    renderer: &mut dyn Renderer,
    state: &RobotState,
    h: ObservationHeader,
) -> Result<(), RoleError> {
    let mut sample = tx.publisher.loan_uninit().map_err(|e| tx.fail(e))?;
    let obs = zeroed(sample.payload_mut());
    obs.version = msg::VERSION;
    obs.width = camera.width;
    obs.height = camera.height;
    obs.collided = u8::from(state.collided);
    obs.oracle = h.oracle;
    obs.episode_id = h.episode_id;
    obs.tick = h.tick;
    obs.sim_time_ns = h.sim_time_ns;
    obs.pose = [state.position.x, state.position.y, state.yaw];
    obs.velocity = [state.linear, state.angular];
    obs.geodesic_m = h.geodesic;
    let n = camera.pixels();
    let view = camera.view(floor_z, state.position.x, state.position.y, state.yaw);
    let mut frame = Frame::new(camera, &mut obs.rgb[..n * 3], &mut obs.depth[..n])
        .map_err(|e| RoleError::BadInput(e.to_string()))?;
    renderer
        .render(&view, &mut frame)
        .map_err(|e| RoleError::Runtime(e.to_string()))?;
    // Stamped when the frame is ready, so its age measures the transfer and the peers.
    obs.stamp_ns = MonotonicClock.now_ns();
    // SAFETY: `zeroed` initialised every byte of the payload.
    let sample = unsafe { sample.assume_init() };
    sample.send().map_err(|e| tx.fail(e))?;
    tx.notify()?;
    Ok(())
}

fn send_start(
    tx: &Sender<EpisodeStart>,
    e: &robovln_sim::episode::Episode,
    index: usize,
    path: &[Point2<f64>],
) -> Result<(), RoleError> {
    if path.len() > msg::MAX_PATH {
        return Err(RoleError::BadInput(format!(
            "episode {}: the expert path has {} points, more than the {} a message carries",
            e.episode_id,
            path.len(),
            msg::MAX_PATH
        )));
    }
    let mut sample = tx.publisher.loan_uninit().map_err(|er| tx.fail(er))?;
    let m = zeroed(sample.payload_mut());
    m.version = msg::VERSION;
    m.episode_id = e.episode_id;
    m.index = index as u64;
    m.goal = [e.goal_position.x, e.goal_position.y];
    m.goal_radius_m = e.goal_radius;
    // Cut at a character boundary when the text is longer than the message holds.
    let mut text_len = e.instruction_text.len().min(msg::MAX_TEXT);
    while !e.instruction_text.is_char_boundary(text_len) {
        text_len -= 1;
    }
    m.text[..text_len].copy_from_slice(&e.instruction_text.as_bytes()[..text_len]);
    m.text_len = text_len as u32;
    let tokens = e.instruction_tokens.len().min(msg::MAX_TOKENS);
    m.tokens[..tokens].copy_from_slice(&e.instruction_tokens[..tokens]);
    m.token_len = tokens as u32;
    for (slot, p) in m.path.iter_mut().zip(path) {
        *slot = [p.x, p.y];
    }
    m.path_len = path.len() as u32;
    // SAFETY: `zeroed` initialised every byte of the payload.
    let sample = unsafe { sample.assume_init() };
    sample.send().map_err(|er| tx.fail(er))?;
    tx.notify()?;
    Ok(())
}
