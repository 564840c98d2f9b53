//! The rig board's sensors: load cells, optical tachometer, power sensing, thermometer,
//! accelerometer. All noise comes from one seeded ChaCha generator, so a run is
//! reproducible from its seed.
//!
//! A load cell reads `filtered(F) + creep + drift + zero offset + noise − tare`:
//! * `filtered`: the cell and its amplifier as a first-order low-pass;
//! * creep: first-order approach to `creep_fraction × F` (a sustained load reads slowly
//!   higher, and relaxes when unloaded);
//! * drift: a slow zero drift (Ornstein–Uhlenbeck, clamped to ±4 σ so that it is bounded);
//! * noise: white Gaussian, one draw per sample.
//!
//! Tare stores the noise-free reading (as an averaging tare would) and subtracts it.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Serialize;

use super::bench::Bench;

/// Noise, drift and resolution of the sensors.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorConfig {
    /// Seed of the noise generator.
    pub seed: u64,
    /// Thrust white noise, N (1 σ per sample).
    pub thrust_noise_n: f64,
    /// Torque white noise, N·m (1 σ per sample).
    pub torque_noise_nm: f64,
    /// Thrust zero drift, N (1 σ of the stationary drift; bounded at ±4 σ).
    pub thrust_drift_n: f64,
    /// Torque zero drift, N·m (1 σ; bounded at ±4 σ).
    pub torque_drift_nm: f64,
    /// Correlation time of the zero drift, s.
    pub drift_time_constant_s: f64,
    /// Creep as a fraction of the sustained load.
    pub creep_fraction: f64,
    /// Creep time constant, s.
    pub creep_time_constant_s: f64,
    /// Load cell and amplifier low-pass time constant, s.
    pub load_cell_time_constant_s: f64,
    /// Thrust reading with no load before the first tare, N.
    pub thrust_zero_offset_n: f64,
    /// Torque reading with no load before the first tare, N·m.
    pub torque_zero_offset_nm: f64,
    /// Marks per revolution seen by the optical tachometer (propeller blades).
    pub tach_marks_per_rev: u32,
    /// Tachometer timer tick: periods are counted in whole ticks, s.
    pub tach_tick_s: f64,
    /// Below this speed the tachometer reads 0 (period overflow), r/min.
    pub tach_min_rpm: f64,
    /// Bus voltage noise, V.
    pub voltage_noise_v: f64,
    /// Input current noise, A.
    pub current_noise_a: f64,
    /// Thermometer resolution (readings are quantised to it), °C.
    pub temperature_resolution_c: f64,
    /// Accelerometer noise on the RMS vibration, m/s².
    pub vibration_noise_m_s2: f64,
}

impl Default for SensorConfig {
    /// Typical of a 5 kgf bench with a 24-bit ADC at 1 kHz.
    fn default() -> Self {
        Self {
            seed: 1,
            thrust_noise_n: 0.05,
            torque_noise_nm: 0.002,
            thrust_drift_n: 0.01,
            torque_drift_nm: 0.0005,
            drift_time_constant_s: 120.0,
            creep_fraction: 5e-4,
            creep_time_constant_s: 30.0,
            load_cell_time_constant_s: 2e-3,
            thrust_zero_offset_n: 0.0,
            torque_zero_offset_nm: 0.0,
            tach_marks_per_rev: 2,
            tach_tick_s: 1e-6,
            tach_min_rpm: 100.0,
            voltage_noise_v: 0.01,
            current_noise_a: 0.05,
            temperature_resolution_c: 0.1,
            vibration_noise_m_s2: 0.05,
        }
    }
}

impl SensorConfig {
    /// Largest possible |drift| of the thrust channel, N (the clamp of the zero drift).
    pub fn thrust_drift_bound_n(&self) -> f64 {
        4.0 * self.thrust_drift_n
    }

    /// Largest possible |drift| of the torque channel, N·m.
    pub fn torque_drift_bound_nm(&self) -> f64 {
        4.0 * self.torque_drift_nm
    }
}

/// One reading of every sensor, SI.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reading {
    /// Thrust, N.
    pub thrust_n: f64,
    /// Torque, N·m.
    pub torque_nm: f64,
    /// Optical speed, r/min.
    pub speed_rpm: f64,
    /// Bus voltage, V.
    pub voltage_v: f64,
    /// Battery current, A.
    pub current_a: f64,
    /// Motor temperature, °C.
    pub temperature_c: f64,
    /// Vibration, m/s² RMS.
    pub vibration_m_s2: f64,
}

#[derive(Debug, Clone)]
struct LoadCell {
    noise: f64,
    drift_sigma: f64,
    filtered: f64,
    creep: f64,
    drift: f64,
    offset: f64,
    tare: f64,
}

impl LoadCell {
    fn new(noise: f64, drift_sigma: f64, offset: f64) -> Self {
        Self {
            noise,
            drift_sigma,
            filtered: 0.0,
            creep: 0.0,
            drift: 0.0,
            offset,
            tare: 0.0,
        }
    }

    fn update(&mut self, cfg: &SensorConfig, dt: f64, truth: f64, rng: &mut ChaCha8Rng) {
        let relax = |tau: f64| if tau > 0.0 { (-dt / tau).exp() } else { 0.0 };
        let a = relax(cfg.load_cell_time_constant_s);
        self.filtered = truth + (self.filtered - truth) * a;
        let target = cfg.creep_fraction * self.filtered;
        self.creep = target + (self.creep - target) * relax(cfg.creep_time_constant_s);
        let a = relax(cfg.drift_time_constant_s);
        let z: f64 = rng.sample(StandardNormal);
        let bound = 4.0 * self.drift_sigma;
        self.drift =
            (self.drift * a + self.drift_sigma * (1.0 - a * a).sqrt() * z).clamp(-bound, bound);
    }

