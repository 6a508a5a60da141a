//! The reasoner role: the high-level agent. For `--agent expert` it passes the sim's oracle
//! label through as the sub-goal, so the three-process path is the same one a learned agent
//! takes. For `--agent hcm` it runs the trained high level with its encoders on each
//! observation it answers, and sends the sub-goal with the global visual features the
//! controller's low level reads (so do the `hcm_novision` and `hcm_early_fusion` ablations).
//! A flat agent (`seq2seq`, `pm`, `cma`, `hcm_flat`, `random`) sends its own (v, ω, stop) as
//! the sub-goal's direct command.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robovln_config::{AgentKind, Config};

use super::agreement::Agreement;
use super::{RoleContext, RoleError, await_answer, next_observation, topic, write_summary};
use crate::clock::{Clock, MonotonicClock};
use crate::ipc::Domain;
use crate::msg::{self, EpisodeEnd, EpisodeStart, Observation, SubGoal};

/// The random agent holds each draw this many ticks (a second at 30 Hz), so that it goes
/// somewhere instead of jittering in place.
const RANDOM_HOLD_TICKS: u64 = 30;
/// ... and stops with this chance at each draw: about every 12 s, near the expert's mean
/// episode of 354 steps.
const RANDOM_STOP_CHANCE: f64 = 1.0 / 12.0;

/// The random agent: its generator, reseeded per episode from the run's seed and the episode
/// id (so a shard gives each episode what the whole run would), and its current draw.
struct RandomAgent {
    seed: u64,
    limits: [f64; 2],
    rng: ChaCha8Rng,
    held: [f64; 3],
}

impl RandomAgent {
    fn command(&mut self, tick: u64) -> [f64; 3] {
        if tick.is_multiple_of(RANDOM_HOLD_TICKS) {
            let [v, w] = self.limits;
            let stop = tick > 0 && self.rng.random_bool(RANDOM_STOP_CHANCE);
            self.held = [
                self.rng.random_range(0.0..=v),
                self.rng.random_range(-w..=w),
                f64::from(u8::from(stop)),
            ];
        }
        self.held
    }
}

/// What decides the sub-goals.
enum HighLevel {
    Oracle,
    Random(Box<RandomAgent>),
    /// The HCM high level; with `agent.oracle_subgoals`, sending the oracle's sub-goal with
    /// its own features.
    #[cfg(feature = "model")]
    Hcm {
        reasoner: Box<robovln_policy::model::hcm::HcmReasoner>,
        /// `agent.oracle_subgoals`.
        oracle: bool,
        /// MiniLM and the token limit, when the high level reads WordPiece ids.
        wordpiece: Option<(
            std::sync::Arc<robovln_policy::model::pretrained::minilm::MiniLm>,
            usize,
        )>,
    },
    #[cfg(feature = "model")]
    Flat(Box<robovln_policy::model::flat::FlatReasoner>),
}

/// The sub-goal label of a flat agent, which makes no choice among the four.
const NO_CHOICE: usize = robovln_policy::rt::low_level::NO_SUBGOAL;

/// A sub-goal with nothing but its label and probabilities filled in.
fn subgoal(o: &Observation, label: usize, probabilities: [f32; 4]) -> SubGoal {
    SubGoal {
        version: msg::VERSION,
        subgoal: label as u32,
        episode_id: o.episode_id,
        tick: o.tick,
        stamp_ns: 0,
        probabilities,
        has_direct: 0,
        feature_len: 0,
        direct: [0.0; 3],
        features: [0.0; msg::MAX_FEATURES],
    }
}

