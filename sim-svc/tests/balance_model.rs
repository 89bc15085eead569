//! The balance LQR's linear model and the closed-loop poles it expects, against the simulated
//! robot (standing, every other onboard loop running): the open-loop model identified by least
//! squares from a response to a wheel-torque excitation, and the closed-loop poles identified
//! from the free response to a small push. Figures: docs/physics.md.

use faer::Mat;
use shared_types::config::Config;
use sim_svc::identify::{self, continuous_pole};
use sim_svc::lqr;
use sim_svc::Simulator;
use tita_model::BUILTIN_URDF;

const AMP: f64 = 3.0;
const HOLD: u64 = 20;

/// A standing, balanced robot after `settle_steps`.
fn standing(settle_steps: u64) -> (Simulator, shared_types::msg::WholeBodyCommand) {
    let cfg = Config::default();
    let mut sim = Simulator::new(&cfg, BUILTIN_URDF).expect("builds");
    let hold = sim.hold_command();
    for k in 0..settle_steps {
        step(&mut sim, &hold, k);
    }
    (sim, hold)
}

fn step(sim: &mut Simulator, hold: &shared_types::msg::WholeBodyCommand, k: u64) {
    let mut cmd = *hold;
    cmd.header.seq = k + 1;
    let _ = sim.apply_command(&cmd);
    sim.step();
}

/// The balance state the onboard control read this step: speed, lean, lean rate.
fn balance_state(sim: &Simulator) -> Vec<f64> {
    let b = &sim.diagnostics().balance;
    vec![b.speed_mps, b.lean_m, b.lean_rate_mps]
}

/// The model's discrete `(Φ, Γ)` at the control period, in the LQR's state order
/// `[∫v, v, s, ṡ]`.
fn model_discrete(sim: &Simulator, dt_s: f64) -> (nalgebra::Matrix4<f64>, nalgebra::Vector4<f64>) {
    let m = sim.onboard().balance().model();
    lqr::discretize(&m.a, &m.b, dt_s)
}

