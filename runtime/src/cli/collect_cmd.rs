//! `robovln collect`: expert demonstrations for imitation learning, and the train episodes a
//! learned agent drove added to them (`--along`).

use std::path::PathBuf;

use clap::Args;
use serde_json::json;

use super::{CliError, ConfigSource, output};
use crate::dataset::Split;
use crate::demos::along::{AlongPlan, collect_along};
use crate::demos::collect::{CollectPlan, collect};
use crate::demos::{FrameEncoder, Manifest};

#[derive(Debug, Args)]
pub struct CollectArgs {
    /// The dataset directory (default: dataset.dir).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// The demos directory to write (with --along: to add to).
    #[arg(long, value_name = "DEMOS")]
    pub out: PathBuf,
    /// Instead of driving the expert, add the train episodes of this record (a `robovln eval
    /// --split train --record` or `run` over train) to DEMOS: frames rendered along the
    /// agent's poses, labelled with the oracle's sub-goals (DAgger); repeatable.
    #[arg(
        long,
        value_name = "RECORD",
        conflicts_with_all = ["splits", "episodes"]
    )]
    pub along: Vec<PathBuf>,
    /// With --along: take records whose oracle labelled the stop phase within a wider radius
    /// (their `dataset.oracle_stop_radius_m`) than DEMOS was, so that the agent's own passes
    /// near the goal, at speed, are taught as stops too; the manifest keeps each record's
    /// radius. Without it such a record exits 2.
    #[arg(long, requires = "along")]
    pub wider_stop: bool,
    /// With --along: teach the low level too. Each of the agent's poses outside the stop
    /// phase is labelled with the command the expert's feedback controller gives from there,
    /// toward a carrot on the shortest path to the goal, so the low level learns to steer
    /// back from where its own commands took it (near furniture, off the expert's path).
    /// Without it the agent's poses teach the high level alone.
    #[arg(long, requires = "along")]
    pub expert_commands: bool,
    /// Splits to collect, in order (default: train and val_seen).
    #[arg(long = "split", value_name = "SPLIT")]
    pub splits: Vec<String>,
    /// At most this many episodes per split (default: all).
    #[arg(long, value_name = "N")]
    pub episodes: Option<usize>,
    /// Print the manifest as one JSON object.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub source: ConfigSource,
}

pub fn run(args: CollectArgs) -> Result<(), CliError> {
    let cfg = args.source.load(Vec::new())?;
    let data = args.data.unwrap_or_else(|| cfg.dataset.dir.clone());
    let encoder = frame_encoder(&cfg)?;
    let encoder = encoder.as_deref();
    if !args.along.is_empty() {
        let plan = AlongPlan {
            data,
            demos: args.out,
            records: args.along,
            wider_stop: args.wider_stop,
            expert_commands: args.expert_commands,
        };
        let m = collect_along(&cfg, &plan, encoder)?;
        return report(&m, &plan.demos, args.json);
    }
    let names = if args.splits.is_empty() {
        vec!["train".to_owned(), "val_seen".to_owned()]
    } else {
        args.splits.clone()
    };
    let splits = names
        .iter()
        .map(|n| {
            Split::parse(n).ok_or_else(|| {
                CliError::BadInput(format!(
                    "--split {n}: unknown split; expected train, val_seen, val_unseen or \
                     test_homes"
                ))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let plan = CollectPlan {
        data,
        out: args.out,
        splits,
        limit: args.episodes,
    };
    let m = collect(&cfg, &plan, encoder)?;
    report(&m, &plan.out, args.json)
}

/// Frozen MobileNetV2, whose feature maps the demos then cache, when `agent.rgb_encoder`
/// asks for it.
fn frame_encoder(cfg: &robovln_config::Config) -> Result<Option<Box<dyn FrameEncoder>>, CliError> {
    #[cfg(feature = "model")]
    return Ok(crate::train::frozen_rgb(cfg)?.map(|net| {
        Box::new(crate::train::frame_maps::MobileNetMaps(net)) as Box<dyn FrameEncoder>
    }));
    #[cfg(not(feature = "model"))]
    match cfg.agent.rgb_encoder {
        robovln_config::RgbEncoder::Cnn => Ok(None),
        robovln_config::RgbEncoder::MobilenetV2 => Err(CliError::BadInput(
            "agent.rgb_encoder = mobilenet_v2: this robovln was built without the `model` \
             feature, which runs MobileNetV2 to cache its feature maps; collect from a full build"
                .into(),
        )),
    }
}

/// Prints what `out` now holds.
fn report(m: &Manifest, out: &std::path::Path, json: bool) -> Result<(), CliError> {
    if json {
        return output::json(&json!(m));
    }
    let mut text = String::new();
    for s in &m.splits {
        text.push_str(&format!(
            "{:<10} {:>6} episodes {:>9} steps {:>4} chunks\n",
            s.split,
            s.episodes,
            s.steps,
            s.chunks.len()
        ));
    }
    for a in &m.aggregated {
        text.push_str(&format!(
            "  of which {:>6} episodes {:>9} steps {:>4} chunks driven by {} ({}, added in \
             {:.1} s){}\n",
            a.episodes,
            a.steps,
            a.chunks.len(),
            a.agent,
            a.record.display(),
            a.seconds,
            a.oracle_stop_radius_m
                .map(|r| format!(", its stop phase labelled within {r} m"))
                .unwrap_or_default()
        ));
    }
    if let Some(c) = &m.rgb_features {
        text.push_str(&format!(
            "each frame's {} feature map cached ({}×{}×{} of {}² frames, f16)\n",
            c.encoder, c.channels, c.height, c.width, c.input_px
        ));
    }
    // Demos collected before the renderer was recorded do not say what drew them.
    let drawn = if m.renderers.is_empty() {
        String::new()
    } else {
        format!("; frames drawn by {}", m.renderers.join(" and "))
    };
    text.push_str(&format!(
        "{}×{} RGB-D at {} Hz in {} (the expert's episodes collected in {:.1} s{drawn})\n",
        m.width,
        m.height,
        m.rate_hz,
        out.display(),
        m.seconds,
    ));
    output::stdout(&text)
}
