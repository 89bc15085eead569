//! One simulation step (Rapier physics + onboard control) and its parts.
//!
//! `cargo bench -p sim-svc --bench step`. Before the criterion groups, a plain loop of 20 000
//! steps prints the step-time distribution (min / p50 / p99 / p99.9 / max) for a standing and
//! a driving robot, since criterion reports means and medians only.
//!
//! Groups:
//! * `step/standing`, `step/driving`: the whole [`Simulator::step`].
//! * `parts/sense`: reading the bodies into the measurement.
//! * `parts/control`: the onboard controllers alone (one step, LQR refresh every 20th).
//!
//! Physics is the whole step minus the two parts.

use std::hint::black_box;
use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use shared_types::config::Config;
use sim_svc::arm::JointRef;
use sim_svc::onboard::Onboard;
use sim_svc::sensors::Measurement;
use sim_svc::Simulator;
use tita_model::BUILTIN_URDF;

fn standing() -> Simulator {
    let mut sim = Simulator::new(&Config::default(), BUILTIN_URDF).expect("builds");
    for _ in 0..200 {
        sim.step();
    }
    sim
}

/// A robot driving at 0.5 m/s while turning, with J1 moving: wheels and arm spin, so Rapier
/// takes its fast-joint paths too.
fn drive_step(sim: &mut Simulator, k: u64) {
    let mut c = sim.hold_command();
    c.forward_speed_mps = 0.5;
    c.yaw_rate_radps = 0.5;
    let t = k as f64 * 1e-3;
    c.arm_q_rad[0] = 0.8 * (t * 2.0).sin();
    c.arm_qd_radps[0] = 1.6 * (t * 2.0).cos();
    sim.apply_command(&c).expect("valid");
    sim.step();
}

fn driving() -> Simulator {
    let mut sim = standing();
    for k in 0..2000 {
        drive_step(&mut sim, k);
    }
    sim
}

fn percentiles(label: &str, mut ns: Vec<u64>) {
    ns.sort_unstable();
    let at = |q: f64| ns[((ns.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    println!(
        "{label}: n {} min {:.1} p50 {:.1} p99 {:.1} p99.9 {:.1} max {:.1} us",
        ns.len(),
        at(0.0),
        at(0.5),
        at(0.99),
        at(0.999),
        at(1.0)
    );
}

fn distribution() {
    let n = 20_000;
    let mut sim = standing();
    let mut ns = Vec::with_capacity(n);
    for _ in 0..n {
        let t0 = Instant::now();
        sim.step();
        ns.push(t0.elapsed().as_nanos() as u64);
    }
    percentiles("step distribution, standing", ns);

    let mut sim = driving();
    let mut ns = Vec::with_capacity(n);
    for k in 0..n as u64 {
        let t0 = Instant::now();
        drive_step(&mut sim, 2000 + k);
        ns.push(t0.elapsed().as_nanos() as u64);
    }
    percentiles("step distribution, driving", ns);
}

fn bench(c: &mut Criterion) {
    distribution();

    let mut g = c.benchmark_group("step");
    let mut sim = standing();
    g.bench_function("standing", |b| b.iter(|| sim.step()));
    let mut sim = driving();
    let mut k = 2000;
    g.bench_function("driving", |b| {
        b.iter(|| {
            k += 1;
            drive_step(&mut sim, k)
        })
    });
    g.finish();

    let mut g = c.benchmark_group("parts");
    let sim = driving();
    let mut meas = Measurement::new(sim.model());
    g.bench_function("sense", |b| b.iter(|| meas.read(black_box(sim.world()))));
    let cfg = Config::default();
    let mut onboard = Onboard::new(&cfg, sim.model(), sim.measurement()).expect("controllers");
    let arm = sim.arm_home_rad().map(|q| JointRef {
        q_rad: q,
        ..JointRef::default()
    });
    let base = *sim.base_reference();
    g.bench_function("control", |b| {
        b.iter(|| black_box(onboard.step(sim.model(), black_box(sim.measurement()), &base, &arm)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
