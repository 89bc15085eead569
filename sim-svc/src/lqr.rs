//! Discrete-time LQR for small fixed-size systems (4 states, 1 input).
//!
//! The balance controller re-solves its gains from the live mass distribution a few dozen times
//! per second, so the solver works on stack matrices only (no allocation) and converges in a
//! bounded number of iterations: the continuous model is discretised with a truncated matrix
//! exponential (zero-order hold) and the discrete algebraic Riccati equation is solved by the
//! structure-preserving doubling algorithm, which converges quadratically where the plain Riccati
//! recursion would need thousands of iterations at a 1 ms period.

use nalgebra::{Matrix4, RowVector4, Vector4};

/// Why the LQR could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LqrError {
    /// A model or weight entry is NaN or infinite.
    #[error("non-finite model or weights")]
    NonFinite,
    /// A matrix inversion inside the doubling iteration failed.
    #[error("singular matrix in the Riccati iteration")]
    Singular,
    /// The doubling iteration did not converge (the pair is not stabilisable / detectable).
    #[error("Riccati iteration did not converge")]
    NoConvergence,
}

/// Zero-order-hold discretisation of `xdot = A x + B u` over `dt_s`: `(Phi, Gamma)`.
///
/// Uses the series `exp(M dt)` of the augmented matrix `[[A, B], [0, 0]]`, with scaling and
/// squaring so the series argument stays small whatever the model's time constants.
pub fn discretize(a: &Matrix4<f64>, b: &Vector4<f64>, dt_s: f64) -> (Matrix4<f64>, Vector4<f64>) {
    // Scale so that ||A dt / 2^k|| <= 0.1, then square k times.
    let norm = a.abs().row_sum().max() * dt_s;
    let mut squarings = 0u32;
    let mut h = dt_s;
    while norm / f64::from(1u32 << squarings) > 0.1 && squarings < 30 {
        squarings += 1;
    }
    h /= f64::from(1u32 << squarings);
    // Phi(h) = sum (A h)^k / k!, Gamma(h) = sum A^k h^(k+1) / (k+1)! B.
    let mut phi = Matrix4::identity();
    let mut psi = Matrix4::identity() * h; // integral of exp(A t) over [0, h]
    let mut term = Matrix4::identity();
    for k in 1..=10u32 {
        term = term * a * (h / f64::from(k));
        phi += term;
        psi += term * (h / f64::from(k + 1));
    }
    // Doubling: Phi(2h) = Phi(h)^2, Psi(2h) = Psi(h) + Phi(h) Psi(h).
    for _ in 0..squarings {
        psi += phi * psi;
        phi *= phi;
    }
    (phi, psi * b)
}

/// Stabilising solution `P` of the discrete algebraic Riccati equation
/// `P = Q + Phiᵀ P Phi - Phiᵀ P Γ (R + Γᵀ P Γ)⁻¹ Γᵀ P Phi`.
pub fn solve_dare(
    phi: &Matrix4<f64>,
    gamma: &Vector4<f64>,
    q: &Matrix4<f64>,
    r: f64,
) -> Result<Matrix4<f64>, LqrError> {
    if !(phi
        .iter()
        .chain(gamma.iter())
        .chain(q.iter())
        .all(|x| x.is_finite())
        && r.is_finite()
        && r > 0.0)
    {
        return Err(LqrError::NonFinite);
    }
    // Structure-preserving doubling (SDA): A_k -> 0, H_k -> P.
    let mut a_k = *phi;
    let mut g_k = gamma * gamma.transpose() / r;
    let mut h_k = *q;
    for _ in 0..64 {
        let w = Matrix4::identity() + g_k * h_k;
        let w_inv = w.try_inverse().ok_or(LqrError::Singular)?;
        let a_next = a_k * w_inv * a_k;
        let g_next = g_k + a_k * w_inv * g_k * a_k.transpose();
        let h_next = h_k + a_k.transpose() * h_k * w_inv * a_k;
        let change = (h_next - h_k).abs().max();
        let scale = h_next.abs().max().max(1e-300);
        a_k = a_next;
        g_k = g_next;
        h_k = h_next;
        if !h_k.iter().all(|x| x.is_finite()) {
            return Err(LqrError::NoConvergence);
        }
        if change <= 1e-13 * scale {
            // Symmetrise against round-off.
            return Ok((h_k + h_k.transpose()) * 0.5);
        }
    }
    Err(LqrError::NoConvergence)
}

