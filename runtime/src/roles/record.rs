//! The recorder role: subscribes to the run's services, as a bag recorder does, and writes an
//! MCAP that opens in Foxglove. The controller does no I/O: its per-tick records reach the
//! recorder through a ring in shared memory. Chunked, and a chunk closed at least every
//! `record.flush_ms`, so a killed recorder loses at most the chunk it was filling. In lockstep
//! the sim waits for the recorder every `record.image_every` ticks, so nothing is dropped and
//! two runs record the same messages.

use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Duration;

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;
use mcap::records::{MessageHeader, Metadata};
use mcap::{WriteOptions, Writer};
use robovln_config::{Compression, Config, Mode};
use serde_json::{Value, json};

use super::{RoleContext, RoleError, WAIT_SLICE_MS, topic, write_summary};
use crate::clock::{Clock, MonotonicClock};
use crate::ipc::Domain;
use crate::msg::{
    CommandSource, Diagnostics, EpisodeEnd, EpisodeStart, Observation, RecorderAck, TickRecord,
};
use crate::roles::control::STAGES;

/// The channels, with their schema names.
pub const CHANNELS: [(&str, &str); 12] = [
    ("/robot/pose", "foxglove.PoseInFrame"),
    ("/path/reference", "foxglove.PosesInFrame"),
    ("/path/driven", "foxglove.PosesInFrame"),
    ("/camera/rgb", "foxglove.RawImage"),
    ("/camera/depth", "foxglove.RawImage"),
    ("/cmd", "robovln.Command"),
    ("/subgoal", "robovln.SubGoal"),
    ("/timing", "robovln.Timing"),
    ("/episode", "robovln.Episode"),
    ("/observation", "robovln.Observation"),
    ("/recorder", "robovln.RecorderStats"),
    ("/diagnostics", "robovln.Diagnostics"),
];

/// Ticks between lockstep acknowledgements when no images are recorded.
const ACK_EVERY_WITHOUT_IMAGES: u64 = 64;

/// Ticks between the recorder's acknowledgements in lockstep.
pub fn ack_every(cfg: &Config) -> u64 {
    match cfg.record.image_every {
        0 => ACK_EVERY_WITHOUT_IMAGES,
        n => u64::from(n),
    }
}

/// The MCAP file of a run.
pub fn record_file(ctx: &RoleContext) -> PathBuf {
    ctx.run_dir.join(&ctx.cfg.record.file)
}

struct Mcap {
    writer: Writer<BufWriter<File>>,
    channels: BTreeMap<&'static str, (u16, u32)>,
    path: PathBuf,
}

impl Mcap {
    fn create(path: &Path, cfg: &Config) -> Result<Self, RoleError> {
        let file = File::create(path)
            .map_err(|e| RoleError::Runtime(format!("{}: cannot create: {e}", path.display())))?;
        let compression = match cfg.record.compression {
            Compression::None => None,
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
        };
        let fail = |e: mcap::McapError| RoleError::Runtime(format!("{}: {e}", path.display()));
        let mut writer = WriteOptions::new()
            .compression(compression)
            .chunk_size(Some(cfg.record.chunk_bytes))
            .profile("robovln")
            .create(BufWriter::new(file))
            .map_err(fail)?;
        let mut channels = BTreeMap::new();
        for (topic, schema) in CHANNELS {
            let schema_id = writer
                .add_schema(schema, "jsonschema", schema_json(schema).as_bytes())
                .map_err(fail)?;
            let id = writer
                .add_channel(schema_id, topic, "json", &BTreeMap::new())
                .map_err(fail)?;
            channels.insert(topic, (id, 0u32));
        }
        let mut metadata = BTreeMap::new();
        metadata.insert("config_toml".to_owned(), cfg.to_canonical_toml());
        metadata.insert("config_hash".to_owned(), cfg.hash().to_string());
        writer
            .write_metadata(&Metadata {
                name: "robovln.config".into(),
                metadata,
            })
            .map_err(fail)?;
        Ok(Self {
            writer,
            channels,
            path: path.to_owned(),
        })
    }