impl HighLevel {
    fn load(cfg: &Config) -> Result<Self, RoleError> {
        let kind = cfg.agent.kind;
        if !cfg.agent.ensemble.is_empty() && (kind == AgentKind::Expert || kind.is_flat()) {
            return Err(RoleError::BadInput(format!(
                "agent.ensemble names {} weights directories, and the {} agent has no HCM high \
                 level for them to vote with; only hcm, hcm_novision and hcm_early_fusion take \
                 an ensemble",
                cfg.agent.ensemble.len(),
                kind.name()
            )));
        }
        match kind {
            AgentKind::Expert => Ok(Self::Oracle),
            AgentKind::Random => Ok(Self::Random(Box::new(RandomAgent {
                seed: cfg.run.seed,
                limits: [cfg.robot.max_linear_mps, cfg.robot.max_angular_radps],
                rng: ChaCha8Rng::seed_from_u64(cfg.run.seed),
                held: [0.0; 3],
            }))),
            #[cfg(feature = "model")]
            _ => load_learned(cfg),
            #[cfg(not(feature = "model"))]
            other => Err(RoleError::BadInput(format!(
                "agent.kind = {}: this robovln was built without the `model` feature; run the \
                 reasoner from a full build",
                other.name()
            ))),
        }
    }

    fn start_episode(&mut self, start: &EpisodeStart) -> Result<(), RoleError> {
        match self {
            Self::Oracle => Ok(()),
            Self::Random(r) => {
                r.rng = ChaCha8Rng::seed_from_u64(
                    r.seed ^ start.episode_id.wrapping_mul(0x9e37_79b9_7f4a_7c15),
                );
                Ok(())
            }
            #[cfg(feature = "model")]
            Self::Hcm {
                reasoner,
                wordpiece,
                ..
            } => {
                let failed = |e: String| RoleError::Runtime(format!("high level: {e}"));
                let ids;
                let tokens = match wordpiece {
                    Some((m, max)) => {
                        ids = m
                            .tokens(start.text(), *max)
                            .map_err(|e| failed(e.to_string()))?;
                        &ids[..]
                    }
                    None => words(start),
                };
                reasoner
                    .start_episode(tokens)
                    .map_err(|e| failed(e.to_string()))
            }
            #[cfg(feature = "model")]
            Self::Flat(f) => f
                .start_episode(words(start))
                .map_err(|e| RoleError::Runtime(format!("flat agent: {e}"))),
        }
    }

    /// The sub-goal to send for `o`, and the high level's own choice among the four (none
    /// for the oracle itself and for agents that make none).
    fn decide(&mut self, o: &Observation) -> Result<(SubGoal, Option<usize>), RoleError> {
        match self {
            Self::Oracle => {
                let label = usize::from(o.oracle.min(3));
                let mut p = [0.0f32; 4];
                p[label] = 1.0;
                Ok((subgoal(o, label, p), None))
            }
            Self::Random(r) => {
                let mut g = subgoal(o, NO_CHOICE, [0.25; 4]);
                g.has_direct = 1;
                g.direct = r.command(o.tick);
                Ok((g, None))
            }
            #[cfg(feature = "model")]
            Self::Hcm {
                reasoner, oracle, ..
            } => {
                let (rgb, depth, hh, w) = frame(o);
                let d = reasoner
                    .observe(o.tick, o.pose, rgb, depth, hh, w)
                    .map_err(|e| RoleError::Runtime(format!("high level: {e}")))?;
                let label = if *oracle {
                    usize::from(o.oracle.min(3))
                } else {
                    d.subgoal
                };
                let mut g = subgoal(o, label, d.probabilities);
                let n = d.features.len().min(msg::MAX_FEATURES);
                g.features[..n].copy_from_slice(&d.features[..n]);
                g.feature_len = n as u32;
                Ok((g, Some(d.subgoal)))
            }
            #[cfg(feature = "model")]
            Self::Flat(f) => {
                let (rgb, depth, hh, w) = frame(o);
                let d = f
                    .observe(rgb, depth, hh, w)
                    .map_err(|e| RoleError::Runtime(format!("flat agent: {e}")))?;
                let label = d.subgoal.unwrap_or(NO_CHOICE);
                let mut p = [0.25f32; 4];
                if let Some(g) = d.subgoal {
                    p = [0.0; 4];
                    p[g] = 1.0;
                }
                let mut g = subgoal(o, label, p);
                g.has_direct = 1;
                g.direct = d.command.map(f64::from);
                Ok((g, d.subgoal))
            }
        }
    }
}

/// An episode start's instruction tokens, as many as it says it holds.
#[cfg(feature = "model")]
fn words(start: &EpisodeStart) -> &[u32] {
    &start.tokens[..(start.token_len as usize).min(msg::MAX_TOKENS)]
}

