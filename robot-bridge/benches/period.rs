//! Compute of one bridge period while running (commands flowing, arm enabled): a command
//! offered, `advance` (CAN frames in, arm state machine, base command, target frames out every
//! fifth period, state assembly with the legs' and the arm's URDF kinematics) and `fill_state`,
//! over the in-memory bus with the emulated firmware answering between periods (not timed).
//!
//! `cargo bench --workspace --bench period`. Groups:
//! * `bridge/period`: offer + advance + fill_state (timed per period with `Instant`, which adds
//!   some 20-40 ns).
//! * `bridge/assemble`: the state assembly alone.

#[path = "../tests/support/mod.rs"]
mod support;

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use robot_side::RobotSide;
use shared_types::config::Config;
use shared_types::msg::RobotState;
use support::{command, Rig};

fn bench(c: &mut Criterion) {
    let mut rig = Rig::new(&Config::default());
    rig.start();
    let h = rig.bridge.state().torso_position_m[2] - 0.0925;
    let mut k = 0u64;
    let mut state = RobotState::default();
    let mut g = c.benchmark_group("bridge");
    g.bench_function("period", |b| {
        b.iter_custom(|iters| {
            let mut timed = Duration::ZERO;
            for _ in 0..iters {
                // The world between two periods: not timed. The recorded frames are dropped so
                // that memory stays flat over millions of iterations.
                rig.tick_world();
                rig.to_arm.clear();
                rig.bridge.base_mut().commands.clear();
                k += 1;
                let cmd = command(k, 0.0, 0.1, h);
                let t0 = Instant::now();
                rig.bridge.offer(&cmd).expect("accepted");
                rig.bridge.advance().expect("advance");
                rig.bridge.fill_state(black_box(&mut state));
                timed += t0.elapsed();
            }
            timed
        })
    });
    let assembler = robot_bridge::assembly::Assembler::new(
        tita_model::RobotModel::builtin().expect("model"),
        tita_model::Legs::from_urdf_str(tita_model::BUILTIN_URDF).expect("legs"),
        robot_bridge::assembly::AgeLimits {
            arm_s: 0.1,
            base_s: 0.1,
        },
    );
    let feeds = rig.bridge.last_feeds();
    g.bench_function("assemble", |b| {
        b.iter(|| assembler.assemble(black_box(&feeds), black_box(&mut state)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