    fn clean(&self) -> f64 {
        self.filtered + self.creep + self.drift + self.offset
    }

    fn read(&self, rng: &mut ChaCha8Rng) -> f64 {
        let z: f64 = rng.sample(StandardNormal);
        self.clean() + self.noise * z - self.tare
    }
}

/// The sensor set of one rig board.
#[derive(Debug, Clone)]
pub struct Sensors {
    cfg: SensorConfig,
    rng: ChaCha8Rng,
    thrust: LoadCell,
    torque: LoadCell,
    last_t_s: f64,
}

impl Sensors {
    /// Sensors at rest, seeded from `cfg.seed`.
    pub fn new(cfg: SensorConfig) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            thrust: LoadCell::new(
                cfg.thrust_noise_n,
                cfg.thrust_drift_n,
                cfg.thrust_zero_offset_n,
            ),
            torque: LoadCell::new(
                cfg.torque_noise_nm,
                cfg.torque_drift_nm,
                cfg.torque_zero_offset_nm,
            ),
            last_t_s: 0.0,
            cfg,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &SensorConfig {
        &self.cfg
    }

    /// Brings the sensors' internal state (filters, creep, drift) up to the bench's time.
    pub fn update(&mut self, bench: &Bench) {
        let dt = bench.time_s() - self.last_t_s;
        if dt <= 0.0 {
            return;
        }
        self.last_t_s = bench.time_s();
        self.thrust
            .update(&self.cfg, dt, bench.thrust_n(), &mut self.rng);
        self.torque
            .update(&self.cfg, dt, bench.torque_nm(), &mut self.rng);
    }

    /// Samples every sensor now (call [`Sensors::update`] first).
    pub fn read(&mut self, bench: &Bench) -> Reading {
        let cfg = &self.cfg;
        let rng = &mut self.rng;
        let mut gauss = |sigma: f64| -> f64 {
            let z: f64 = rng.sample(StandardNormal);
            sigma * z
        };
        let voltage_v = bench.bus_voltage_v() + gauss(cfg.voltage_noise_v);
        let current_a = bench.input_current_a() + gauss(cfg.current_noise_a);
        let vibration_m_s2 = (bench.vibration_m_s2() + gauss(cfg.vibration_noise_m_s2)).max(0.0);
        let res = cfg.temperature_resolution_c;
        let temperature_c = if res > 0.0 {
            (bench.motor_temperature_c() / res).round() * res
        } else {
            bench.motor_temperature_c()
        };
        let speed_rpm = optical_rpm(cfg, bench.speed_rpm());
        Reading {
            thrust_n: self.thrust.read(&mut self.rng),
            torque_nm: self.torque.read(&mut self.rng),
            speed_rpm,
            voltage_v,
            current_a,
            temperature_c,
            vibration_m_s2,
        }
    }

    /// Zeroes both load cells at their present (noise-free) reading.
    pub fn tare(&mut self) {
        self.thrust.tare = self.thrust.clean();
        self.torque.tare = self.torque.clean();
    }
}

/// The optical tachometer: the period between marks counted in whole timer ticks.
fn optical_rpm(cfg: &SensorConfig, true_rpm: f64) -> f64 {
    let rpm = true_rpm.abs();
    if rpm < cfg.tach_min_rpm || cfg.tach_marks_per_rev == 0 || cfg.tach_tick_s <= 0.0 {
        return 0.0;
    }
    let marks = f64::from(cfg.tach_marks_per_rev);
    let period_s = 60.0 / (rpm * marks);
    let ticks = (period_s / cfg.tach_tick_s).round().max(1.0);
    60.0 / (marks * ticks * cfg.tach_tick_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::bench::{Bench, Drive};

    #[test]
    fn tachometer_quantises_the_period() {
        let cfg = SensorConfig::default();
        // 6000 r/min, 2 marks: 5000 µs period exactly.
        assert_eq!(optical_rpm(&cfg, 6000.0), 6000.0);
        // 6000.3 r/min rounds to the same 5000-tick period.
        assert_eq!(optical_rpm(&cfg, 6000.3), 6000.0);
        assert_eq!(optical_rpm(&cfg, 50.0), 0.0);
    }

    #[test]
    fn same_seed_same_readings_and_tare_zeroes() {
        let cfg = SensorConfig {
            thrust_zero_offset_n: 0.4,
            ..SensorConfig::default()
        };
        let mut bench = Bench::preset("15x8").expect("preset");
        let mut a = Sensors::new(cfg.clone());
        let mut b = Sensors::new(cfg);
        bench.advance(0.01, Drive::Released);
        a.update(&bench);
        b.update(&bench);
        let ra = a.read(&bench);
        assert_eq!(ra, b.read(&bench));
        assert!((ra.thrust_n - 0.4).abs() < 0.25, "{}", ra.thrust_n);
        a.tare();
        let mut sum = 0.0;
        for _ in 0..400 {
            bench.advance(0.001, Drive::Released);
            a.update(&bench);
            sum += a.read(&bench).thrust_n;
        }
        assert!((sum / 400.0).abs() < 0.02, "{}", sum / 400.0);
    }
}