    /// Closes the chunk being filled and writes it out.
    fn flush(&mut self) -> Result<(), RoleError> {
        self.writer
            .flush()
            .map_err(|e| RoleError::Runtime(format!("{}: {e}", self.path.display())))
    }

    fn write(&mut self, topic: &'static str, time_ns: u64, value: &Value) -> Result<(), RoleError> {
        let Some((id, seq)) = self.channels.get_mut(topic) else {
            return Err(RoleError::Runtime(format!("no channel {topic}")));
        };
        *seq += 1;
        let data = serde_json::to_vec(value)
            .map_err(|e| RoleError::Runtime(format!("cannot encode {topic}: {e}")))?;
        self.writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: *id,
                    sequence: *seq,
                    log_time: time_ns,
                    publish_time: time_ns,
                },
                &data,
            )
            .map_err(|e| RoleError::Runtime(format!("{}: {e}", self.path.display())))
    }

    fn finish(mut self) -> Result<(), RoleError> {
        self.writer
            .finish()
            .map(|_| ())
            .map_err(|e| RoleError::Runtime(format!("{}: {e}", self.path.display())))
    }
}

fn stamp(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn pose(x: f64, y: f64, yaw: f64) -> Value {
    let half = yaw / 2.0;
    json!({
        "position": { "x": x, "y": y, "z": 0.0 },
        "orientation": { "x": 0.0, "y": 0.0, "z": half.sin(), "w": half.cos() },
    })
}

/// What the recorder did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecorderStats {
    /// Tick records written.
    pub ticks: u64,
    /// Camera frames written.
    pub frames: u64,
    /// Tick records lost to a full ring.
    pub dropped_ticks: u64,
    /// Camera frames that were due but never seen.
    pub dropped_frames: u64,
}

