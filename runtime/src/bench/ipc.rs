//! The transport alone: one-way and round-trip latency between two threads, each with its own
//! attachment to a domain, for an `Observation` at its full 256² capacity and a 64-byte
//! message. The sender sleeps between messages, so every delivery includes the event wake-up
//! of a waiting peer, as on the control path. The baseline is a `std::sync::mpsc` channel in
//! the same process, which copies the payload.

use std::sync::mpsc;
use std::time::Duration;

use iceoryx2::prelude::ZeroCopySend;
use robovln_config::IpcConfig;

use crate::clock::{Clock, MonotonicClock};
use crate::ipc::{Domain, IpcError, Sender, wait_until};
use crate::latency::{Histogram, Summary};
use crate::msg::Observation;

/// A 64-byte message.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("robovln::bench::Ping/v1")]
pub struct Ping {
    /// When it was sent [ns].
    pub stamp_ns: u64,
    /// Its number.
    pub seq: u64,
    pub pad: [u64; 6],
}

/// One message over one transport.
#[derive(Debug, Clone)]
pub struct IpcRow {
    /// `observation` or `ping`.
    pub message: &'static str,
    /// Its size [bytes].
    pub bytes: usize,
    /// `iceoryx2` or `mpsc`.
    pub transport: &'static str,
    /// Send to receipt.
    pub one_way: Summary,
    /// Send to receipt of the 64-byte echo.
    pub round_trip: Summary,
}

/// Between messages, so the receiver is asleep when each arrives.
const GAP: Duration = Duration::from_micros(500);

/// Every row: both messages over iceoryx2 and over the baseline, `samples` each.
pub fn measure(samples: u64, cfg: &IpcConfig) -> Result<Vec<IpcRow>, IpcError> {
    let domain = format!("robovln-bench/ipc-{}", std::process::id());
    let obs_bytes = std::mem::size_of::<Observation>();
    let ping_bytes = std::mem::size_of::<Ping>();
    let (one, round) = over_iceoryx(
        &format!("{domain}/observation"),
        cfg,
        samples,
        send_observation,
        |o: &Observation| o.stamp_ns,
    )?;
    let mut rows = vec![row("observation", obs_bytes, "iceoryx2", one, round)];
    let (one, round) = over_mpsc(samples, obs_bytes);
    rows.push(row("observation", obs_bytes, "mpsc", one, round));
    let (one, round) = over_iceoryx(
        &format!("{domain}/ping"),
        cfg,
        samples,
        |tx: &Sender<Ping>, seq| {
            tx.send(Ping {
                stamp_ns: MonotonicClock.now_ns(),
                seq,
                pad: [0; 6],
            })
        },
        |p: &Ping| p.stamp_ns,
    )?;
    rows.push(row("ping", ping_bytes, "iceoryx2", one, round));
    let (one, round) = over_mpsc(samples, ping_bytes);
    rows.push(row("ping", ping_bytes, "mpsc", one, round));
    Ok(rows)
}

fn row(
    message: &'static str,
    bytes: usize,
    transport: &'static str,
    one: Histogram,
    round: Histogram,
) -> IpcRow {
    IpcRow {
        message,
        bytes,
        transport,
        one_way: one.summary(),
        round_trip: round.summary(),
    }
}

/// Loans an observation, fills it, stamps it once filled (the fill is the renderer's work, not
/// the transport's) and sends it.
fn send_observation(tx: &Sender<Observation>, seq: u64) -> Result<(), IpcError> {
    let mut sample = tx.publisher.loan_uninit().map_err(|e| tx.fail(e))?;
    // SAFETY: `Observation` is plain integers and floats, valid as all zeros.
    let obs = unsafe {
        let slot = sample.payload_mut();
        slot.as_mut_ptr().write_bytes(0, 1);
        slot.assume_init_mut()
    };
    obs.tick = seq;
    obs.stamp_ns = MonotonicClock.now_ns();
    // SAFETY: every byte was initialised above.
    let sample = unsafe { sample.assume_init() };
    sample.send().map_err(|e| tx.fail(e))?;
    tx.notify()
}

