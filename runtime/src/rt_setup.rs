//! The real-time start-up of a loop thread, before its first tick: lock memory, touch the
//! stack and heap it will use, raise it to `SCHED_FIFO`, pin it, and shorten its timer slack.
//! Each step is logged; one the system does not permit (no `CAP_SYS_NICE`, a small
//! `RLIMIT_MEMLOCK`) is a warning, and fatal only with `timing.require_realtime = true`, so the
//! same binary runs on a developer's laptop and on the robot.

use robovln_config::TimingConfig;
use serde::Serialize;

/// Stack touched before the first tick; the loop itself needs far less [bytes].
const STACK_PREFAULT: usize = 256 * 1024;

/// One start-up step and how it went.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SetupStep {
    /// `mlockall`, `prefault`, `sched_fifo`, `cpu_affinity` or `timer_slack`.
    pub step: &'static str,
    /// Done as asked.
    pub ok: bool,
    /// What was done, or why not.
    pub detail: String,
}

/// Why start-up failed with `timing.require_realtime = true`.
#[derive(Debug, thiserror::Error)]
#[error(
    "real-time set-up: {step}: {detail} (timing.require_realtime = true; set it to false to \
     run without)"
)]
pub struct RealtimeRequired {
    /// The step that failed.
    pub step: &'static str,
    /// Why.
    pub detail: String,
}

/// Runs every step the config asks for on the calling thread.
pub fn apply(t: &TimingConfig) -> Result<Vec<SetupStep>, RealtimeRequired> {
    let mut steps = Vec::new();
    if t.mlockall {
        steps.push(outcome(
            "mlockall",
            lock_memory(),
            "current and future pages locked",
        ));
    }
    if t.prefault_kib > 0 {
        prefault(t.prefault_kib as usize * 1024);
        steps.push(SetupStep {
            step: "prefault",
            ok: true,
            detail: format!(
                "{} KiB of heap and {} KiB of stack touched",
                t.prefault_kib,
                STACK_PREFAULT / 1024
            ),
        });
    }
    if t.sched_priority > 0 {
        steps.push(outcome(
            "sched_fifo",
            fifo(t.sched_priority),
            &format!("SCHED_FIFO priority {}", t.sched_priority),
        ));
    }
    if !t.cpu_affinity.is_empty() {
        steps.push(outcome(
            "cpu_affinity",
            pin(&t.cpu_affinity),
            &format!("pinned to CPUs {:?}", t.cpu_affinity),
        ));
    }
    if t.timer_slack_ns > 0 {
        steps.push(outcome(
            "timer_slack",
            timer_slack(t.timer_slack_ns),
            &format!("timer slack {} ns", t.timer_slack_ns),
        ));
    }
    for s in &steps {
        if s.ok {
            tracing::info!("real-time set-up: {}: {}", s.step, s.detail);
        } else if t.require_realtime {
            return Err(RealtimeRequired {
                step: s.step,
                detail: s.detail.clone(),
            });
        } else {
            tracing::warn!(
                "real-time set-up: {}: {}; running without it (timing.require_realtime = true \
                 makes this fatal)",
                s.step,
                s.detail
            );
        }
    }
    Ok(steps)
}

fn outcome(step: &'static str, r: Result<(), String>, done: &str) -> SetupStep {
    match r {
        Ok(()) => SetupStep {
            step,
            ok: true,
            detail: done.to_owned(),
        },
        Err(why) => SetupStep {
            step,
            ok: false,
            detail: why,
        },
    }
}

fn errno(call: &str) -> String {
    let e = std::io::Error::last_os_error();
    let hint = match e.raw_os_error() {
        Some(libc::EPERM) => " (needs CAP_SYS_NICE, CAP_IPC_LOCK or an rtprio/memlock limit)",
        Some(libc::ENOMEM) => " (RLIMIT_MEMLOCK is smaller than the process; raise `ulimit -l`)",
        _ => "",
    };
    format!("{call} failed: {e}{hint}")
}

