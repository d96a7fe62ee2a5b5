//! A closed-loop tick of scenario 1 (RK4 + CHADC + turbulence + drag + failure) allocates
//! nothing, nor does one flown by the attitude sliding-mode law.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;

use chadc_sitl::config::Scenario;
use chadc_sitl::sim::{Drive, Sim};

/// Counts the allocations and reallocations of each thread, in that thread. A process-wide
/// count (tests/common's `Counting`) also sees the test harness's main thread, which allocates
/// when it first blocks waiting for the test: on a loaded machine that can fall inside the
/// measured window (4 allocations in about one run in six, measured on this branch's base).
struct PerThread;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

/// Allocations made by this thread so far.
fn allocations() -> u64 {
    ALLOCS.with(Cell::get)
}

fn count() {
    // `try_with`: a thread being torn down has no thread-locals left; its allocations are not
    // the ones measured.
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

unsafe impl GlobalAlloc for PerThread {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: PerThread = PerThread;

#[test]
fn the_counter_sees_this_thread_s_allocations() {
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 64]);
    assert_eq!(allocations() - before, 1);
    drop(v);
}

#[test]
fn scenario1_ticks_do_not_allocate() {
    let s =
        Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1.toml"))
            .unwrap();
    let mut sim = Sim::new(&s).unwrap();
    let reference = sim.snapshot().reference;
    // Cross the failure at 50 s and a gust: run 60 s of ticks.
    let before = allocations();
    let mut acc = 0.0;
    for _ in 0..60_000 {
        acc += sim.tick(Drive::Closed(&reference)).state.pos_m.z;
    }
    let after = allocations();
    assert!(acc.is_finite());
    assert_eq!(
        after - before,
        0,
        "{} allocations in 60 000 ticks",
        after - before
    );
}

/// The attitude sliding-mode law allocates nothing either: as the position law of scenario 1
/// (`att-smc`), and flying attitude and rate targets directly (`Drive::Attitude`).
#[test]
fn att_smc_and_attitude_target_ticks_do_not_allocate() {
    use chadc_sitl::control::{AttitudeTarget, ControllerKind};
    use nalgebra::Vector3;
    let mut s =
        Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1.toml"))
            .unwrap();
    s.controller.kind = ControllerKind::AttSmc;
    let mut sim = Sim::new(&s).unwrap();
    let reference = sim.snapshot().reference;
    let hover = sim.params().hover_thrust_n();
    let level = AttitudeTarget::euler(0.0, 0.0, 0.0, hover);
    let rates = AttitudeTarget::body_rates(Vector3::new(0.1, 0.0, 0.2), hover);
    let before = allocations();
    let mut acc = 0.0;
    for k in 0..60_000 {
        let drive = match (k / 1000) % 6 {
            4 => Drive::Attitude(&level),
            5 => Drive::Attitude(&rates),
            _ => Drive::Closed(&reference),
        };
        acc += sim.tick(drive).state.pos_m.z;
    }
    let after = allocations();
    assert!(acc.is_finite());
    assert_eq!(
        after - before,
        0,
        "{} allocations in 60 000 ticks",
        after - before
    );
}