/// An observation's RGB bytes and depth in metres, with its height and width.
#[cfg(feature = "model")]
fn frame(o: &Observation) -> (&[u8], &[f32], usize, usize) {
    let (w, h) = (o.width as usize, o.height as usize);
    (&o.rgb[..w * h * 3], &o.depth[..w * h], h, w)
}

/// The learned agent `agent.kind` names, from `agent.weights_dir`, checked against the
/// config: the HCM high level (or its no-vision ablation) or a flat agent.
#[cfg(feature = "model")]
fn load_learned(cfg: &Config) -> Result<HighLevel, RoleError> {
    use robovln_policy::model::flat::FlatReasoner;
    let file = cfg.agent.weights_dir.join(super::HIGH_LEVEL_FILE);
    let bad = |why: String| RoleError::BadInput(format!("{}: {why}", file.display()));
    let kind = cfg.agent.kind.name();
    let hint = format!("(train one with `robovln train --agent {kind}`)");
    let (tensors, trained) = read_high_level(cfg, &file, &hint, &bad)?;
    let px = robovln_policy::model::encoders::FRAME_PX as u32;
    if (cfg.sensor.width, cfg.sensor.height) != (px, px) {
        return Err(bad(format!(
            "the small encoders take {px}×{px} frames; sensor.width and sensor.height are {} \
             and {}",
            cfg.sensor.width, cfg.sensor.height
        )));
    }
    crate::train::check_encoders(cfg)?;
    if cfg.agent.reasoner_period != trained {
        // A recurrent high level learns the pace of the frames it was shown; at another it
        // drives measurably worse (docs/results.md, "The high level at a lower rate").
        tracing::warn!(
            "agent.reasoner_period = {}: {} was trained answering one tick in {trained}, and \
             here sees one frame in {}; expect it to drive worse than at {trained}",
            cfg.agent.reasoner_period,
            file.display(),
            cfg.agent.reasoner_period
        );
    }
    if cfg.agent.kind.is_flat() {
        let flat = FlatReasoner::from_file(&tensors).map_err(|e| bad(e.to_string()))?;
        return Ok(HighLevel::Flat(Box::new(flat)));
    }
    let (mut reasoner, frozen) = hcm_reasoner(cfg, &tensors, &bad)?;
    for dir in &cfg.agent.ensemble {
        let voter = voter(cfg, dir, trained)?;
        reasoner.add_voter(voter).map_err(|e| {
            RoleError::BadInput(format!(
                "{} (agent.ensemble): {e}",
                dir.join(super::HIGH_LEVEL_FILE).display()
            ))
        })?;
    }
    Ok(HighLevel::Hcm {
        reasoner: Box::new(reasoner),
        oracle: cfg.agent.oracle_subgoals,
        wordpiece: frozen
            .text
            .map(|m| (m, cfg.agent.max_instruction_tokens as usize)),
    })
}

/// The high level in `dir`, one of `agent.ensemble`, checked as `agent.weights_dir`'s is and
/// against the period `period` that one was trained at.
#[cfg(feature = "model")]
fn voter(
    cfg: &Config,
    dir: &std::path::Path,
    period: u32,
) -> Result<robovln_policy::model::hcm::HcmReasoner, RoleError> {
    let file = dir.join(super::HIGH_LEVEL_FILE);
    let bad =
        |why: String| RoleError::BadInput(format!("{} (agent.ensemble): {why}", file.display()));
    let (tensors, trained) = read_high_level(cfg, &file, "(agent.ensemble)", &bad)?;
    if trained != period {
        return Err(bad(format!(
            "trained answering one tick in {trained}, and agent.weights_dir's high level one in \
             {period}; the voters must answer together"
        )));
    }
    hcm_reasoner(cfg, &tensors, &bad).map(|(r, _)| r)
}

