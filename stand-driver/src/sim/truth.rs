//! [`TrueParams`]: the constants the simulation really uses, for tests and identification
//! checks (what a fit should recover, and the noise it should expect).

use serde::Serialize;

use super::rig::RigConfig;

/// The true parameters of a virtual rig, SI, with the unit in every key.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrueParams {
    /// Preset name.
    pub preset: String,
    /// Propeller name.
    pub propeller: String,
    /// Propeller diameter, m.
    pub diameter_m: f64,
    /// Propeller pitch, m.
    pub pitch_m: f64,
    /// Thrust constant `C_th`, N/(r/min)²: `F = C_th n²`.
    pub c_th_n_per_rpm2: f64,
    /// Torque constant `C_q`, N·m/(r/min)²: `Q = C_q n²`.
    pub c_q_nm_per_rpm2: f64,
    /// Thrust constant `k_T`, N/(rad/s)².
    pub k_t_n_per_rad_s2: f64,
    /// Torque constant `k_Q`, N·m/(rad/s)².
    pub k_q_nm_per_rad_s2: f64,
    /// Motor preset-equivalent velocity constant, r/min per V.
    pub kv_rpm_per_v: f64,
    /// Armature resistance R_a, Ω.
    pub r_a_ohm: f64,
    /// Armature inductance L_a, H.
    pub l_a_h: f64,
    /// Back-EMF constant K_e, V·s/rad.
    pub k_e_v_s_per_rad: f64,
    /// Torque constant K_t, N·m/A.
    pub k_t_nm_per_a: f64,
    /// Rotor plus propeller inertia J, kg·m².
    pub j_kg_m2: f64,
    /// Viscous friction B, N·m·s/rad.
    pub b_nm_s_per_rad: f64,
    /// Coulomb friction T_f, N·m.
    pub t_f_nm: f64,
    /// Pole pairs (ERPM = r/min × pole pairs).
    pub pole_pairs: u32,
    /// Battery open-circuit voltage, V.
    pub bus_voltage_v: f64,
    /// Battery internal resistance, Ω.
    pub battery_resistance_ohm: f64,
    /// Thrust white noise per sample, N (1 σ).
    pub thrust_noise_n: f64,
    /// Torque white noise per sample, N·m (1 σ).
    pub torque_noise_nm: f64,
    /// Bound on the thrust zero drift, N.
    pub thrust_drift_bound_n: f64,
    /// Bound on the torque zero drift, N·m.
    pub torque_drift_bound_nm: f64,
    /// Load-cell creep as a fraction of the sustained load.
    pub creep_fraction: f64,
    /// Creep time constant, s.
    pub creep_time_constant_s: f64,
    /// Load-cell low-pass time constant, s.
    pub load_cell_time_constant_s: f64,
    /// Thrust reading before the first tare, N.
    pub thrust_zero_offset_n: f64,
    /// Torque reading before the first tare, N·m.
    pub torque_zero_offset_nm: f64,
    /// Optical tachometer marks per revolution.
    pub tach_marks_per_rev: u32,
    /// Optical tachometer timer tick, s.
    pub tach_tick_s: f64,
    /// Bus voltage noise, V.
    pub voltage_noise_v: f64,
    /// Input current noise, A.
    pub current_noise_a: f64,
    /// Vibration noise, m/s².
    pub vibration_noise_m_s2: f64,
    /// Thermometer resolution, °C.
    pub temperature_resolution_c: f64,
    /// Default rig-board sample rate, samples/s.
    pub sample_rate_hz: f64,
    /// ESC motor current limit, A.
    pub esc_current_max_a: f64,
    /// Physics step, s.
    pub physics_dt_s: f64,
    /// Noise seed.
    pub seed: u64,
}

impl TrueParams {
    /// The truth of a rig configuration.
    pub fn new(cfg: &RigConfig) -> Self {
        let m = &cfg.bench.motor;
        let p = &cfg.bench.propeller;
        let s = &cfg.sensors;
        Self {
            preset: cfg.bench.name.clone(),
            propeller: p.name.clone(),
            diameter_m: p.diameter_m,
            pitch_m: p.pitch_m,
            c_th_n_per_rpm2: p.c_th_rpm(),
            c_q_nm_per_rpm2: p.c_q_rpm(),
            k_t_n_per_rad_s2: p.k_t,
            k_q_nm_per_rad_s2: p.k_q,
            kv_rpm_per_v: m.kv(),
            r_a_ohm: m.r_a,
            l_a_h: m.l_a,
            k_e_v_s_per_rad: m.k_e,
            k_t_nm_per_a: m.k_t,
            j_kg_m2: m.j,
            b_nm_s_per_rad: m.b,
            t_f_nm: m.t_f,
            pole_pairs: m.pole_pairs,
            bus_voltage_v: cfg.bench.battery_voltage_v,
            battery_resistance_ohm: cfg.bench.battery_resistance_ohm,
            thrust_noise_n: s.thrust_noise_n,
            torque_noise_nm: s.torque_noise_nm,
            thrust_drift_bound_n: s.thrust_drift_bound_n(),
            torque_drift_bound_nm: s.torque_drift_bound_nm(),
            creep_fraction: s.creep_fraction,
            creep_time_constant_s: s.creep_time_constant_s,
            load_cell_time_constant_s: s.load_cell_time_constant_s,
            thrust_zero_offset_n: s.thrust_zero_offset_n,
            torque_zero_offset_nm: s.torque_zero_offset_nm,
            tach_marks_per_rev: s.tach_marks_per_rev,
            tach_tick_s: s.tach_tick_s,
            voltage_noise_v: s.voltage_noise_v,
            current_noise_a: s.current_noise_a,
            vibration_noise_m_s2: s.vibration_noise_m_s2,
            temperature_resolution_c: s.temperature_resolution_c,
            sample_rate_hz: cfg.board.sample_rate_hz,
            esc_current_max_a: cfg.esc.motor_current_max_a,
            physics_dt_s: cfg.bench.dt_s,
            seed: s.seed,
        }
    }
}
