//! `robovln run`: the supervisor. It makes sure the benchmark exists, starts the roles (as
//! processes, or as threads with `--in-process`), watches them, stops them all when one fails,
//! and writes the run's outputs from what they report.

mod latency_figure;
pub mod report;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use robovln_config::Config;

use crate::clock::{Clock, MonotonicClock};
use crate::dataset::build::{BuildPlan, build, homes_in};
use crate::dataset::{DatasetError, SPLITS, Split, split_file};
use crate::roles::{self, RoleContext, RoleError};

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad input: a dataset, scene or config that cannot run.
    #[error("{0}")]
    BadInput(String),
    /// A role failed, or the supervisor could not do its work.
    #[error("{0}")]
    Runtime(String),
    /// Ctrl-C or SIGTERM stopped the run.
    #[error("{0}")]
    Interrupted(String),
}

impl From<DatasetError> for RunError {
    fn from(e: DatasetError) -> Self {
        match e {
            DatasetError::BadInput(m) => Self::BadInput(m),
            DatasetError::Runtime(m) => Self::Runtime(m),
        }
    }
}

/// The roles, in the order they are started; the recorder only when `record.enabled`.
pub fn roles(cfg: &Config) -> Vec<&'static str> {
    let mut r = vec!["control", "reason"];
    if cfg.record.enabled {
        r.push("record");
    }
    r.push("sim");
    r
}

/// Builds the default benchmark into `dataset.dir` on first use, when no split is there yet.
pub fn ensure_dataset(cfg: &Config) -> Result<(), RunError> {
    let split = Split::parse(&cfg.run.split).ok_or_else(|| {
        RunError::BadInput(format!(
            "run.split = {:?}: unknown split; expected train, val_seen, val_unseen or test_homes",
            cfg.run.split
        ))
    })?;
    if split_file(&cfg.dataset.dir, split).exists() {
        return Ok(());
    }
    // A benchmark that is there but lacks the split is not rebuilt in place: a training run or
    // another evaluation may be reading it, and a rebuild would change its episodes under them.
    if SPLITS
        .into_iter()
        .any(|s| split_file(&cfg.dataset.dir, s).exists())
    {
        let fetch = if split == Split::TestHomes {
            "fetch the homes with `robovln assets fetch`, then "
        } else {
            ""
        };
        return Err(RunError::BadInput(format!(
            "the benchmark in {dir} has no {name} split (it was built without it), and is not \
             rebuilt in place; {fetch}build it again with `robovln dataset build --out {dir}`, \
             or point `dataset.dir` at another",
            dir = cfg.dataset.dir.display(),
            name = split.name(),
        )));
    }
    let fetched = cfg
        .run
        .assets_dir
        .join(crate::dataset::furniture::SWEETHOME3D)
        .join(robovln_sim::scene::sh3d::EXAMPLES_DIR);
    let homes_dir = if !cfg.dataset.homes_dir.as_os_str().is_empty() {
        Some(cfg.dataset.homes_dir.clone())
    } else {
        fetched.is_dir().then_some(fetched)
    };
    let homes = match homes_dir {
        Some(d) => homes_in(&d)?,
        None => Vec::new(),
    };
    tracing::info!(
        "building the benchmark into {} (first use; `robovln dataset build` does this alone)",
        cfg.dataset.dir.display()
    );
    let plan = BuildPlan {
        out: cfg.dataset.dir.clone(),
        seen_scenes: cfg.dataset.seen_scenes,
        unseen_scenes: cfg.dataset.unseen_scenes,
        homes,
        threads: threads(cfg),
        vocabulary: None,
    };
    let stats = build(cfg, &plan)?;
    tracing::info!(
        "benchmark built in {:.1} s: {} episodes, {:.1}% of candidates kept",
        stats.build_seconds,
        stats.total.kept,
        100.0 * stats.kept_share
    );
    if !split_file(&cfg.dataset.dir, split).exists() {
        return Err(RunError::BadInput(format!(
            "the benchmark in {} has no {} split",
            cfg.dataset.dir.display(),
            split.name()
        )));
    }
    Ok(())
}

/// Worker threads from `run.threads` (0: every core).
pub fn threads(cfg: &Config) -> usize {
    match cfg.run.threads {
        0 => std::thread::available_parallelism().map_or(1, usize::from),
        n => n as usize,
    }
}

/// Runs the roles for `cfg` under `domain`, as threads or processes as `run.in_process` says,
/// and writes the run's outputs into `run_dir`.
pub fn execute(
    cfg: &Config,
    run_dir: &Path,
    domain: String,
) -> Result<report::RunReport, RunError> {
    // Every role, and the config.toml the run's processes read, keep the weights' pace.
    let mut cfg = cfg.clone();
    crate::roles::period::follow_trained(&mut cfg)
        .map_err(|e| RunError::BadInput(e.to_string()))?;
    let cfg = &cfg;
    std::fs::create_dir_all(run_dir)
        .map_err(|e| RunError::Runtime(format!("{}: cannot create: {e}", run_dir.display())))?;
    for stale in [
        "sim.json",
        "controller.json",
        "recorder.json",
        "metrics.json",
    ] {
        let _ = std::fs::remove_file(run_dir.join(stale));
    }
    let config_file = run_dir.join("config.toml");
    std::fs::write(&config_file, cfg.to_canonical_toml())
        .map_err(|e| RunError::Runtime(format!("{}: cannot write: {e}", config_file.display())))?;
    let ctx = RoleContext {
        cfg: cfg.clone(),
        domain,
        run_dir: run_dir.to_owned(),
        cancel: Arc::new(AtomicBool::new(false)),
    };
    tracing::info!(
        "running {} episodes of {} with the {} agent in {} mode, {} ({}), into {}",
        cfg.run.episodes,
        cfg.run.split,
        cfg.agent.kind.name(),
        cfg.run.mode.name(),
        if cfg.run.in_process {
            "as threads"
        } else {
            "as three processes"
        },
        ctx.domain,
        run_dir.display()
    );
    let clock = MonotonicClock;
    let began = clock.now_ns();
    if cfg.run.in_process {
        run_in_process(&ctx)?;
    } else {
        let exe = std::env::current_exe()
            .map_err(|e| RunError::Runtime(format!("cannot find the robovln executable: {e}")))?;
        run_processes(&ctx, &exe, &config_file)?;
    }
    let wall = (clock.now_ns() - began) as f64 / 1e9;
    report::write(cfg, run_dir, wall, cfg.run.in_process)
}

