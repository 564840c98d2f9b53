//! The physical bench: one motor turning one propeller, fed from a battery through an ESC.
//!
//! Time is always an argument: [`Bench::step`] advances by `dt` seconds and never reads a
//! clock. The motor is [`identify::motor::DiscreteMotor`] (exact zero-order hold of the
//! linear part), so the answer does not depend on the step size.
//!
//! Beyond the motor and propeller the bench models what a real stand sees:
//! * the battery: open-circuit voltage behind an internal resistance, so the bus sags with
//!   the input current (`V_bus = V_oc − R_int I_in`, taken from the previous step);
//! * heating: copper loss `R_a I²` split between the motor winding and the ESC, each a
//!   first-order thermal mass whose resistance to ambient falls as the propeller wash grows;
//! * vibration: RMS acceleration of the mount, a floor plus an imbalance term growing as ω².

use identify::motor::{DiscreteMotor, MotorParams, MotorState};
use identify::propeller::Propeller;
use serde::Serialize;

/// Default physics step, s (0.1 ms: ten steps per rig-board sample at 1 kHz).
pub const DEFAULT_DT_S: f64 = 1e-4;

/// Everything that defines a bench.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchConfig {
    /// Preset name (`15x8`, `21x10`) or a free label.
    pub name: String,
    /// Motor constants (inertia includes the propeller).
    pub motor: MotorParams,
    /// Propeller.
    pub propeller: Propeller,
    /// Battery open-circuit voltage, V.
    pub battery_voltage_v: f64,
    /// Battery plus wiring internal resistance, Ω.
    pub battery_resistance_ohm: f64,
    /// Ambient (and initial) temperature, °C.
    pub ambient_c: f64,
    /// Share of the copper loss `R_a I²` dissipated in the motor (the rest heats the ESC).
    pub motor_loss_share: f64,
    /// Motor heat capacity, J/K.
    pub motor_heat_capacity_j_per_k: f64,
    /// ESC heat capacity, J/K.
    pub esc_heat_capacity_j_per_k: f64,
    /// Thermal resistance to ambient in still air, K/W (motor and ESC alike).
    pub thermal_resistance_k_per_w: f64,
    /// Forced-convection factor: thermal resistance is divided by `1 + this × |ω|`, per rad/s.
    pub cooling_per_rad_s: f64,
    /// Vibration floor (sensor noise and structure), m/s² RMS.
    pub vibration_floor_m_s2: f64,
    /// Imbalance vibration per (rad/s)², m/s² RMS.
    pub vibration_m_s2_per_rad_s2: f64,
    /// Physics step used by [`Bench::advance`], s.
    pub dt_s: f64,
}

/// The motor (an identify preset) that propeller preset `prop` is flown on: the 15×8 on
/// the T-Motor AT4125 540KV, the 21×10 on the T-Motor U8 KV100.
pub fn preset_motor(prop: &str) -> Option<&'static str> {
    match prop {
        "15x8" => Some("at4125-540kv"),
        "21x10" => Some("u8-kv100"),
        _ => None,
    }
}

impl BenchConfig {
    /// Names of the presets.
    pub const PRESET_NAMES: [&'static str; 2] = ["15x8", "21x10"];

    /// A preset: `15x8` is the AT4125 540KV motor with an APC 15×8 on 6S (22.2 V), `21x10`
    /// the U8 KV100 with a 21×10 on 12S (44.4 V). Motor and propeller constants come from
    /// identify's presets; the battery resistance is that of a healthy LiPo of the size such
    /// a stand uses (≈ 3.5 mΩ per cell plus wiring).
    pub fn preset(name: &str) -> Option<Self> {
        let motor = preset_motor(name)?;
        let (prop, volts, r_int, capacity) = match name {
            "15x8" => ("15x8", 22.2, 0.025, 120.0),
            "21x10" => ("21x10", 44.4, 0.045, 250.0),
            _ => return None,
        };
        Some(Self {
            name: name.to_owned(),
            motor: MotorParams::preset(motor)?,
            propeller: Propeller::preset(prop)?,
            battery_voltage_v: volts,
            battery_resistance_ohm: r_int,
            ambient_c: 25.0,
            motor_loss_share: 0.7,
            motor_heat_capacity_j_per_k: capacity,
            esc_heat_capacity_j_per_k: 40.0,
            thermal_resistance_k_per_w: 1.5,
            cooling_per_rad_s: 0.01,
            vibration_floor_m_s2: 0.05,
            // ≈ 12 m/s² RMS at 900 rad/s (8600 r/min), a moderately balanced propeller.
            vibration_m_s2_per_rad_s2: 1.5e-5,
            dt_s: DEFAULT_DT_S,
        })
    }
}

/// What the ESC applies to the motor over one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// Armature voltage, V (clamped to ± the bus voltage).
    Voltage(f64),
    /// Bridge off: no current flows, the rotor coasts.
    Released,
}