fn lock_memory() -> Result<(), String> {
    // SAFETY: mlockall takes flags only and touches no memory of ours.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        Ok(())
    } else {
        Err(errno("mlockall"))
    }
}

/// Touches the heap the loop may grow into and a stretch of stack, so that their first use
/// inside a tick takes no page fault. glibc is told to keep freed memory mapped, or the heap
/// touched here would go back to the kernel.
fn prefault(heap_bytes: usize) {
    #[cfg(target_env = "gnu")]
    // SAFETY: mallopt only changes allocator tuning; both parameters exist in glibc.
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_MMAP_MAX, 0);
    }
    let mut heap = vec![0u8; heap_bytes];
    for b in heap.iter_mut().step_by(4096) {
        // Volatile, so the writes are not optimised away with the buffer.
        // SAFETY: `b` is a valid, aligned byte of `heap`.
        unsafe { std::ptr::write_volatile(b, 1) };
    }
    drop(std::hint::black_box(heap));
    let mut stack = [0u8; STACK_PREFAULT];
    for b in stack.iter_mut().step_by(4096) {
        // SAFETY: as above, a byte of `stack`.
        unsafe { std::ptr::write_volatile(b, 1) };
    }
    std::hint::black_box(&stack);
}

fn fifo(priority: u32) -> Result<(), String> {
    let param = libc::sched_param {
        sched_priority: priority as libc::c_int,
    };
    // SAFETY: `param` is valid for the call; pid 0 is the calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(errno("sched_setscheduler(SCHED_FIFO)"))
    }
}

fn pin(cpus: &[u32]) -> Result<(), String> {
    // SAFETY: an all-zero cpu_set_t is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus {
        // SAFETY: validation bounds `c` below 1024, the set's capacity.
        unsafe { libc::CPU_SET(c as usize, &mut set) };
    }
    // SAFETY: `set` is valid for the call; pid 0 is the calling thread.
    let rc = unsafe { libc::sched_setaffinity(0, std::mem::size_of_val(&set), &set) };
    if rc == 0 {
        Ok(())
    } else {
        Err(errno("sched_setaffinity"))
    }
}

fn timer_slack(ns: u64) -> Result<(), String> {
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument and affects the calling thread.
    let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) };
    if rc == 0 {
        Ok(())
    } else {
        Err(errno("prctl(PR_SET_TIMERSLACK)"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_asked_step_is_reported_and_a_refusal_is_not_fatal_by_default() {
        let t = TimingConfig {
            mlockall: false,
            prefault_kib: 64,
            sched_priority: 0,
            cpu_affinity: vec![0],
            timer_slack_ns: 1,
            ..TimingConfig::default()
        };
        let steps = apply(&t).unwrap_or_default();
        let names: Vec<_> = steps.iter().map(|s| s.step).collect();
        assert_eq!(names, ["prefault", "cpu_affinity", "timer_slack"]);
        // Pinning to CPU 0 and a 1 ns slack are allowed to any process.
        assert!(steps.iter().all(|s| s.ok), "{steps:?}");
    }

    #[test]
    fn an_impossible_step_fails_only_when_realtime_is_required() {
        // No CPU 1023 exists on a test machine, so pinning to it is refused everywhere.
        let t = TimingConfig {
            mlockall: false,
            prefault_kib: 0,
            sched_priority: 0,
            cpu_affinity: vec![1023],
            timer_slack_ns: 0,
            ..TimingConfig::default()
        };
        let steps = apply(&t).unwrap_or_default();
        assert_eq!(steps.len(), 1);
        assert!(!steps[0].ok);
        assert!(
            steps[0].detail.contains("sched_setaffinity"),
            "{:?}",
            steps[0]
        );
        let strict = TimingConfig {
            require_realtime: true,
            ..t
        };
        let err = apply(&strict)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            err.contains("cpu_affinity") && err.contains("require_realtime"),
            "{err}"
        );
    }
}
