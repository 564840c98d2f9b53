//! The discrete extended state observer: exact zero-order hold of the integrator chain,
//! every pole at `β = exp(−ω_o T)`.
//!
//! For a plant of order `n` the observer has `N = n + 1` states
//! `z = [y, ẏ, …, f]` (the last one is the total disturbance). Its model is the chain of
//! integrators driven by `b₀ u`, discretised exactly with `u` held over the sample:
//! `A[i][j] = T^(j−i)/(j−i)!`, `B[i] = b₀ T^(n−i)/(n−i)!` (and `B[n] = 0`).

use super::ObserverForm;

/// Discrete ESO with `N` states (2 for a first-order plant, 3 for a second-order one).
#[derive(Debug, Clone)]
pub(crate) struct Eso<const N: usize> {
    a: [[f64; N]; N],
    b: [f64; N],
    /// Gain of the current-estimator form.
    l: [f64; N],
    /// Gain of the predictive form, `A L` (same poles: `A(I − LC)` is similar to `(I − LC)A`).
    lp: [f64; N],
    form: ObserverForm,
    pub(crate) z: [f64; N],
}

fn factorial(k: usize) -> f64 {
    (1..=k).map(|i| i as f64).product()
}

impl<const N: usize> Eso<N> {
    /// Builds the observer for sample time `dt`, bandwidth `omega_o` and gain `b0`.
    pub(crate) fn new(dt: f64, omega_o: f64, b0: f64, form: ObserverForm) -> Self {
        let n = N - 1;
        let mut a = [[0.0; N]; N];
        for (i, row) in a.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate().skip(i) {
                *v = dt.powi((j - i) as i32) / factorial(j - i);
            }
        }
        let mut b = [0.0; N];
        for (i, v) in b.iter_mut().enumerate().take(n) {
            *v = b0 * dt.powi((n - i) as i32) / factorial(n - i);
        }
        let beta = (-omega_o * dt).exp();
        let l = current_gains::<N>(beta, dt);
        let mut lp = [0.0; N];
        for (i, v) in lp.iter_mut().enumerate() {
            *v = (0..N).map(|j| a[i][j] * l[j]).sum();
        }
        Self {
            a,
            b,
            l,
            lp,
            form,
            z: [0.0; N],
        }
    }

    /// The current-form gain vector.
    pub(crate) fn gains(&self) -> &[f64; N] {
        &self.l
    }

    fn predict(&self, u: f64) -> [f64; N] {
        let mut p = [0.0; N];
        for (i, v) in p.iter_mut().enumerate() {
            *v = (i..N).map(|j| self.a[i][j] * self.z[j]).sum::<f64>() + self.b[i] * u;
        }
        p
    }

    /// Before the control law at sample `k`: the current form folds in `y_k` now (with the
    /// `u_{k−1}` that was applied); the predictive form already holds `ẑ_{k|k−1}`.
    pub(crate) fn before_control(&mut self, y: f64, u_prev: f64) {
        if self.form == ObserverForm::Current {
            let p = self.predict(u_prev);
            let innovation = y - p[0];
            for ((z, p), l) in self.z.iter_mut().zip(p).zip(self.l) {
                *z = p + l * innovation;
            }
        }
    }

    /// After the control law: the predictive form advances to `ẑ_{k+1|k}` with the limited
    /// `u_k` and the innovation of `y_k`.
    pub(crate) fn after_control(&mut self, y: f64, u: f64) {
        if self.form == ObserverForm::Predictive {
            let innovation = y - self.z[0];
            let p = self.predict(u);
            for ((z, p), l) in self.z.iter_mut().zip(p).zip(self.lp) {
                *z = p + l * innovation;
            }
        }
    }
}

/// Gains of the current estimator that put every pole of `(I − LC)A` at `β`.
fn current_gains<const N: usize>(beta: f64, dt: f64) -> [f64; N] {
    let mut l = [0.0; N];
    let q = 1.0 - beta;
    match N {
        2 => {
            l[0] = 1.0 - beta * beta;
            l[1] = q * q / dt;
        }
        3 => {
            l[0] = 1.0 - beta.powi(3);
            l[1] = 1.5 * q * q * (1.0 + beta) / dt;
            l[2] = q.powi(3) / (dt * dt);
        }
        _ => unreachable!("the ESO is built for first- and second-order plants only"),
    }
    l
}