/// The bench's physical state; advance it with [`Bench::step`] or [`Bench::advance`].
#[derive(Debug, Clone)]
pub struct Bench {
    cfg: BenchConfig,
    motor: DiscreteMotor,
    state: MotorState,
    t_s: f64,
    u_a: f64,
    v_bus: f64,
    i_in: f64,
    temp_motor_c: f64,
    temp_esc_c: f64,
    angle_rev: f64,
    abs_angle_rev: f64,
    accel: f64,
    jammed: bool,
}

impl Bench {
    /// A bench at rest, at ambient temperature, battery unloaded.
    pub fn new(cfg: BenchConfig) -> Self {
        let motor = DiscreteMotor::new(cfg.motor.clone(), cfg.dt_s);
        Self {
            motor,
            state: MotorState::default(),
            t_s: 0.0,
            u_a: 0.0,
            v_bus: cfg.battery_voltage_v,
            i_in: 0.0,
            temp_motor_c: cfg.ambient_c,
            temp_esc_c: cfg.ambient_c,
            angle_rev: 0.0,
            abs_angle_rev: 0.0,
            accel: 0.0,
            jammed: false,
            cfg,
        }
    }

    /// A preset bench (see [`BenchConfig::preset`]).
    pub fn preset(name: &str) -> Option<Self> {
        BenchConfig::preset(name).map(Self::new)
    }

    /// The configuration.
    pub fn config(&self) -> &BenchConfig {
        &self.cfg
    }

    /// Advances by `dt` seconds under `drive`. A `dt` different from the last one
    /// re-discretises the motor (exact for any step; cheapest with a constant step).
    pub fn step(&mut self, dt: f64, drive: Drive) {
        // Also rejects NaN.
        if dt.is_nan() || dt <= 0.0 {
            return;
        }
        if (self.motor.dt() - dt).abs() > 1e-12 * dt {
            self.motor = DiscreteMotor::new(self.cfg.motor.clone(), dt);
        }
        let p = &self.cfg.motor;
        let omega0 = self.state.omega;
        // The bus sags with the input current of the previous step (an algebraic loop
        // otherwise; the battery's own dynamics are far slower than one step).
        self.v_bus =
            (self.cfg.battery_voltage_v - self.cfg.battery_resistance_ohm * self.i_in).max(0.0);
        let prop = &self.cfg.propeller;
        if self.jammed {
            // A locked rotor: the winding sees the full voltage, nothing turns.
            let u = match drive {
                Drive::Voltage(u) => u.clamp(-self.v_bus, self.v_bus),
                Drive::Released => 0.0,
            };
            let tau = p.l_a / p.r_a;
            let target = u / p.r_a;
            self.state.current = target + (self.state.current - target) * (-dt / tau).exp();
            self.state.omega = 0.0;
            self.u_a = u;
        } else {
            match drive {
                Drive::Voltage(u) => {
                    let u = u.clamp(-self.v_bus, self.v_bus);
                    self.motor.step(&mut self.state, u, |w| prop.torque(w));
                    self.u_a = u;
                }
                Drive::Released => {
                    // With the bridge off the winding carries no current; applying exactly the
                    // back-EMF keeps it at zero while the rotor coasts down.
                    self.state.current = 0.0;
                    let u = p.k_e * omega0;
                    self.motor.step(&mut self.state, u, |w| prop.torque(w));
                    self.state.current = 0.0;
                    self.u_a = p.k_e * self.state.omega;
                }
            }
        }
        let current = self.state.current;
        let released = matches!(drive, Drive::Released);
        self.i_in = if released || self.v_bus < 1e-3 {
            0.0
        } else {
            self.u_a * current / self.v_bus
        };
        self.accel = (self.state.omega - omega0) / dt;
        let mean_omega = 0.5 * (omega0 + self.state.omega);
        let turns = mean_omega * dt / std::f64::consts::TAU;
        self.angle_rev += turns;
        self.abs_angle_rev += turns.abs();
        self.heat(dt, p.r_a * current * current, mean_omega.abs());
        self.t_s += dt;
    }

    fn heat(&mut self, dt: f64, loss_w: f64, omega_abs: f64) {
        let c = &self.cfg;
        let r_th = c.thermal_resistance_k_per_w / (1.0 + c.cooling_per_rad_s * omega_abs);
        let relax = |t: &mut f64, power: f64, capacity: f64| {
            let t_inf = c.ambient_c + power * r_th;
            *t = t_inf + (*t - t_inf) * (-dt / (r_th * capacity)).exp();
        };
        relax(
            &mut self.temp_motor_c,
            loss_w * c.motor_loss_share,
            c.motor_heat_capacity_j_per_k,
        );
        relax(
            &mut self.temp_esc_c,
            loss_w * (1.0 - c.motor_loss_share),
            c.esc_heat_capacity_j_per_k,
        );
    }