/// Runs the recorder until the sim's last episode ends.
pub fn run(ctx: &RoleContext) -> Result<RecorderStats, RoleError> {
    let cfg = &ctx.cfg;
    let domain = Domain::join(&ctx.domain, &cfg.ipc, "recorder")?;
    let ack_tx = domain.latest_writer::<RecorderAck>(
        topic::RECORDER_ACK,
        RecorderAck {
            episode_id: u64::MAX,
            tick: u64::MAX,
        },
    )?;
    let start_rx = domain.receiver::<EpisodeStart>(topic::EPISODE_START)?;
    let end_rx = domain.receiver::<EpisodeEnd>(topic::EPISODE_END)?;
    let obs_rx = domain.receiver::<Observation>(topic::OBSERVATION)?;
    let mut ring = domain.ring_reader::<TickRecord>(topic::TICKS, ctx.startup_timeout())?;
    let realtime = cfg.run.mode == Mode::Realtime;
    // The controller's running summary is timing, which differs run to run: recorded in real
    // time only, so that lockstep records stay identical on every channel but `/timing`.
    let diagnostics = if realtime {
        Some(domain.latest_reader::<Diagnostics>(topic::DIAGNOSTICS, ctx.startup_timeout())?)
    } else {
        None
    };
    let mut last_diagnostics = 0u64;
    let clock = MonotonicClock;
    let flush_every_ns = u64::from(cfg.record.flush_ms) * 1_000_000;
    let mut next_flush_ns = clock.now_ns() + flush_every_ns;
    let mut mcap = Mcap::create(&record_file(ctx), cfg)?;

    let image_every = u64::from(cfg.record.image_every);
    let ack_every = ack_every(cfg);
    let mut stats = RecorderStats::default();
    let mut driven: Vec<Value> = Vec::new();
    let mut frames_due = 0u64;
    let mut pending_starts: VecDeque<(u64, Value)> = VecDeque::new();
    let mut pending_ends: VecDeque<EpisodeEnd> = VecDeque::new();
    let mut last_written: Option<(u64, u64, u64)> = None;
    let mut finished = false;
    let mut result = Ok(());
    while !finished {
        let _ = ring.wait(Duration::from_millis(WAIT_SLICE_MS));
        if ctx.cancelled() {
            break;
        }
        // Messages from different services arrive in any interleaving; they are written in
        // the order the run made them: an episode's start before its first tick, its end after
        // its last, so two runs record the same sequence on every channel. The ring's head is
        // read first: whatever the sim sent before a tick that is in the ring by then is
        // already waiting on its own service.
        let mut step = || -> Result<(), RoleError> {
            let head = ring.head();
            start_rx.drain(|s| pending_starts.push_back((s.episode_id, start_json(s))))?;
            end_rx.drain(|e| pending_ends.push_back(*e))?;
            let mut frames = Vec::new();
            obs_rx.drain(|o| {
                if image_every > 0 && o.tick % image_every == 0 {
                    frames.push(images(o));
                }
            })?;
            for (t, rgb, depth) in frames {
                mcap.write("/camera/rgb", t, &rgb)?;
                mcap.write("/camera/depth", t, &depth)?;
                stats.frames += 1;
            }
            let mut records = Vec::new();
            ring.drain_until(head, |r| records.push(r));
            for r in records {
                let new_observation =
                    last_written.is_none_or(|(id, tick, _)| (id, tick) != (r.episode_id, r.tick));
                if r.episode_id != NO_EPISODE
                    && last_written.is_none_or(|(id, _, _)| id != r.episode_id)
                {
                    if let Some((id, _, t)) = last_written {
                        finished |= write_end(&mut mcap, &mut pending_ends, id, t, &driven)?;
                    }
                    // Starts of episodes that never got a tick are dropped with it.
                    if let Some(at) = pending_starts
                        .iter()
                        .position(|(id, _)| *id == r.episode_id)
                    {
                        let (_, s) = &pending_starts[at];
                        driven.clear();
                        mcap.write("/path/reference", r.time_ns, &s["reference"])?;
                        mcap.write("/episode", r.time_ns, &s["episode"])?;
                        pending_starts.drain(..=at);
                    }
                }
                write_tick(&mut mcap, &r)?;
                stats.ticks += 1;
                if r.episode_id == NO_EPISODE {
                    // A real-time tick before the first observation: a command, no pose.
                    continue;
                }
                driven.push(pose(r.pose[0], r.pose[1], r.pose[2]));
                last_written = Some((r.episode_id, r.tick, r.time_ns));
                frames_due +=
                    u64::from(new_observation && image_every > 0 && r.tick % image_every == 0);
                if r.tick % ack_every == 0 {
                    ack_tx.write(RecorderAck {
                        episode_id: r.episode_id,
                        tick: r.tick,
                    })?;
                }
            }
            if let Some(d) = &diagnostics {
                let d = d.get();
                if d.stamp_ns != last_diagnostics {
                    last_diagnostics = d.stamp_ns;
                    mcap.write("/diagnostics", d.stamp_ns, &diagnostics_json(&d))?;
                }
            }
            if realtime {
                // In real time the controller ticks on its own clock, through episode ends
                // and after its peers die: an end is written when it comes.
                while let Some(e) = pending_ends.front() {
                    let (id, t) = (e.episode_id, last_written.map_or(0, |(_, _, t)| t));
                    finished |= write_end(&mut mcap, &mut pending_ends, id, t, &driven)?;
                }
                return Ok(());
            }
            // The run's last episode has no next one to close it: its end is written once its
            // last tick is.
            if let Some((id, tick, t)) = last_written
                && pending_ends
                    .iter()
                    .any(|e| e.episode_id == id && last_tick(e) == tick)
            {
                finished |= write_end(&mut mcap, &mut pending_ends, id, t, &driven)?;
            }
            Ok(())
        };
        if let Err(e) = step() {
            result = Err(e);
            break;
        }
        let now = clock.now_ns();
        if now >= next_flush_ns {
            next_flush_ns = now + flush_every_ns;
            if let Err(e) = mcap.flush() {
                result = Err(e);
                break;
            }
        }
    }
    stats.dropped_ticks = ring.dropped();
    stats.dropped_frames = frames_due.saturating_sub(stats.frames);
    mcap.write(
        "/recorder",
        0,
        &json!({
            "ticks": stats.ticks,
            "frames": stats.frames,
            "dropped_ticks": stats.dropped_ticks,
            "dropped_frames": stats.dropped_frames,
        }),
    )?;
    mcap.finish()?;
    result?;
    write_summary(
        ctx,
        "recorder.json",
        &json!({
            "file": record_file(ctx).display().to_string(),
            "ticks": stats.ticks,
            "frames": stats.frames,
            "dropped_ticks": stats.dropped_ticks,
            "dropped_frames": stats.dropped_frames,
        }),
    )?;
    Ok(stats)
}