fn over_iceoryx<T: std::fmt::Debug + ZeroCopySend + 'static>(
    domain: &str,
    cfg: &IpcConfig,
    samples: u64,
    send: impl Fn(&Sender<T>, u64) -> Result<(), IpcError> + Sync,
    stamp: fn(&T) -> u64,
) -> Result<(Histogram, Histogram), IpcError> {
    let clock = MonotonicClock;
    let timeout = Duration::from_secs(10);
    std::thread::scope(|s| {
        let echo = s.spawn(|| -> Result<Histogram, IpcError> {
            let d = Domain::join(domain, cfg, "bench-echo")?;
            let back = d.sender::<Ping>("echo")?;
            let rx = d.receiver::<T>("data")?;
            let mut one_way = Histogram::default();
            for _ in 0..samples {
                let got = rx.wait_for(timeout, |_| true)?;
                let now = clock.now_ns();
                let sent = stamp(got.payload());
                drop(got);
                one_way.record(now.saturating_sub(sent));
                back.send(Ping {
                    stamp_ns: sent,
                    seq: 0,
                    pad: [0; 6],
                })?;
            }
            Ok(one_way)
        });
        let d = Domain::join(domain, cfg, "bench-send")?;
        let tx = d.sender::<T>("data")?;
        let rx = d.receiver::<Ping>("echo")?;
        wait_until("the echo thread", timeout, || {
            tx.subscribers() >= 1 && rx.publishers() >= 1
        })?;
        let mut round = Histogram::default();
        for seq in 0..samples {
            std::thread::sleep(GAP);
            send(&tx, seq)?;
            let pong = rx.wait_for(timeout, |_| true)?;
            round.record(clock.now_ns().saturating_sub(pong.payload().stamp_ns));
        }
        let one_way = echo.join().map_err(|_| IpcError::Transfer {
            service: domain.to_owned(),
            message: "the echo thread panicked".into(),
        })??;
        Ok((one_way, round))
    })
}

/// The same exchange over channels, the payload copied into a fresh buffer each time as a
/// copying transport does.
fn over_mpsc(samples: u64, bytes: usize) -> (Histogram, Histogram) {
    let clock = MonotonicClock;
    let (data_tx, data_rx) = mpsc::channel::<(u64, Vec<u8>)>();
    let (echo_tx, echo_rx) = mpsc::channel::<u64>();
    let source = vec![0u8; bytes];
    std::thread::scope(|s| {
        let echo = s.spawn(move || {
            let mut one_way = Histogram::default();
            while let Ok((sent, payload)) = data_rx.recv() {
                one_way.record(clock.now_ns().saturating_sub(sent));
                drop(std::hint::black_box(payload));
                if echo_tx.send(sent).is_err() {
                    break;
                }
            }
            one_way
        });
        let mut round = Histogram::default();
        for _ in 0..samples {
            std::thread::sleep(GAP);
            let stamp = clock.now_ns();
            if data_tx.send((stamp, source.clone())).is_err() {
                break;
            }
            if let Ok(sent) = echo_rx.recv() {
                round.record(clock.now_ns().saturating_sub(sent));
            }
        }
        drop(data_tx);
        (echo.join().unwrap_or_default(), round)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_message_is_timed_both_ways_on_both_transports() {
        let rows = measure(20, &IpcConfig::default()).map_err(|e| e.to_string());
        let rows = rows.unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rows.len(), 4);
        for r in &rows {
            assert_eq!((r.one_way.count, r.round_trip.count), (20, 20), "{r:?}");
            // A round trip includes the one-way delivery it answers.
            assert!(r.round_trip.p50_us >= r.one_way.p50_us, "{r:?}");
            assert!(r.round_trip.max_us >= r.one_way.max_us, "{r:?}");
        }
        assert!(
            rows[0].bytes > 256 * 256 * 7,
            "an observation holds 256² RGB-D"
        );
        assert_eq!(rows[2].bytes, 64);
    }
}
