//! Compute per command period of the arm state machine, running: one period's feedback in
//! (16 frames: status, three joint pairs, six high- and six low-speed motor frames, about what
//! the arm sends in 5 ms), a command, and the poll that produces the three target frames.
//!
//! `cargo bench -p piper-can --bench arm_period`. Groups:
//! * `arm/period`: `on_frame` × 16 + `command` + `poll` (emitting the targets).
//! * `arm/decode_frame`: one `codec::decode` of a joint-feedback frame.
//! * `arm/encode_targets`: the three joint-target frames.

#[path = "../tests/support/mod.rs"]
mod support;

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use piper_can::arm::{Arm, ArmSettings, Phase};
use piper_can::codec;
use shared_types::config::Config;
use support::FakeArm;

fn running_arm() -> (Arm, FakeArm) {
    let settings = ArmSettings::from_config(&Config::default()).expect("defaults");
    let mut arm = Arm::new(settings).expect("settings");
    let mut fw = FakeArm::new([0, 60_000, -60_000, 0, 0, 0]);
    arm.start(0.0);
    for ms in 1..200u32 {
        let now = f64::from(ms) * 1e-3;
        fw.step(1e-3);
        for f in fw.feedback() {
            arm.on_frame(now, &f);
        }
        for f in arm.poll(now).as_slice() {
            fw.on_frame(f);
        }
    }
    assert_eq!(arm.phase(), Phase::Running);
    (arm, fw)
}

fn bench(c: &mut Criterion) {
    let (mut arm, fw) = running_arm();
    let feedback = fw.feedback();
    let period = arm.settings().period_s();
    let mut now = 1.0;
    let mut g = c.benchmark_group("arm");
    g.bench_function("period", |b| {
        b.iter(|| {
            now += period;
            for f in &feedback {
                arm.on_frame(now, f);
            }
            arm.command(black_box([0.01, 1.05, -1.05, 0.0, 0.0, 0.0]))
                .expect("valid");
            let out = arm.poll(now);
            assert_eq!(out.as_slice().len(), 3);
            black_box(out)
        })
    });
    assert_eq!(arm.phase(), Phase::Running);
    let frame = feedback[1];
    g.bench_function("decode_frame", |b| {
        b.iter(|| black_box(codec::decode(black_box(&frame))))
    });
    g.bench_function("encode_targets", |b| {
        b.iter(|| codec::joint_targets(black_box([1, 2, 3, 4, 5, 6])).map(|m| codec::encode(&m)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