/// The tensors of the high-level `file`, checked to be of the agent and profile `cfg` runs,
/// and the period they were trained answering at. `hint` follows a read error, which names
/// the file already.
#[cfg(feature = "model")]
fn read_high_level(
    cfg: &Config,
    file: &std::path::Path,
    hint: &str,
    bad: &dyn Fn(String) -> RoleError,
) -> Result<(robovln_policy::rt::weights::TensorFile, u32), RoleError> {
    let tensors = robovln_policy::rt::weights::TensorFile::read(file)
        .map_err(|e| RoleError::BadInput(format!("{e} {hint}")))?;
    if let Some(why) = super::weights_mismatch(&tensors, cfg) {
        return Err(bad(why));
    }
    let trained = tensors.trained_period().map_err(|e| bad(e.to_string()))?;
    Ok((tensors, trained))
}

/// The HCM high level of `tensors` with its encoders, set up and checked against `cfg`.
#[cfg(feature = "model")]
fn hcm_reasoner(
    cfg: &Config,
    tensors: &robovln_policy::rt::weights::TensorFile,
    bad: &dyn Fn(String) -> RoleError,
) -> Result<
    (
        robovln_policy::model::hcm::HcmReasoner,
        robovln_policy::model::encoders::Frozen,
    ),
    RoleError,
> {
    use robovln_policy::model::hcm::HcmReasoner;
    let frozen = frozen_for(cfg, tensors, bad)?;
    let mut reasoner = HcmReasoner::from_file(tensors, &frozen).map_err(|e| bad(e.to_string()))?;
    reasoner.set_stop_phase_probability(cfg.agent.stop_phase_probability as f32);
    reasoner.set_stop_phase_progress(cfg.agent.stop_phase_progress as f32);
    reasoner.set_stop_phase_earliest_tick(u64::from(cfg.agent.earliest_stop_tick));
    reasoner.set_stop_phase_floor(
        cfg.agent.stop_phase_floor as f32,
        u64::from(cfg.agent.stop_phase_floor_tick),
    );
    let dims = reasoner.dims();
    let a = &cfg.agent;
    if a.stop_phase_progress < 1.0 && !dims.progress_head {
        return Err(bad(format!(
            "a high level without a progress head; agent.stop_phase_progress = {} needs one \
             (train with agent.progress_head = true)",
            a.stop_phase_progress
        )));
    }
    if let Some(camera) = dims.top_down
        && (camera.hfov_deg, camera.height_m) != (cfg.sensor.hfov_deg, cfg.robot.camera_height_m)
    {
        return Err(bad(format!(
            "its top-down memory projects the frames of a camera of {}° {} m above the floor; \
             sensor.hfov_deg and robot.camera_height_m are {} and {}",
            camera.hfov_deg, camera.height_m, cfg.sensor.hfov_deg, cfg.robot.camera_height_m
        )));
    }
    check_depth_scan(cfg, &dims, bad)?;
    let scan_bins = dims.depth_scan.map_or(0, |s| s.bins);
    if dims.rgb + dims.depth + scan_bins > msg::MAX_FEATURES
        || dims.rgb != a.rgb_feature_dim as usize
        || dims.depth != a.depth_feature_dim as usize
    {
        return Err(bad(format!(
            "gives {} RGB and {} depth features; agent.rgb_feature_dim and \
             agent.depth_feature_dim say {} and {} (at most {} in all)",
            dims.rgb,
            dims.depth,
            a.rgb_feature_dim,
            a.depth_feature_dim,
            msg::MAX_FEATURES
        )));
    }
    Ok((reasoner, frozen))
}

