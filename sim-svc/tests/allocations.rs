//! Per-step heap allocations, counted by a global allocator (per thread, so parallel tests in
//! this binary do not disturb each other).
//!
//! The simulator's own per-step work (sensing, onboard control, commands, state output) must not
//! allocate; what Rapier allocates inside its step is measured and reported.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use shared_types::config::Config;
use shared_types::msg::RobotState;
use sim_svc::arm::JointRef;
use sim_svc::onboard::Onboard;
use sim_svc::sensors::Measurement;
use sim_svc::Simulator;
use tita_model::BUILTIN_URDF;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static COUNTING: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

fn drive_step(sim: &mut Simulator, k: u64) {
    let mut c = sim.hold_command();
    c.forward_speed_mps = 0.5;
    c.yaw_rate_radps = 0.5;
    c.arm_q_rad[0] = 0.8 * (k as f64 * 2e-3).sin();
    sim.apply_command(&c).expect("valid");
    sim.step();
}

#[test]
fn own_per_step_work_does_not_allocate_and_rapier_allocations_are_reported() {
    let cfg = Config::default();
    let mut sim = Simulator::new(&cfg, BUILTIN_URDF).expect("builds");
    let n = 1000u64;

    let before = allocations();
    for _ in 0..n {
        sim.step();
    }
    let standing = allocations() - before;

    for k in 0..2000 {
        drive_step(&mut sim, k);
    }
    let before = allocations();
    for k in 0..n {
        drive_step(&mut sim, 2000 + k);
    }
    let driving = allocations() - before;

    // Our parts alone, on the driving robot: sensing, control, commands, state output.
    let mut meas = Measurement::new(sim.model());
    let mut onboard = Onboard::new(&cfg, sim.model(), sim.measurement()).expect("controllers");
    let arm = sim.arm_home_rad().map(|q| JointRef {
        q_rad: q,
        ..JointRef::default()
    });
    let base = *sim.base_reference();
    let mut out = RobotState::default();
    let before = allocations();
    for _ in 0..n {
        meas.read(sim.world());
        let _ = onboard.step(sim.model(), &meas, &base, &arm);
        let c = sim.hold_command();
        let _ = sim.apply_command(&c);
        sim.fill_state(&mut out);
        let _ = sim.state();
    }
    let own = allocations() - before;
    println!(
        "allocations per step: whole step standing {:.2}, driving {:.2} (Rapier's); own work \
         {own} in {n} steps",
        standing as f64 / n as f64,
        driving as f64 / n as f64
    );
    assert_eq!(
        own, 0,
        "sensing, control, commands and state output must not allocate"
    );
    assert!(out.time_s > 3.0);
}