/// Runs the roles as threads of this process.
pub fn run_in_process(ctx: &RoleContext) -> Result<(), RunError> {
    std::thread::scope(|s| {
        let spawn = |name: &'static str, f: fn(&RoleContext) -> Result<(), RoleError>| {
            let ctx = ctx.clone();
            s.spawn(move || {
                let r = f(&ctx);
                if r.is_err() {
                    ctx.cancel.store(true, Ordering::Relaxed);
                }
                (name, r)
            })
        };
        let mut handles = vec![
            spawn("controller", |c| roles::control::run(c).map(|_| ())),
            spawn("reasoner", |c| roles::reason::run(c).map(|_| ())),
        ];
        if ctx.cfg.record.enabled {
            handles.push(spawn("recorder", |c| roles::record::run(c).map(|_| ())));
        }
        handles.push(spawn("sim", |c| roles::sim::run(c).map(|_| ())));
        let mut first: Option<RunError> = None;
        for h in handles {
            let (name, r) = h
                .join()
                .unwrap_or(("a role", Err(RoleError::Runtime("it panicked".into()))));
            match r {
                Ok(()) | Err(RoleError::Cancelled) => {}
                Err(e) => {
                    let err = match e {
                        RoleError::BadInput(m) => RunError::BadInput(format!("{name}: {m}")),
                        other => RunError::Runtime(format!("the {name} failed: {other}")),
                    };
                    first.get_or_insert(err);
                }
            }
        }
        if crate::signals::interrupted() {
            return Err(interrupted(ctx));
        }
        first.map_or(Ok(()), Err)
    })
}

fn interrupted(ctx: &RoleContext) -> RunError {
    RunError::Interrupted(format!(
        "interrupted; every role stopped and the record was closed; partial outputs in {}",
        ctx.run_dir.display()
    ))
}

/// How long roles asked to stop get before they are killed.
const STOP_GRACE: Duration = Duration::from_secs(10);

/// Runs the roles as processes of `exe`, each with the run's config file, domain and
/// directory; stops the rest as soon as one fails.
pub fn run_processes(ctx: &RoleContext, exe: &Path, config_file: &Path) -> Result<(), RunError> {
    let mut children: Vec<(&str, Child)> = Vec::new();
    for role in roles(&ctx.cfg) {
        let child = Command::new(exe)
            .arg(role)
            .arg("--config")
            .arg(config_file)
            .arg("--domain")
            .arg(&ctx.domain)
            .arg("--run-dir")
            .arg(&ctx.run_dir)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .map_err(|e| {
                RunError::Runtime(format!("cannot start `{} {role}`: {e}", exe.display()))
            });
        match child {
            Ok(c) => children.push((role, c)),
            Err(e) => {
                stop_all(&mut children);
                return Err(e);
            }
        }
    }
    let cancel: &Arc<AtomicBool> = &ctx.cancel;
    let mut failure: Option<RunError> = None;
    let mut asked_to_stop: Option<Instant> = None;
    while !children.is_empty() {
        if crate::signals::interrupted() {
            // A terminal's Ctrl-C reaches the children too; a SIGTERM to the supervisor alone
            // is passed on. Each role stops at its next look-up, the recorder closing its file.
            let asked = *asked_to_stop.get_or_insert_with(|| {
                for (_, c) in &children {
                    crate::signals::terminate(c.id());
                }
                Instant::now()
            });
            failure.get_or_insert_with(|| interrupted(ctx));
            if asked.elapsed() > STOP_GRACE {
                stop_all(&mut children);
            }
        }
        let mut i = 0;
        while i < children.len() {
            let (role, child) = &mut children[i];
            match child.try_wait() {
                Ok(Some(status)) => {
                    let role = *role;
                    children.remove(i);
                    if !status.success() && failure.is_none() && asked_to_stop.is_none() {
                        let code = status.code();
                        failure = Some(if code == Some(2) {
                            RunError::BadInput(format!(
                                "`robovln {role}` exited with status 2 (bad input; its error is above)"
                            ))
                        } else {
                            RunError::Runtime(format!(
                                "`robovln {role}` failed ({status}); the other roles were stopped"
                            ))
                        });
                        stop_all(&mut children);
                    }
                }
                Ok(None) => i += 1,
                Err(e) => {
                    failure.get_or_insert(RunError::Runtime(format!(
                        "cannot watch `robovln {role}`: {e}"
                    )));
                    stop_all(&mut children);
                }
            }
        }
        if cancel.load(Ordering::Relaxed) {
            stop_all(&mut children);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    failure.map_or(Ok(()), Err)
}

fn stop_all(children: &mut Vec<(&str, Child)>) {
    for (_, c) in children.iter_mut() {
        let _ = c.kill();
        let _ = c.wait();
    }
    children.clear();
}

/// The directory of a run: `--out`, else `run.out_dir/run.name`.
pub fn run_dir(cfg: &Config, out: Option<PathBuf>) -> PathBuf {
    out.unwrap_or_else(|| cfg.run.out_dir.join(&cfg.run.name))
}