/// Refuses a high level whose range scan for the low level is measured with another camera
/// than `cfg`'s, or that the low level beside it in `agent.weights_dir` does not read (the
/// controller would stop the robot on every tick).
#[cfg(feature = "model")]
fn check_depth_scan(
    cfg: &Config,
    dims: &robovln_policy::model::high_level::HighLevelDims,
    bad: &dyn Fn(String) -> RoleError,
) -> Result<(), RoleError> {
    let sent = dims.depth_scan.map_or(0, |s| s.bins);
    if let Some(scan) = dims.depth_scan {
        let camera = (
            cfg.sensor.hfov_deg,
            cfg.robot.camera_height_m,
            cfg.robot.height_m,
        );
        if (scan.hfov_deg, scan.camera_height_m, scan.top_m) != camera {
            return Err(bad(format!(
                "its range scan is measured by a camera of {}° {} m above the floor on a robot \
                 {} m tall; sensor.hfov_deg, robot.camera_height_m and robot.height_m are {}, \
                 {} and {}",
                scan.hfov_deg, scan.camera_height_m, scan.top_m, camera.0, camera.1, camera.2
            )));
        }
    }
    let low = cfg.agent.weights_dir.join(super::LOW_LEVEL_FILE);
    if !low.exists() {
        return Ok(());
    }
    let file = robovln_policy::rt::weights::TensorFile::read(&low)
        .map_err(|e| RoleError::BadInput(e.to_string()))?;
    let read = robovln_policy::rt::low_level::depth_scan_bins(&file)
        .map_err(|e| RoleError::BadInput(e.to_string()))?;
    if read != sent {
        return Err(RoleError::BadInput(format!(
            "{}: reads a range scan of {read} bands beside its features; the high level beside \
             it sends {sent} (weights of two different runs?)",
            low.display()
        )));
    }
    Ok(())
}

/// The frozen encoders the weights' high level reads, MobileNetV2 at the side it was trained
/// at; `agent.rgb_encoder` and `agent.text_encoder` must name the encoders the weights were
/// trained over.
#[cfg(feature = "model")]
fn frozen_for(
    cfg: &Config,
    tensors: &robovln_policy::rt::weights::TensorFile,
    bad: &dyn Fn(String) -> RoleError,
) -> Result<robovln_policy::model::encoders::Frozen, RoleError> {
    use robovln_config::{RgbEncoder, TextEncoder};
    use robovln_policy::model::hcm::{
        RGB_ENCODER_CNN, RGB_ENCODER_KEY, RGB_ENCODER_MOBILENET, RGB_INPUT_PX_KEY,
        TEXT_ENCODER_KEY, TEXT_ENCODER_LEARNED, TEXT_ENCODER_MINILM,
    };
    let a = &cfg.agent;
    let asked = [
        (
            RGB_ENCODER_KEY,
            RGB_ENCODER_CNN,
            match a.rgb_encoder {
                RgbEncoder::Cnn => RGB_ENCODER_CNN,
                RgbEncoder::MobilenetV2 => RGB_ENCODER_MOBILENET,
            },
        ),
        (
            TEXT_ENCODER_KEY,
            TEXT_ENCODER_LEARNED,
            match a.text_encoder {
                TextEncoder::Learned => TEXT_ENCODER_LEARNED,
                TextEncoder::Minilm => TEXT_ENCODER_MINILM,
            },
        ),
    ];
    for (key, absent, asked) in asked {
        let trained = tensors.metadata.get(key).map_or(absent, String::as_str);
        if trained != asked {
            return Err(bad(format!(
                "a high level trained with {key} {trained}; agent.{key} is {asked}"
            )));
        }
    }
    let mut frozen = crate::train::frozen_encoders(cfg)?;
    if let Some(rgb) = &mut frozen.rgb {
        rgb.input_px = tensors
            .meta::<usize>(RGB_INPUT_PX_KEY)
            .map_err(|e| bad(e.to_string()))?;
    }
    Ok(frozen)
}

/// Loads the high level `cfg` names, as the role will, and drops it: a check before a run.
pub fn check(cfg: &Config) -> Result<(), RoleError> {
    HighLevel::load(cfg).map(drop)
}

