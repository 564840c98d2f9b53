//! The host-side speed controllers of the speed test, in SI (y = ω in rad/s, u = armature
//! voltage in V): a first-order discrete linear ADRC and a PID, both with output limits and
//! anti-windup.
//!
//! The ADRC's extended state observer is the discrete "current" observer (exact ZOH model
//! of `ẏ = b₀u + f`, both poles at `β = exp(−ω_o T)`, the limited u fed back), which stays
//! stable for any `ω_o T`, unlike a forward-Euler observer.

/// A speed controller run once per cycle.
pub trait SpeedController: Send {
    /// The next armature voltage for measurement `y` (rad/s) and reference `r` (rad/s).
    fn update(&mut self, y: f64, r: f64) -> f64;
    /// The estimated total disturbance `f̂` (rad/s², ADRC), or 0.
    fn disturbance(&self) -> f64;
    /// Changes the output limits, V (the supply sags; the current limit moves with speed).
    fn set_limits(&mut self, u_min: f64, u_max: f64);
}

/// First-order linear ADRC: `u = (ω_c (r − ẑ₁) − ẑ₂) / b₀`.
#[derive(Debug, Clone)]
pub struct Ladrc1 {
    b0: f64,
    kp: f64,
    t: f64,
    l1: f64,
    l2: f64,
    u_min: f64,
    u_max: f64,
    z: [f64; 2],
    u_prev: f64,
    started: bool,
}

impl Ladrc1 {
    /// Observer bandwidth `omega_o` and controller bandwidth `omega_c` in rad/s, `b0` in
    /// (rad/s²)/V, period `t` in s, output limits in V.
    pub fn new(omega_o: f64, omega_c: f64, b0: f64, t: f64, u_min: f64, u_max: f64) -> Self {
        let beta = (-omega_o * t).exp();
        Self {
            b0,
            kp: omega_c,
            t,
            l1: 1.0 - beta * beta,
            l2: (1.0 - beta) * (1.0 - beta) / t,
            u_min,
            u_max,
            z: [0.0; 2],
            u_prev: 0.0,
            started: false,
        }
    }

    /// The observer state `[ŷ, f̂]`.
    pub fn observer(&self) -> &[f64] {
        &self.z
    }
}

impl SpeedController for Ladrc1 {
    fn update(&mut self, y: f64, r: f64) -> f64 {
        if self.started {
            // Predict with the model, then correct with the new measurement.
            let p1 = self.z[0] + self.t * (self.b0 * self.u_prev + self.z[1]);
            let p2 = self.z[1];
            let e = y - p1;
            self.z = [p1 + self.l1 * e, p2 + self.l2 * e];
        } else {
            self.z = [y, 0.0];
            self.started = true;
        }
        let u = (self.kp * (r - self.z[0]) - self.z[1]) / self.b0;
        let u = u.clamp(self.u_min, self.u_max);
        self.u_prev = u;
        u
    }

    fn disturbance(&self) -> f64 {
        self.z[1]
    }

    fn set_limits(&mut self, u_min: f64, u_max: f64) {
        self.u_min = u_min;
        self.u_max = u_max;
    }
}

/// PID on the speed error with a clamped integrator (no windup past the output limits) and
/// the derivative taken on the measurement.
#[derive(Debug, Clone)]
pub struct Pid {
    kp: f64,
    ki: f64,
    kd: f64,
    t: f64,
    u_min: f64,
    u_max: f64,
    integral: f64,
    y_prev: Option<f64>,
}

impl Pid {
    /// Gains in V/(rad/s), V/rad, V/(rad/s²); period `t` in s; output limits in V.
    pub fn new(kp: f64, ki: f64, kd: f64, t: f64, u_min: f64, u_max: f64) -> Self {
        Self {
            kp,
            ki,
            kd,
            t,
            u_min,
            u_max,
            integral: 0.0,
            y_prev: None,
        }
    }
}

impl SpeedController for Pid {
    fn update(&mut self, y: f64, r: f64) -> f64 {
        let e = r - y;
        let dy = self.y_prev.map_or(0.0, |p| (y - p) / self.t);
        self.y_prev = Some(y);
        let unclamped = self.kp * e + self.ki * (self.integral + e * self.t) - self.kd * dy;
        let u = unclamped.clamp(self.u_min, self.u_max);
        // Integrate only when not pushing further into saturation.
        if u == unclamped || (unclamped > self.u_max) != (e > 0.0) {
            self.integral += e * self.t;
        }
        u
    }

    fn disturbance(&self) -> f64 {
        0.0
    }

    fn set_limits(&mut self, u_min: f64, u_max: f64) {
        self.u_min = u_min;
        self.u_max = u_max;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ẏ = b u + d with an exact step.
    fn first_order(ctl: &mut dyn SpeedController, b: f64, d: f64, t: f64, n: usize) -> f64 {
        let mut y = 0.0;
        for _ in 0..n {
            let u = ctl.update(y, 1.0);
            y += t * (b * u + d);
        }
        y
    }

    #[test]
    fn adrc_tracks_a_step_like_a_first_order_lag() {
        // With b0 = b the loop is ẏ = ω_c (r − y): y(0.1 s) = 1 − e^{−1} for ω_c = 10.
        let t = 1e-3;
        let mut c = Ladrc1::new(200.0, 10.0, 2.0, t, -100.0, 100.0);
        let y = first_order(&mut c, 2.0, 0.0, t, 100);
        assert!((y - (1.0 - (-1.0f64).exp())).abs() < 0.03, "y = {y}");
    }

    #[test]
    fn adrc_observer_recovers_a_constant_disturbance() {
        let t = 1e-3;
        let mut c = Ladrc1::new(100.0, 10.0, 2.0, t, -100.0, 100.0);
        let y = first_order(&mut c, 2.0, -3.0, t, 3000);
        assert!((y - 1.0).abs() < 1e-3, "no steady error, y = {y}");
        assert!(
            (c.disturbance() + 3.0).abs() < 0.05,
            "f = {}",
            c.disturbance()
        );
        assert_eq!(c.observer().len(), 2);
    }

    #[test]
    fn adrc_observer_is_stable_for_large_omega_o_t() {
        // ω_o T = 3: forward Euler would diverge here.
        let t = 1e-2;
        let mut c = Ladrc1::new(300.0, 5.0, 1.0, t, -50.0, 50.0);
        let y = first_order(&mut c, 1.0, 0.0, t, 500);
        assert!((y - 1.0).abs() < 1e-3, "y = {y}");
    }

    #[test]
    fn pid_removes_the_steady_error_and_respects_limits() {
        let t = 1e-3;
        let mut c = Pid::new(2.0, 20.0, 0.0, t, 0.0, 1.0);
        let y = first_order(&mut c, 5.0, -2.0, t, 5000);
        assert!((y - 1.0).abs() < 1e-3, "y = {y}");
        let mut sat = Pid::new(100.0, 100.0, 0.0, t, 0.0, 1.0);
        assert_eq!(sat.update(0.0, 10.0), 1.0);
    }
}
