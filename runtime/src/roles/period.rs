//! The reasoner's period when the config leaves it to the weights (`agent.reasoner_period` =
//! 0, the default): a high level drives best at the pace of the frames it was trained on, and
//! its file records that pace, so a run should not need telling it.

use std::path::Path;

use robovln_config::{AgentKind, Config};
use robovln_policy::rt::weights::TensorFile;

use super::{HIGH_LEVEL_FILE, RoleError};

/// Sets `agent.reasoner_period` to the period `agent.weights_dir`'s high level was trained at
/// when the config leaves it at 0, and checks the config again under it (the sub-goal's
/// staleness must cover the period). A period the config names is kept; the reasoner warns
/// where it is not the trained one. Every role of a run resolves it alike, so the sim's
/// lockstep, the controller's held sub-goal and the reasoner's answers keep one pace.
pub fn follow_trained(cfg: &mut Config) -> Result<(), RoleError> {
    let dir = cfg.agent.weights_dir.clone();
    follow_weights_in(cfg, &dir)
}

/// As [`follow_trained`], from the high level in `dir`: `robovln train --init`'s weights
/// set the period a fine-tuning run trains at.
pub fn follow_weights_in(cfg: &mut Config, dir: &Path) -> Result<(), RoleError> {
    if cfg.agent.reasoner_period != 0 {
        return Ok(());
    }
    let kind = cfg.agent.kind;
    if matches!(kind, AgentKind::Expert | AgentKind::Random) {
        cfg.agent.reasoner_period = 1;
        return Ok(());
    }
    let file = dir.join(HIGH_LEVEL_FILE);
    let trained = TensorFile::read(&file)
        .and_then(|t| t.trained_period())
        .map_err(|e| {
            RoleError::BadInput(format!(
                "{e}; agent.reasoner_period = 0 runs at the period these weights were trained \
                 at (train them with `robovln train --agent {}`, or set agent.reasoner_period)",
                kind.name()
            ))
        })?;
    cfg.agent.reasoner_period = trained.max(1);
    cfg.validate().map_err(|e| {
        RoleError::BadInput(format!(
            "{}: trained answering one tick in {trained}, which agent.reasoner_period = 0 \
             follows: {} = {} {}",
            file.display(),
            e.key,
            e.value,
            e.reason
        ))
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn weights_recording(dir: &std::path::Path, period: Option<u32>) {
        let mut file = TensorFile::default();
        file.insert("w", &[1], vec![0.5]);
        if let Some(p) = period {
            file.metadata.insert(
                robovln_policy::rt::weights::REASONER_PERIOD_KEY.into(),
                p.to_string(),
            );
        }
        file.write(&dir.join(HIGH_LEVEL_FILE)).unwrap();
    }

    fn config(dir: &std::path::Path, kind: AgentKind, period: u32) -> Config {
        let mut cfg = Config::default();
        cfg.agent.kind = kind;
        cfg.agent.weights_dir = dir.to_owned();
        cfg.agent.reasoner_period = period;
        cfg
    }

    #[test]
    fn zero_takes_the_recorded_period_and_a_named_one_is_kept() {
        let dir = tempfile::tempdir().unwrap();
        weights_recording(dir.path(), Some(3));
        let mut cfg = config(dir.path(), AgentKind::Hcm, 0);
        follow_trained(&mut cfg).unwrap();
        assert_eq!(cfg.agent.reasoner_period, 3);
        let mut named = config(dir.path(), AgentKind::Hcm, 2);
        follow_trained(&mut named).unwrap();
        assert_eq!(named.agent.reasoner_period, 2);
    }

    #[test]
    fn weights_that_record_none_and_agents_without_weights_answer_every_tick() {
        let dir = tempfile::tempdir().unwrap();
        weights_recording(dir.path(), None);
        let mut cfg = config(dir.path(), AgentKind::Seq2seq, 0);
        follow_trained(&mut cfg).unwrap();
        assert_eq!(cfg.agent.reasoner_period, 1);
        let none = dir.path().join("none");
        for kind in [AgentKind::Expert, AgentKind::Random] {
            let mut cfg = config(&none, kind, 0);
            follow_trained(&mut cfg).unwrap();
            assert_eq!(cfg.agent.reasoner_period, 1, "{kind:?}");
        }
    }

    #[test]
    fn missing_weights_and_a_period_the_timing_cannot_hold_name_the_file_and_key() {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = config(&dir.path().join("none"), AgentKind::Hcm, 0);
        let err = follow_trained(&mut cfg).unwrap_err().to_string();
        assert!(
            err.contains(HIGH_LEVEL_FILE)
                && err.contains("agent.reasoner_period")
                && err.contains("robovln train --agent hcm"),
            "{err}"
        );
        // 40 ticks at 30 Hz outlast the default 500 ms a sub-goal stays fresh.
        weights_recording(dir.path(), Some(40));
        let mut cfg = config(dir.path(), AgentKind::Hcm, 0);
        let err = follow_trained(&mut cfg).unwrap_err().to_string();
        assert!(
            err.contains(HIGH_LEVEL_FILE)
                && err.contains("one tick in 40")
                && err.contains("timing.subgoal_stale_ms"),
            "{err}"
        );
    }
}
