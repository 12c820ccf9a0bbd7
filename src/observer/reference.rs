//! An independent reference integration of the continuous-time observer and CRE, for
//! validation only: adaptive Dormand–Prince 5(4) on the raw ODE
//! `dX̂/dt = A X̂ + ū + k P (h − H X̂)`, `dP/dt = A P + P Aᵀ − P H P + V`.
//!
//! It shares nothing with the engine's exact propagation (no interval elements, no
//! Hamiltonian), so agreement between the two is evidence for both. It is slow on stiff
//! starts (the step follows the fast time scale), which is fine for tests.

use super::engine::{Dynamics, Information};
use super::linalg::{Matrix, Vector, symmetrize};

/// Integrate from `(x, p)` over `dt_s` with tolerances `rtol`/`atol` (per component, on the
/// scale of each component's magnitude). Returns the end state.
pub fn integrate<const N: usize>(
    x: &Vector<N>,
    p: &Matrix<N>,
    k: f64,
    dt_s: f64,
    dynamics: &Dynamics<N>,
    rate: &Information<N>,
    rtol: f64,
) -> (Vector<N>, Matrix<N>) {
    let f = |x: &Vector<N>, p: &Matrix<N>| -> (Vector<N>, Matrix<N>) {
        let dx = dynamics.a * x + dynamics.u_bar + p * (rate.vector - rate.matrix * x) * k;
        let dp = dynamics.a * p + p * dynamics.a.transpose() - p * rate.matrix * p + dynamics.v;
        (dx, dp)
    };
    // Dormand–Prince 5(4) tableau.
    const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
    const A: [[f64; 6]; 7] = [
        [0.0; 6],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
        [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0, 0.0],
        [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0, 0.0],
        [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
    ];
    const B5: [f64; 7] = [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0, 0.0];
    const B4: [f64; 7] =
        [5179.0 / 57600.0, 0.0, 7571.0 / 16695.0, 393.0 / 640.0, -92097.0 / 339200.0, 187.0 / 2100.0, 1.0 / 40.0];
    let _ = C;
    let (mut x, mut p) = (*x, *p);
    let mut t = 0.0;
    let (dx0, dp0) = f(&x, &p);
    let rate0 = dx0.amax().max(dp0.amax()) / x.amax().max(p.amax()).max(f64::MIN_POSITIVE);
    let mut h = (1e-3 / rate0.max(1e-300)).min(dt_s);
    let mut steps = 0u64;
    while t < dt_s {
        steps += 1;
        assert!(steps < 50_000_000, "reference integration did not finish");
        h = h.min(dt_s - t);
        let mut kx = [Vector::<N>::zeros(); 7];
        let mut kp = [Matrix::<N>::zeros(); 7];
        for s in 0..7 {
            let mut xs = x;
            let mut ps = p;
            for j in 0..s {
                xs += kx[j] * (A[s][j] * h);
                ps += kp[j] * (A[s][j] * h);
            }
            let (a, b) = f(&xs, &ps);
            kx[s] = a;
            kp[s] = b;
        }
        let mut x5 = x;
        let mut p5 = p;
        let mut x4 = x;
        let mut p4 = p;
        for s in 0..7 {
            x5 += kx[s] * (B5[s] * h);
            p5 += kp[s] * (B5[s] * h);
            x4 += kx[s] * (B4[s] * h);
            p4 += kp[s] * (B4[s] * h);
        }
        // Error relative to each component's own magnitude, with a floor tied to the
        // largest entry (so tiny off-diagonals do not force absurd steps).
        let scale_x = x.amax().max(x5.amax()).max(f64::MIN_POSITIVE);
        let scale_p = p.amax().max(p5.amax()).max(f64::MIN_POSITIVE);
        let mut err: f64 = 0.0;
        for i in 0..N {
            let sc = rtol * (x5[i].abs().max(x[i].abs()) + 1e-3 * scale_x);
            err = err.max((x5[i] - x4[i]).abs() / sc);
            for j in 0..N {
                let sc = rtol * (p5[(i, j)].abs().max(p[(i, j)].abs()) + 1e-3 * scale_p);
                err = err.max((p5[(i, j)] - p4[(i, j)]).abs() / sc);
            }
        }
        if err <= 1.0 || h < 1e-300 {
            t += h;
            x = x5;
            p = symmetrize(&p5);
        }
        let factor = if err == 0.0 { 5.0 } else { (0.9 * err.powf(-0.2)).clamp(0.2, 5.0) };
        h *= factor;
    }
    (x, p)
}
