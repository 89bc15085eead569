//! Least-squares identification of a discrete linear model from a simulated response, and its
//! eigenvalues: how the physics checks compare the balance LQR's model (and the closed-loop
//! poles it expects) with the simulated robot's. Dense, dynamically sized linear algebra
//! (`faer`); plain data in, no I/O.

use faer::linalg::solvers::SolveLstsq;
use faer::Mat;

/// Why a model could not be identified.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// Fewer samples than unknowns, or samples of different lengths.
    #[error("{samples} samples of {states} states and {inputs} inputs: too few, or ragged")]
    Shape {
        samples: usize,
        states: usize,
        inputs: usize,
    },
    /// A sample holds NaN or an infinity.
    #[error("sample {0} is not finite")]
    NotFinite(usize),
    /// The eigenvalue decomposition did not converge.
    #[error("the eigenvalue decomposition did not converge")]
    Eigen,
}

/// `x[k+1] = Φ x[k] + Γ u[k] + c`, fitted.
#[derive(Debug, Clone)]
pub struct DiscreteModel {
    /// `n × n`.
    pub phi: Mat<f64>,
    /// `n × m`.
    pub gamma: Mat<f64>,
    /// The constant term (what the model's states do not explain: an offset, a bias), `n`.
    pub offset: Vec<f64>,
    /// Root mean square of the one-step prediction error, per state.
    pub residual_rms: Vec<f64>,
}

/// Fits `x[k+1] = Φ x[k] + Γ u[k] + c` to the samples `(x[k], u[k])`, `k = 0..N`, in the sense of
/// least squares (column-pivoted QR). `inputs` may hold empty vectors (no input).
pub fn fit(states: &[Vec<f64>], inputs: &[Vec<f64>]) -> Result<DiscreteModel, IdentifyError> {
    let n = states.first().map_or(0, Vec::len);
    let m = inputs.first().map_or(0, Vec::len);
    let rows = states.len().saturating_sub(1);
    let cols = n + m + 1;
    let shape = IdentifyError::Shape {
        samples: states.len(),
        states: n,
        inputs: m,
    };
    if n == 0
        || inputs.len() != states.len()
        || rows < 2 * cols
        || states.iter().any(|x| x.len() != n)
        || inputs.iter().any(|u| u.len() != m)
    {
        return Err(shape);
    }
    if let Some(k) =
        (0..states.len()).find(|&k| !states[k].iter().chain(&inputs[k]).all(|v| v.is_finite()))
    {
        return Err(IdentifyError::NotFinite(k));
    }
    // Regressors [x[k], u[k], 1] per row, targets x[k+1].
    let a = Mat::from_fn(rows, cols, |k, j| {
        if j < n {
            states[k][j]
        } else if j < n + m {
            inputs[k][j - n]
        } else {
            1.0
        }
    });
    let b = Mat::from_fn(rows, n, |k, i| states[k + 1][i]);
    let theta = a.col_piv_qr().solve_lstsq(&b);
    let predicted = &a * &theta;
    let residual_rms = (0..n)
        .map(|i| {
            let sum: f64 = (0..rows)
                .map(|k| (predicted[(k, i)] - b[(k, i)]).powi(2))
                .sum();
            (sum / rows as f64).sqrt()
        })
        .collect();
    Ok(DiscreteModel {
        phi: Mat::from_fn(n, n, |i, j| theta[(j, i)]),
        gamma: Mat::from_fn(n, m, |i, j| theta[(n + j, i)]),
        offset: (0..n).map(|i| theta[(n + m, i)]).collect(),
        residual_rms,
    })
}

/// The eigenvalues of a square matrix as `(re, im)`, sorted by magnitude.
pub fn eigenvalues(matrix: &Mat<f64>) -> Result<Vec<(f64, f64)>, IdentifyError> {
    let mut ev: Vec<(f64, f64)> = matrix
        .eigenvalues()
        .map_err(|_| IdentifyError::Eigen)?
        .into_iter()
        .map(|c| (c.re, c.im))
        .collect();
    ev.sort_by(|a, b| a.0.hypot(a.1).total_cmp(&b.0.hypot(b.1)));
    Ok(ev)
}

/// A discrete pole `μ` as the continuous one, `ln(μ) / dt` (`(re, im)`, 1/s).
pub fn continuous_pole(mu: (f64, f64), dt_s: f64) -> (f64, f64) {
    (mu.0.hypot(mu.1).ln() / dt_s, mu.1.atan2(mu.0) / dt_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_known_model_is_recovered_from_its_excited_response() {
        // x[k+1] = [[0.9, 0.1], [-0.2, 0.95]] x + [0, 0.5] u + [0.01, 0]
        let mut x = vec![0.0, 0.0];
        let (mut states, mut inputs) = (Vec::new(), Vec::new());
        let mut seed: u64 = 7;
        for _ in 0..200 {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            let u = (seed % 1000) as f64 / 500.0 - 1.0;
            states.push(x.clone());
            inputs.push(vec![u]);
            x = vec![
                0.9 * x[0] + 0.1 * x[1] + 0.01,
                -0.2 * x[0] + 0.95 * x[1] + 0.5 * u,
            ];
        }
        let m = fit(&states, &inputs).expect("fits");
        let phi = [[0.9, 0.1], [-0.2, 0.95]];
        for (i, row) in phi.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((m.phi[(i, j)] - v).abs() < 1e-9, "{:?}", m.phi);
            }
        }
        assert!((m.gamma[(1, 0)] - 0.5).abs() < 1e-9 && m.gamma[(0, 0)].abs() < 1e-9);
        assert!((m.offset[0] - 0.01).abs() < 1e-9 && m.offset[1].abs() < 1e-9);
        let ev = eigenvalues(&m.phi).expect("converges");
        // Trace 1.85, determinant 0.875: a complex pair of magnitude sqrt(0.875).
        for (re, im) in &ev {
            assert!((re - 0.925).abs() < 1e-9 && (re.hypot(*im) - 0.875f64.sqrt()).abs() < 1e-9);
        }
        assert!(matches!(
            fit(&states[..3], &inputs[..3]),
            Err(IdentifyError::Shape { .. })
        ));
    }
}