/// The optimal state feedback `u = -K x` for the solved `P`.
pub fn gain(phi: &Matrix4<f64>, gamma: &Vector4<f64>, p: &Matrix4<f64>, r: f64) -> RowVector4<f64> {
    let pg = p * gamma;
    let denom = r + gamma.dot(&pg);
    (pg.transpose() * phi) / denom
}

/// Discretises, solves and returns the gain in one go.
pub fn dlqr(
    a: &Matrix4<f64>,
    b: &Vector4<f64>,
    q_diag: &[f64; 4],
    r: f64,
    dt_s: f64,
) -> Result<RowVector4<f64>, LqrError> {
    let (phi, gamma) = discretize(a, b, dt_s);
    let q = Matrix4::from_diagonal(&Vector4::from_column_slice(q_diag));
    let p = solve_dare(&phi, &gamma, &q, r)?;
    let k = gain(&phi, &gamma, &p, r);
    if k.iter().all(|x| x.is_finite()) {
        Ok(k)
    } else {
        Err(LqrError::NonFinite)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cart with an inverted pendulum-like unstable mode: [x, v, th, thd].
    fn unstable_model() -> (Matrix4<f64>, Vector4<f64>) {
        let a = Matrix4::new(
            0.0, 1.0, 0.0, 0.0, //
            0.0, 0.0, -3.0, 0.0, //
            0.0, 0.0, 0.0, 1.0, //
            0.0, 0.0, 150.0, 0.0,
        );
        let b = Vector4::new(0.0, 2.5, 0.0, -9.0);
        (a, b)
    }

    #[test]
    fn discretisation_matches_a_fine_euler_integration() {
        let (a, b) = unstable_model();
        let dt = 0.01;
        let (phi, gamma) = discretize(&a, &b, dt);
        // Integrate x' = A x + B u from x0 with u = 1 using 100k Euler sub-steps.
        let x0 = Vector4::new(0.1, -0.2, 0.05, 0.3);
        let n = 100_000;
        let h = dt / n as f64;
        let mut x = x0;
        for _ in 0..n {
            x += (a * x + b) * h;
        }
        let x_zoh = phi * x0 + gamma;
        assert!((x - x_zoh).abs().max() < 1e-6, "{x} vs {x_zoh}");
    }

    #[test]
    fn riccati_solution_satisfies_the_equation_and_stabilises() {
        let (a, b) = unstable_model();
        let dt = 0.001;
        let (phi, gamma) = discretize(&a, &b, dt);
        let q = Matrix4::from_diagonal(&Vector4::new(100.0, 10.0, 1000.0, 1.0));
        let r = 1.0;
        let p = solve_dare(&phi, &gamma, &q, r).expect("solvable");
        let pg = p * gamma;
        let rhs = q + phi.transpose() * p * phi
            - (phi.transpose() * pg) * (pg.transpose() * phi) / (r + gamma.dot(&pg));
        let residual = (rhs - p).abs().max() / p.abs().max();
        assert!(residual < 1e-9, "residual {residual}");
        // The closed loop decays from an initial tilt.
        let k = gain(&phi, &gamma, &p, r);
        let mut x = Vector4::new(0.0, 0.0, 0.05, 0.0);
        for _ in 0..20_000 {
            let u = -(k * x)[0];
            x = phi * x + gamma * u;
        }
        assert!(x.abs().max() < 1e-6, "closed loop did not settle: {x}");
    }

    #[test]
    fn an_uncontrollable_unstable_mode_is_an_error() {
        let (a, _) = unstable_model();
        let b = Vector4::zeros();
        let r = dlqr(&a, &b, &[1.0, 1.0, 1.0, 1.0], 1.0, 0.001);
        assert!(r.is_err(), "{r:?}");
    }
}
