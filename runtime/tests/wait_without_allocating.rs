//! A wait that runs out allocates nothing. The lockstep control loop waits for its answers in
//! slices, and on a loaded machine a slice runs out before the answer comes: an error built
//! for each such slice allocated on the control path.

use std::time::Duration;

use robovln_config::Config;
use robovln_runtime::alloc_count::{CountingAllocator, thread_allocations};
use robovln_runtime::bench::ipc::Ping;
use robovln_runtime::ipc::Domain;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

const PING: Ping = Ping {
    stamp_ns: 0,
    seq: 0,
    pad: [0; 6],
};

#[test]
fn a_wait_that_runs_out_allocates_nothing_and_one_that_fails_names_the_service() {
    let cfg = Config::default();
    let domain = format!("robovln-test/wait-{}", std::process::id());
    let d = Domain::join(&domain, &cfg.ipc, "wait-test").unwrap();
    let _tx = d.sender::<Ping>("queue").unwrap();
    let rx = d.receiver::<Ping>("queue").unwrap();
    let _writer = d.latest_writer::<Ping>("slot", PING).unwrap();
    let reader = d
        .latest_reader::<Ping>("slot", Duration::from_secs(5))
        .unwrap();
    let slice = Duration::from_millis(5);
    // Nothing is ever sent, and the slot never holds seq 1.
    let before = thread_allocations();
    for _ in 0..4 {
        assert!(rx.wait_within(slice, |_| true).unwrap().is_none());
        assert!(reader.wait_within(slice, |p| p.seq == 1).unwrap().is_none());
    }
    assert_eq!(
        thread_allocations(),
        before,
        "slices that ran out allocated"
    );
    // Giving up is another matter: the error, which allocates (so the count above is live),
    // names what it waited on.
    let before = thread_allocations();
    let err = rx.wait_for(slice, |_| true).unwrap_err();
    assert!(thread_allocations() > before, "the allocator counts");
    let err = err.to_string();
    assert!(err.contains("queue") && err.contains("no answer"), "{err}");
    let err = reader
        .wait_for(slice, |p| p.seq == 1)
        .unwrap_err()
        .to_string();
    assert!(err.contains("slot"), "{err}");
    // What the slot holds answers at once.
    assert_eq!(
        reader
            .wait_within(slice, |p| p.seq == 0)
            .unwrap()
            .unwrap()
            .seq,
        0
    );
}