#[test]
fn the_lqr_model_matches_the_simulated_robot() {
    let dt = Config::default().timing.dt_s;
    let (mut sim, hold) = standing(2000);
    // A pseudo-random wheel-torque excitation of ±3 N m held for 20 ms at a time, 6 s.
    let (mut states, mut inputs) = (Vec::new(), Vec::new());
    let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut dither = 0.0;
    let mut previous_torque = 0.0;
    for k in 0..6000u64 {
        if k % HOLD == 0 {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            dither = if seed & 1 == 0 { AMP } else { -AMP };
        }
        sim.excite_wheels(dither);
        step(&mut sim, &hold, 2000 + k);
        let t = sim.torques();
        // The state this step's torque answered, that torque and the previous step's.
        let torque = t.leg_nm[3] + t.leg_nm[7];
        states.push(balance_state(&sim));
        inputs.push(vec![torque, previous_torque]);
        previous_torque = torque;
    }
    // states[k] was read before inputs[k] acted: x[k+1] = Φ x[k] + Γ₀ T[k] + Γ₁ T[k-1] + c.
    // Γ₀ is the model's B (the torque's effect within its step); Γ₁ is what the model lacks:
    // the other onboard loops (hips, knees) answering the wheels' reaction on the legs one step
    // later, where the model has the torso held level at once. Without Γ₁ the fit explains
    // 99.95 % of the speed's steps and puts B 4.5-5.3 % low; with it, 99.994 %.
    let fit = identify::fit(&states, &inputs).expect("identified");
    let (phi, gamma) = model_discrete(&sim, dt);
    // The model's rows for [v, s, ṡ] (indices 1..4 of its state).
    let model_phi = Mat::from_fn(3, 3, |i, j| phi[(i + 1, j + 1)]);
    let model_gamma = Mat::from_fn(3, 1, |i, _| gamma[i + 1]);
    let names = ["v", "s", "ṡ"];
    for i in 0..3 {
        for j in 0..3 {
            let (id, mo) = (
                fit.phi[(i, j)] - f64::from(i == j),
                model_phi[(i, j)] - f64::from(i == j),
            );
            println!(
                "(Φ - I)[{}, {}]: identified {id:+.6e}, model {mo:+.6e}",
                names[i], names[j]
            );
        }
        println!(
            "Γ[{}]: identified {:+.6e} (the loops one step later {:+.6e}), model {:+.6e}",
            names[i],
            fit.gamma[(i, 0)],
            fit.gamma[(i, 1)],
            model_gamma[(i, 0)]
        );
    }
    println!("residual rms {:?}", fit.residual_rms);
    let rel = |i: usize, j: usize| {
        let (id, mo) = (
            fit.phi[(i, j)] - f64::from(i == j),
            model_phi[(i, j)] - f64::from(i == j),
        );
        id / mo - 1.0
    };
    // A: the lean's pull on the speed and on itself, and the lean's rate (measured -1.8 %,
    // -1.8 %, -0.32 %): within 5 %, regression bound 3.5 %.
    for (i, j) in [(0, 1), (2, 1), (1, 2)] {
        assert!(
            rel(i, j).abs() < 0.035,
            "(Φ - I)[{}, {}]: {:+.2} %",
            names[i],
            names[j],
            rel(i, j) * 100.0
        );
    }
    // B: the torque's effect on the speed and on the lean's rate (measured -1.2 %, -1.4 %):
    // within 5 %, regression bound 3.5 %.
    for i in [0, 2] {
        let r = fit.gamma[(i, 0)] / model_gamma[(i, 0)] - 1.0;
        assert!(r.abs() < 0.035, "Γ[{}]: {:+.2} %", names[i], r * 100.0);
    }

    // The closed loop the LQR's gains make of the identified robot (its state extended by the
    // previous torque, which Γ₁ acts on), against the one they make of the model.
    let k_gain = sim.onboard().balance().gain();
    let model_closed = Mat::from_fn(4, 4, |i, j| {
        if i == 0 {
            [1.0, dt, 0.0, 0.0][j]
        } else {
            let p = if j == 0 {
                0.0
            } else {
                model_phi[(i - 1, j - 1)]
            };
            p - model_gamma[(i - 1, 0)] * k_gain[j]
        }
    });
    let robot_closed = Mat::from_fn(5, 5, |i, j| match (i, j) {
        (0, _) => [1.0, dt, 0.0, 0.0, 0.0][j],
        (4, 4) => 0.0,
        (4, _) => -k_gain[j],
        (_, 4) => fit.gamma[(i - 1, 1)],
        (_, _) => {
            let p = if j == 0 { 0.0 } else { fit.phi[(i - 1, j - 1)] };
            p - fit.gamma[(i - 1, 0)] * k_gain[j]
        }
    });
    let poles = |m: &Mat<f64>| -> Vec<(f64, f64)> {
        identify::eigenvalues(m)
            .expect("converges")
            .into_iter()
            .filter(|mu| mu.0.hypot(mu.1) > 1e-6)
            .map(|mu| continuous_pole(mu, dt))
            .collect()
    };
    let expected = poles(&model_closed);
    let robot = poles(&robot_closed);
    println!("closed-loop poles: model {expected:?}, identified robot {robot:?} 1/s");
    // The robot's extra pole is the one-step delay's (|λ| in the thousands, at the Nyquist
    // frequency); the other four against the model's, fastest first. Measured: -99.2 vs -94.6
    // (-4.7 %); the middle two, 4.3 1/s apart and sensitive to what the model lacks, -7.21 and
    // -2.92 vs -5.85 and -4.06 (sum -2.2 %, product +13 %); the slowest -0.503 vs -0.456
    // (-9.4 %). Regression bounds 10 %, 5 % and 25 %, 20 %.
    let mut robot: Vec<(f64, f64)> = robot.into_iter().filter(|p| p.0.hypot(p.1) < 1e3).collect();
    robot.sort_by(|a, b| b.0.hypot(b.1).total_cmp(&a.0.hypot(a.1)));
    let mut model = expected.clone();
    model.sort_by(|a, b| b.0.hypot(b.1).total_cmp(&a.0.hypot(a.1)));
    assert_eq!(robot.len(), 4, "{robot:?}");
    assert!(robot.iter().all(|p| p.1.abs() < 1e-9), "complex: {robot:?}");
    let rel = |a: f64, b: f64| a / b - 1.0;
    assert!(
        rel(robot[0].0, model[0].0).abs() < 0.1,
        "{model:?} vs {robot:?}"
    );
    assert!(
        rel(robot[1].0 + robot[2].0, model[1].0 + model[2].0).abs() < 0.05,
        "{model:?} vs {robot:?}"
    );
    assert!(
        rel(robot[1].0 * robot[2].0, model[1].0 * model[2].0).abs() < 0.25,
        "{model:?} vs {robot:?}"
    );
    assert!(
        rel(robot[3].0, model[3].0).abs() < 0.2,
        "{model:?} vs {robot:?}"
    );
}

#[test]
fn the_closed_loop_poles_are_the_ones_the_lqr_expects() {
    let dt = Config::default().timing.dt_s;
    let (mut sim, hold) = standing(2000);
    let (phi, gamma) = model_discrete(&sim, dt);
    let k_gain = sim.onboard().balance().gain();
    let closed = phi - gamma * k_gain;
    let expected = identify::eigenvalues(&Mat::from_fn(4, 4, |i, j| closed[(i, j)])).expect("ev");

    sim.apply_push([15.0, 0.0, 0.0], 0.05);
    let mut integral = 0.0;
    let mut states = Vec::new();
    for k in 0..3000u64 {
        step(&mut sim, &hold, 2000 + k);
        let x = balance_state(&sim);
        integral += x[0] * dt;
        if k >= 60 {
            states.push(vec![integral, x[0], x[1], x[2]]);
        }
    }
    let inputs = vec![Vec::new(); states.len()];
    let fit = identify::fit(&states, &inputs).expect("identified");
    let identified = identify::eigenvalues(&fit.phi).expect("ev");
    let (pe, pi): (Vec<_>, Vec<_>) = expected
        .iter()
        .zip(&identified)
        .map(|(e, i)| (continuous_pole(*e, dt), continuous_pole(*i, dt)))
        .unzip();
    for (e, i) in pe.iter().zip(&pi) {
        println!("pole: expected {e:?} 1/s, identified {i:?} 1/s");
    }
    // The three slow poles (the fastest, -99 1/s, is gone within the push and is not seen in
    // its free response). Measured -0.503 vs -0.581 (+16 %), -2.92 vs -2.57 (-12 %), -7.22 vs
    // -7.93 (+10 %); regression bound 25 %.
    for k in 1..4 {
        assert!(pi[k].1.abs() < 1e-9, "a complex pole: {pi:?}");
        assert!((pi[k].0 / pe[k].0 - 1.0).abs() < 0.25, "{pe:?} vs {pi:?}");
    }
}