/// Runs the reasoner until the sim's last episode ends, and writes `reasoner.json`: the
/// sub-goals sent, and how the high level's own choices compare with the oracle's labels.
/// Returns the sub-goals sent.
pub fn run(ctx: &RoleContext) -> Result<u64, RoleError> {
    let cfg = &ctx.cfg;
    let mut high = HighLevel::load(cfg)?;
    let domain = Domain::join(&ctx.domain, &cfg.ipc, "reasoner")?;
    let subgoal_tx = domain.sender::<SubGoal>(topic::SUBGOAL)?;
    let end_rx = domain.receiver::<EpisodeEnd>(topic::EPISODE_END)?;
    // The sim starts once every peer listens to episode starts.
    let start_rx = domain.receiver::<EpisodeStart>(topic::EPISODE_START)?;
    // Subscribed last: the sim starts once every role is subscribed here.
    let obs_rx = domain.receiver::<Observation>(topic::OBSERVATION)?;

    let period = u64::from(cfg.agent.reasoner_period.max(1));
    let clock = MonotonicClock;
    let mut last: Option<(u64, u64)> = None;
    let mut episode: Option<u64> = None;
    let mut sent = 0u64;
    let mut agreement = Agreement::default();
    while let Some(obs) = next_observation(ctx, &obs_rx, &end_rx, last)? {
        let o = obs.payload();
        last = Some((o.episode_id, o.tick));
        if episode != Some(o.episode_id) {
            let start = await_answer(ctx, &start_rx, |s| s.episode_id == o.episode_id)?;
            high.start_episode(start.payload())?;
            episode = Some(o.episode_id);
        }
        if !o.tick.is_multiple_of(period) {
            continue;
        }
        let (mut g, chosen) = high.decide(o)?;
        g.stamp_ns = clock.now_ns();
        subgoal_tx.send(g)?;
        sent += 1;
        if let Some(c) = chosen {
            agreement.count(o.episode_id, usize::from(o.oracle), c);
        }
    }
    write_summary(
        ctx,
        "reasoner.json",
        &serde_json::json!({ "sent": sent, "subgoals": agreement.to_json() }),
    )?;
    Ok(sent)
}

#[cfg(all(test, feature = "model"))]
mod tests {
    #![allow(clippy::unwrap_used)]

    use robovln_policy::model::hcm::read_high_metadata;
    use robovln_policy::rt::depth_scan::ScanSpec;
    use robovln_policy::rt::low_level::DEPTH_SCAN_BINS_KEY;
    use robovln_policy::rt::weights::TensorFile;

    use super::*;

    const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/small");

    /// The shipped weights copied into a directory of `cfg`'s, the low level's scan set to
    /// `bins` bands.
    fn weights_with_low_scan(dir: &std::path::Path, bins: Option<usize>) -> Config {
        let shipped = std::path::Path::new(SHIPPED);
        let mut low = TensorFile::read(&shipped.join(super::super::LOW_LEVEL_FILE)).unwrap();
        if let Some(b) = bins {
            low.metadata
                .insert(DEPTH_SCAN_BINS_KEY.into(), b.to_string());
        }
        low.write(&dir.join(super::super::LOW_LEVEL_FILE)).unwrap();
        let mut cfg = Config::default();
        cfg.agent.weights_dir = dir.to_owned();
        cfg
    }

    #[test]
    fn a_scan_the_low_level_does_not_read_or_another_cameras_scan_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let high =
            TensorFile::read(&std::path::Path::new(SHIPPED).join(super::super::HIGH_LEVEL_FILE))
                .unwrap();
        let plain = read_high_metadata(&high).unwrap();
        let cfg = weights_with_low_scan(tmp.path(), None);
        let scan = ScanSpec {
            bins: 8,
            hfov_deg: cfg.sensor.hfov_deg,
            camera_height_m: cfg.robot.camera_height_m,
            top_m: cfg.robot.height_m,
        };
        let scanning = robovln_policy::model::high_level::HighLevelDims {
            depth_scan: Some(scan),
            ..plain
        };
        let bad = |why: String| RoleError::BadInput(why);
        assert!(check_depth_scan(&cfg, &plain, &bad).is_ok());
        let err = check_depth_scan(&cfg, &scanning, &bad)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("low_level.safetensors")
                && err.contains("0 bands")
                && err.contains("sends 8"),
            "{err}"
        );
        let cfg = weights_with_low_scan(tmp.path(), Some(8));
        assert!(check_depth_scan(&cfg, &scanning, &bad).is_ok());
        assert!(check_depth_scan(&cfg, &plain, &bad).is_err());
        let mut other = cfg.clone();
        other.robot.camera_height_m = 0.5;
        let err = check_depth_scan(&other, &scanning, &bad)
            .unwrap_err()
            .to_string();
        assert!(err.contains("robot.camera_height_m"), "{err}");
    }
}