/// The last tick of an episode: the stop, or the last step before the limit.
fn last_tick(e: &EpisodeEnd) -> u64 {
    if e.stopped != 0 {
        e.steps
    } else {
        e.steps.saturating_sub(1)
    }
}

/// Writes the end of episode `id` (the driven path, then the event) if it has arrived, and
/// says whether it was the run's last.
fn write_end(
    mcap: &mut Mcap,
    pending: &mut VecDeque<EpisodeEnd>,
    id: u64,
    t: u64,
    driven: &[Value],
) -> Result<bool, RoleError> {
    let Some(i) = pending.iter().position(|e| e.episode_id == id) else {
        return Ok(false);
    };
    let Some(e) = pending.remove(i) else {
        return Ok(false);
    };
    mcap.write(
        "/path/driven",
        t,
        &json!({
            "timestamp": stamp(t),
            "frame_id": "map",
            "episode_id": e.episode_id,
            "poses": driven,
        }),
    )?;
    mcap.write("/episode", t, &end_json(&e))?;
    Ok(e.last != 0)
}

/// The episode of a tick record that answered no observation.
const NO_EPISODE: u64 = u64::MAX;

fn write_tick(mcap: &mut Mcap, r: &TickRecord) -> Result<(), RoleError> {
    if r.episode_id != NO_EPISODE {
        write_observed(mcap, r)?;
    }
    write_command(mcap, r)
}

/// The pose and observation a tick answered.
fn write_observed(mcap: &mut Mcap, r: &TickRecord) -> Result<(), RoleError> {
    let t = r.time_ns;
    mcap.write(
        "/robot/pose",
        t,
        &json!({ "timestamp": stamp(t), "frame_id": "map", "pose": pose(r.pose[0], r.pose[1], r.pose[2]) }),
    )?;
    mcap.write(
        "/observation",
        t,
        &json!({
            "episode_id": r.episode_id,
            "tick": r.tick,
            "sim_time_ns": r.sim_time_ns,
            "pose": r.pose,
            "velocity": r.velocity,
            "geodesic_m": r.geodesic_m,
            "oracle": r.oracle,
            "collided": r.collided != 0,
        }),
    )
}

/// The command, the sub-goal in use and the stage timings of a tick.
fn write_command(mcap: &mut Mcap, r: &TickRecord) -> Result<(), RoleError> {
    let t = r.time_ns;
    let source = CommandSource::from_u8(r.source).map_or("unknown", CommandSource::name);
    mcap.write(
        "/cmd",
        t,
        &json!({
            "episode_id": r.episode_id,
            "tick": r.tick,
            "loop_tick": r.loop_tick,
            "v": r.command[0],
            "omega": r.command[1],
            "stop": r.stop != 0,
            "source": source,
            "safety_flags": r.safety_flags,
        }),
    )?;
    if r.fresh_subgoal != 0 {
        let n = (r.feature_len as usize).min(r.features.len());
        let mut subgoal = json!({
            "episode_id": r.episode_id,
            "tick": r.tick,
            "loop_tick": r.loop_tick,
            "subgoal": r.subgoal,
            "probabilities": r.probabilities,
            // Bit-exact, so that a replay feeds the low level what it read.
            "features_f32le": BASE64.encode(
                r.features[..n].iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>()
            ),
        });
        if r.has_direct != 0 {
            subgoal["direct"] = json!(r.direct);
        }
        mcap.write("/subgoal", t, &subgoal)?;
    }
    let us = r.stages_ns.map(|ns| ns as f64 / 1000.0);
    mcap.write(
        "/timing",
        t,
        &json!({
            "episode_id": r.episode_id,
            "tick": r.tick,
            "wake_us": us[0],
            "input_us": us[1],
            "policy_us": us[2],
            "safety_us": us[3],
            "publish_us": us[4],
            "obs_to_cmd_us": us[5],
        }),
    )
}

