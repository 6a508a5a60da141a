//! After construction, the control path allocates nothing: 10,000 steps of the low-level
//! policy (f32 and half precision), the feedback controller and the safety stage, under a
//! counting global allocator.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::Point2;
use robovln_config::Config;
use robovln_policy::rt::controller::{ControllerSpec, FeedbackController, ReferencePath};
use robovln_policy::rt::low_level::LowLevelPolicy;
use robovln_policy::rt::safety::{Safety, SafetyLimits};

struct Counting;

thread_local! {
    // Per thread: the test harness's own thread may allocate while the test runs (it did on a
    // loaded machine), and only the control path's thread is under test. Const-initialised,
    // so reading it from the allocator never allocates.
    static ARMED: Cell<bool> = const { Cell::new(false) };
}
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

fn armed() -> bool {
    ARMED.try_with(Cell::get).unwrap_or(false)
}

fn arm(on: bool) {
    ARMED.with(|a| a.set(on));
}

// SAFETY: forwards every call to the system allocator unchanged; it only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if armed() {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's layout contract is passed on as it is.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if armed() {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: as for `alloc` and `dealloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn ten_thousand_control_steps_allocate_nothing() {
    let cfg = Config::default();
    let policy = LowLevelPolicy::from_tensors(&common::policy_file(24, 12, 8, 32, 2)).unwrap();
    let mut state = policy.zero_state();
    let half = policy.to_half_precision();
    let mut half_state = half.zero_state();
    let waypoints: Vec<Point2<f64>> = (0..40)
        .map(|i| Point2::new(f64::from(i) * 0.3, (f64::from(i) * 0.4).sin()))
        .collect();
    let mut controller = FeedbackController::new(
        ControllerSpec::from_config(&cfg),
        ReferencePath::new(&waypoints).unwrap(),
    );
    let mut safety = Safety::new(SafetyLimits::from_config(&cfg));
    let (rgb, depth) = (common::values(24, 7, 1.0), common::values(12, 8, 1.0));
    let (mut pos, mut yaw, mut prev) = (Point2::new(0.0, 0.0), 0.0f64, [0.0f32; 2]);
    let dt = 1.0 / cfg.timing.rate_hz;
    // The counter works: an allocation on this thread while it is armed is seen.
    arm(true);
    drop(std::hint::black_box(Vec::<u8>::with_capacity(64)));
    arm(false);
    assert_eq!(ALLOCATIONS.swap(0, Ordering::SeqCst), 1);
    // Touch every lazily initialised path once before counting.
    let _ = policy.step(&mut state, &rgb, &depth, 0, prev).unwrap();
    let _ = half.step(&mut half_state, &rgb, &depth, 0, prev).unwrap();

    arm(true);
    let mut checksum = 0.0f64;
    for t in 0..10_000usize {
        let out = policy.step(&mut state, &rgb, &depth, t % 5, prev).unwrap();
        let out_half = half
            .step(&mut half_state, &rgb, &depth, t % 5, prev)
            .unwrap();
        checksum += f64::from(out_half.linear);
        let expert = controller.step(&pos, yaw);
        if expert.done {
            controller.restart(&waypoints).unwrap();
            pos = Point2::new(0.0, 0.0);
        }
        let cmd = safety.filter(
            f64::from(out.linear) * 0.5 + expert.linear * 0.5,
            expert.angular,
            t % 997 != 0,
        );
        pos += nalgebra::Vector2::new(yaw.cos(), yaw.sin()) * cmd.linear * dt;
        yaw += cmd.angular * dt;
        prev = [cmd.linear as f32, cmd.angular as f32];
        checksum += cmd.linear + f64::from(out.stop_prob);
    }
    arm(false);

    assert!(checksum.is_finite() && checksum != 0.0);
    assert!(safety.interventions().stale >= 10);
    assert_eq!(
        ALLOCATIONS.load(Ordering::SeqCst),
        0,
        "the control path allocated"
    );
}