    /// Advances by `duration` seconds in steps of the configured `dt_s` (the last one
    /// shorter if needed) under a constant `drive`.
    pub fn advance(&mut self, duration: f64, drive: Drive) {
        let dt = self.cfg.dt_s;
        let steps = (duration / dt).floor() as u64;
        for _ in 0..steps {
            self.step(dt, drive);
        }
        let rest = duration - steps as f64 * dt;
        if rest > 1e-9 * dt {
            self.step(rest, drive);
        }
    }

    /// Locks (or frees) the rotor, as a propeller strike or a seized bearing would.
    pub fn set_jammed(&mut self, jammed: bool) {
        self.jammed = jammed;
    }

    /// Simulated time since the bench was created, s.
    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    /// Motor state (current A, speed rad/s).
    pub fn motor_state(&self) -> MotorState {
        self.state
    }

    /// Shaft speed, rad/s.
    pub fn omega(&self) -> f64 {
        self.state.omega
    }

    /// Shaft speed, r/min.
    pub fn speed_rpm(&self) -> f64 {
        identify::units::rad_s_to_rpm(self.state.omega)
    }

    /// Armature (motor) current, A.
    pub fn motor_current_a(&self) -> f64 {
        self.state.current
    }

    /// Armature voltage applied over the last step, V.
    pub fn armature_voltage_v(&self) -> f64 {
        self.u_a
    }

    /// Bus (battery terminal) voltage, V.
    pub fn bus_voltage_v(&self) -> f64 {
        self.v_bus
    }

    /// Battery (input) current, A; negative while regenerating.
    pub fn input_current_a(&self) -> f64 {
        self.i_in
    }

    /// True thrust, N.
    pub fn thrust_n(&self) -> f64 {
        self.cfg.propeller.thrust(self.state.omega)
    }

    /// True reaction torque on the motor mount, N·m: the electromagnetic torque less the
    /// bearing friction, i.e. the propeller's drag torque plus `J dω/dt`.
    pub fn torque_nm(&self) -> f64 {
        let p = &self.cfg.motor;
        if self.jammed {
            return p.k_t * self.state.current;
        }
        self.cfg.propeller.torque(self.state.omega) + p.j * self.accel
    }

    /// Motor winding temperature, °C.
    pub fn motor_temperature_c(&self) -> f64 {
        self.temp_motor_c
    }

    /// ESC (MOSFET) temperature, °C.
    pub fn esc_temperature_c(&self) -> f64 {
        self.temp_esc_c
    }

    /// Mount vibration, m/s² RMS.
    pub fn vibration_m_s2(&self) -> f64 {
        self.cfg.vibration_floor_m_s2 + self.cfg.vibration_m_s2_per_rad_s2 * self.omega().powi(2)
    }

    /// Shaft angle, revolutions (signed, since start).
    pub fn angle_rev(&self) -> f64 {
        self.angle_rev
    }

    /// Total revolutions turned either way since start.
    pub fn abs_angle_rev(&self) -> f64 {
        self.abs_angle_rev
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn released_rotor_coasts_down_without_current() {
        let mut b = Bench::preset("15x8").expect("preset");
        b.advance(1.0, Drive::Voltage(11.0));
        let spinning = b.omega();
        assert!(spinning > 300.0, "{spinning}");
        b.advance(0.2, Drive::Released);
        assert_eq!(b.motor_current_a(), 0.0);
        assert!(b.omega() < spinning && b.omega() > 0.0);
        assert_eq!(b.input_current_a(), 0.0);
    }

    #[test]
    fn battery_sags_under_load_and_the_motor_warms() {
        let mut b = Bench::preset("15x8").expect("preset");
        b.advance(3.0, Drive::Voltage(20.0));
        let sag = b.config().battery_voltage_v - b.bus_voltage_v();
        let expected = b.config().battery_resistance_ohm * b.input_current_a();
        assert!((sag - expected).abs() < 0.05, "{sag} vs {expected}");
        assert!(sag > 0.3, "{sag}");
        assert!(b.motor_temperature_c() > b.config().ambient_c + 0.5);
        assert!(b.vibration_m_s2() > 5.0);
    }

    #[test]
    fn the_step_size_does_not_change_the_answer() {
        let mut fine = Bench::preset("21x10").expect("preset");
        let mut coarse = fine.clone();
        for _ in 0..20_000 {
            fine.step(1e-4, Drive::Voltage(30.0));
        }
        for _ in 0..2_000 {
            coarse.step(1e-3, Drive::Voltage(30.0));
        }
        let rel = (fine.omega() - coarse.omega()).abs() / fine.omega();
        assert!(rel < 1e-3, "{rel}");
    }
}