fn diagnostics_json(d: &Diagnostics) -> Value {
    let us = |ns: &[u64; 6]| -> Value {
        STAGES
            .iter()
            .zip(ns)
            .map(|(stage, &v)| ((*stage).to_owned(), json!(v as f64 / 1000.0)))
            .collect::<serde_json::Map<_, _>>()
            .into()
    };
    json!({
        "realtime": d.realtime != 0,
        "ticks": d.ticks,
        "overruns": d.overruns,
        "stale_ticks": d.stale_ticks,
        "allocations": d.allocations,
        "p50_us": us(&d.p50_ns),
        "p99_us": us(&d.p99_ns),
        "max_us": us(&d.max_ns),
    })
}

fn start_json(s: &EpisodeStart) -> Value {
    let n = (s.path_len as usize).min(s.path.len());
    let poses: Vec<Value> = s.path[..n].iter().map(|p| pose(p[0], p[1], 0.0)).collect();
    json!({
        "sim_time_ns": 0,
        "reference": {
            "timestamp": stamp(0),
            "frame_id": "map",
            "episode_id": s.episode_id,
            "poses": poses,
        },
        "episode": {
            "event": "start",
            "episode_id": s.episode_id,
            "index": s.index,
            "instruction": s.text(),
            "goal": s.goal,
            "goal_radius_m": s.goal_radius_m,
        },
    })
}

fn end_json(e: &EpisodeEnd) -> Value {
    let m = e.metrics;
    json!({
        "event": "end",
        "episode_id": e.episode_id,
        "index": e.index,
        "steps": e.steps,
        "stopped": e.stopped != 0,
        "collisions": e.collisions,
        "metrics": {
            "ne": m[0], "success_paper": m[1], "success_strict": m[2], "os": m[3], "spl": m[4],
            "spl_paper": m[5], "tl": m[6], "ndtw": m[7], "sdtw": m[8],
        },
    })
}

fn images(o: &Observation) -> (u64, Value, Value) {
    let (w, h) = (o.width as usize, o.height as usize);
    let n = (w * h).min(o.depth.len());
    let t = o.sim_time_ns;
    let depth: Vec<u8> = o.depth[..n].iter().flat_map(|d| d.to_le_bytes()).collect();
    let rgb = json!({
        "timestamp": stamp(t),
        "frame_id": "camera",
        "width": w,
        "height": h,
        "encoding": "rgb8",
        "step": w * 3,
        "data": BASE64.encode(&o.rgb[..n * 3]),
    });
    let depth = json!({
        "timestamp": stamp(t),
        "frame_id": "camera",
        "width": w,
        "height": h,
        "encoding": "32FC1",
        "step": w * 4,
        "data": BASE64.encode(depth),
    });
    (t, rgb, depth)
}

/// A JSON Schema for a channel: Foxglove's own for its types, an open object for ours.
fn schema_json(name: &str) -> String {
    let time = json!({"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}});
    let vec3 = json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}});
    let quat = json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}});
    let pose = json!({"type": "object", "properties": {"position": vec3, "orientation": quat}});
    let schema = match name {
        "foxglove.PoseInFrame" => json!({"type": "object", "properties": {
            "timestamp": time, "frame_id": {"type": "string"}, "pose": pose}}),
        "foxglove.PosesInFrame" => json!({"type": "object", "properties": {
            "timestamp": time, "frame_id": {"type": "string"},
            "poses": {"type": "array", "items": pose}}}),
        "foxglove.RawImage" => json!({"type": "object", "properties": {
            "timestamp": time, "frame_id": {"type": "string"},
            "width": {"type": "integer"}, "height": {"type": "integer"},
            "encoding": {"type": "string"}, "step": {"type": "integer"},
            "data": {"type": "string", "contentEncoding": "base64"}}}),
        _ => json!({"type": "object", "title": name}),
    };
    schema.to_string()
}
