//! The dynamics probe on the built-in robot: its errors, and the free fall it simulates (the
//! comparison with pinocchio is the end-to-end test `tests/tests/physics.rs`).

use shared_types::config::Config;
use sim_svc::dynamics::{Probe, ProbeState, StateError};
use tita_model::BUILTIN_URDF;

fn probe(dt_s: Option<f64>) -> Probe {
    Probe::new(&Config::default(), BUILTIN_URDF, dt_s).expect("the probe builds")
}

/// A standing posture (knees bent inside their ranges) at `z` m, at rest.
fn state(p: &Probe, base_velocity: [f64; 6]) -> ProbeState {
    let q_rad = p
        .joint_names()
        .iter()
        .map(|n| match n.as_str() {
            "left_leg_2" | "right_leg_2" => 0.6,
            "left_leg_3" | "right_leg_3" => -1.2,
            "joint2" => 1.0,
            "joint3" => -1.0,
            _ => 0.0,
        })
        .collect::<Vec<_>>();
    let n = q_rad.len();
    ProbeState {
        base_position_m: [0.0, 0.0, 1.0],
        base_rpy_rad: [0.0; 3],
        base_velocity,
        q_rad,
        qd_radps: vec![0.0; n],
        tau_nm: vec![0.0; n],
    }
}

#[test]
fn a_bad_state_is_refused_with_its_field() {
    let mut p = probe(None);
    let good = state(&p, [0.0; 6]);
    let mut s = good.clone();
    s.q_rad.pop();
    assert!(matches!(
        p.evaluate(&s),
        Err(StateError::Length { field: "q", .. })
    ));
    let mut s = good.clone();
    s.base_velocity[4] = f64::NAN;
    assert_eq!(
        p.evaluate(&s),
        Err(StateError::NotFinite {
            field: "base_velocity",
            index: 4
        })
    );
    let mut s = good.clone();
    s.q_rad[2] = 0.0; // left_leg_3 (the knee) ends at -0.698 rad
    let err = p.evaluate(&s).expect_err("a knee out of range");
    assert!(err.to_string().contains("left_leg_3"), "{err}");
    assert!(Probe::new(&Config::default(), BUILTIN_URDF, Some(0.0)).is_err());
    // The probe keeps no state between evaluations.
    let a = p.evaluate(&good).expect("valid");
    let b = p.evaluate(&good).expect("valid");
    assert_eq!(a, b);
}

/// The largest distance of the centre of mass's path from its least-squares parabola, m.
fn parabola_residual_m(t: &[f64], x: &[f64]) -> f64 {
    // Normal equations of x ≈ a + b t + c t².
    let mut m = [[0.0; 3]; 3];
    let mut r = [0.0; 3];
    for (&ti, &xi) in t.iter().zip(x) {
        let phi = [1.0, ti, ti * ti];
        for i in 0..3 {
            r[i] += phi[i] * xi;
            for j in 0..3 {
                m[i][j] += phi[i] * phi[j];
            }
        }
    }
    let m = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    let c = m
        .lu()
        .solve(&nalgebra::Vector3::from(r))
        .expect("regular normal equations");
    t.iter()
        .zip(x)
        .map(|(&ti, &xi)| (c[0] + c[1] * ti + c[2] * ti * ti - xi).abs())
        .fold(0.0, f64::max)
}

fn com_residual_m(dt_s: f64, base_velocity: [f64; 6]) -> f64 {
    let mut p = probe(Some(dt_s));
    let s = state(&p, base_velocity);
    let samples = p.motion(&s, 0.5, false, false).expect("valid");
    let t: Vec<f64> = samples.iter().map(|s| s.t_s).collect();
    (0..3)
        .map(|k| {
            let x: Vec<f64> = samples.iter().map(|s| s.com_m[k]).collect();
            parabola_residual_m(&t, &x)
        })
        .fold(0.0, f64::max)
}

#[test]
fn the_robot_falling_free_moves_its_centre_of_mass_on_a_parabola() {
    // At rest: exactly (measured 0).
    let still = com_residual_m(1e-3, [0.0; 6]);
    assert!(still < 1e-6, "{still} m");
    // Spinning at 3.5 rad/s: 0.0115 mm at 1 ms, 0.0028 mm at 0.25 ms, first order in the step.
    // It was 1.30 mm at both steps while the multibody's root was the torso, whose centre of
    // mass is 2.8 cm off its origin: Rapier's free root moves its origin with the velocity its
    // dynamics give the centre of mass (`sim_svc::world::with_floating_base`). Regression
    // bounds 3e-5 m and the ratio.
    let w = [0.0, 0.0, 0.0, 3.0, 1.5, 0.9];
    let coarse = com_residual_m(1e-3, w);
    let fine = com_residual_m(2.5e-4, w);
    assert!(coarse < 3e-5, "{coarse} m");
    let ratio = fine / coarse;
    assert!(
        (0.15..0.4).contains(&ratio),
        "{coarse} m at 1 ms, {fine} m at 0.25 ms"
    );
}
