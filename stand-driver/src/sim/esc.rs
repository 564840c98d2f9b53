//! The VESC emulator: the device side of the VESC UART protocol as firmware 6.x/7.x behaves,
//! driving the bench's motor.
//!
//! Sans-IO and clock-free: [`VescEmulator::handle`] is fed received bytes with the present
//! time and appends its replies; [`VescEmulator::control`] and [`VescEmulator::observe`] run
//! once per physics step (the [`super::Rig`] does this). What it reproduces:
//!
//! * FW_VERSION (reports 6.5), GET_VALUES (the 74-byte firmware 6 reply) and
//!   GET_VALUES_SELECTIVE (only the masked fields, in bit order).
//! * SET_DUTY: armature voltage `duty × V_bus`, with the motor-current limit acting on the
//!   voltage; SET_CURRENT: a current loop (feed-forward `R I* + K_e ω` plus a proportional
//!   term) within the voltage limit; SET_CURRENT_BRAKE: a regenerative current opposing
//!   rotation; SET_RPM: the ESC's own speed PI (on mechanical speed, ERPM = r/min × pole
//!   pairs) producing a current set-point. Tiny set-points release the motor, as the
//!   firmware's minimum-current/duty thresholds do.
//! * The 1 s timeout: only SET_* and ALIVE reset it (GET_VALUES does not). On expiry the motor
//!   is released (timeout brake current 0 A) and `has_timeout` is reported until the next
//!   control command.
//! * Averages of motor/input current, i_d, i_q, v_d, v_q since the last read, reset by every
//!   read that carries them.
//! * Latched faults (absolute over-current, over-/under-voltage, MOSFET/motor
//!   over-temperature): the motor is released and non-zero set-points are ignored until the
//!   host sends a zero set-point at least `fault_stop_s` after the fault with the condition
//!   gone.
//! * MOTOR_ESTOP: released, and set-points ignored, for the given milliseconds.
//! * ERPM = r/min × pole pairs; tachometer 6 × pole pairs steps per revolution; amp-hours and
//!   watt-hours integrate (drawn and regenerated apart).

use identify::motor::MotorParams;
use serde::Serialize;

use super::Bench;
use super::bench::{BenchConfig, Drive};
use crate::protocol::vesc::{
    Command, FaultCode, FrameDecoder, FwVersion, Reply, Values, decode_command, encode_reply,
    fields,
};

/// Limits and identity of the emulated ESC.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EscConfig {
    /// Firmware major version reported by FW_VERSION.
    pub fw_major: u8,
    /// Firmware minor version.
    pub fw_minor: u8,
    /// Hardware name reported by FW_VERSION.
    pub hw_name: String,
    /// STM32 unique id reported by FW_VERSION.
    pub uuid: [u8; 12],
    /// CAN controller id.
    pub controller_id: u8,
    /// Motor current limit (`l_current_max`), A; the duty and current modes respect it.
    pub motor_current_max_a: f64,
    /// Absolute current above which the ESC faults (`l_abs_current_max`), A.
    pub abs_current_max_a: f64,
    /// Input over-voltage fault threshold, V.
    pub v_in_max_v: f64,
    /// Input under-voltage fault threshold, V (checked only while driving).
    pub v_in_min_v: f64,
    /// Motor over-temperature fault threshold, °C.
    pub temp_motor_max_c: f64,
    /// MOSFET over-temperature fault threshold, °C.
    pub temp_fet_max_c: f64,
    /// Command timeout, s (the firmware default is 1 s).
    pub timeout_s: f64,
    /// Largest duty cycle the modulator reaches.
    pub duty_max: f64,
    /// Below this |duty| SET_DUTY releases the motor.
    pub duty_min: f64,
    /// Below this |current| SET_CURRENT releases the motor, A.
    pub current_min_a: f64,
    /// Below this |ERPM| SET_RPM releases the motor.
    pub erpm_min: f64,
    /// Bandwidth of the speed PI, rad/s.
    pub speed_bandwidth_rad_s: f64,
    /// Time a fault holds before it may be cleared, s.
    pub fault_stop_s: f64,
}

impl EscConfig {
    /// Limits suited to a bench (a VESC 6-class controller for that motor).
    pub fn for_bench(bench: &BenchConfig) -> Self {
        let big = bench.motor.kv() < 200.0;
        Self {
            fw_major: 6,
            fw_minor: 5,
            hw_name: "thrustlab-virtual".to_owned(),
            uuid: [0x74, 0x6c, 0x61, 0x62, 0, 0, 0, 0, 0, 0, 0, 1],
            controller_id: 0,
            motor_current_max_a: if big { 60.0 } else { 80.0 },
            abs_current_max_a: if big { 120.0 } else { 150.0 },
            v_in_max_v: 57.0,
            v_in_min_v: 8.0,
            temp_motor_max_c: 100.0,
            temp_fet_max_c: 85.0,
            timeout_s: 1.0,
            duty_max: 0.95,
            duty_min: 0.001,
            current_min_a: 0.05,
            erpm_min: 300.0,
            speed_bandwidth_rad_s: 40.0,
            fault_stop_s: 0.5,
        }
    }
}

/// What the ESC is doing with the motor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum EscMode {
    /// Bridge off.
    Released,
    /// Duty cycle −1..1.
    Duty(f64),
    /// Motor current set-point, A.
    Current(f64),
    /// Brake current magnitude, A.
    Brake(f64),
    /// Speed set-point, ERPM.
    Rpm(f64),
}

/// Running sums behind the GET_VALUES averages.
#[derive(Debug, Clone, Copy, Default)]
struct Averages {
    motor_a: f64,
    input_a: f64,
    id_a: f64,
    iq_a: f64,
    vd_v: f64,
    vq_v: f64,
    n: u64,
}

/// The emulated VESC.
#[derive(Debug, Clone)]
pub struct VescEmulator {
    cfg: EscConfig,
    motor: MotorParams,
    decoder: FrameDecoder,
    mode: EscMode,
    last_control_s: f64,
    has_timeout: bool,
    fault: FaultCode,
    fault_at_s: f64,
    estop_until_s: f64,
    speed_integral_a: f64,
    duty_now: f64,
    avg: Averages,
    amp_hours: f64,
    amp_hours_charged: f64,
    watt_hours: f64,
    watt_hours_charged: f64,
    last_command: Option<Command>,
    last_control_command: Option<Command>,
    commands: u64,
    bad_payloads: u64,
}

impl VescEmulator {
    /// An ESC that knows its motor's constants (as after VESC Tool's motor detection),
    /// booted at time 0 with the motor released.
    pub fn new(cfg: EscConfig, motor: MotorParams) -> Self {
        Self {
            cfg,
            motor,
            decoder: FrameDecoder::new(),
            mode: EscMode::Released,
            last_control_s: 0.0,
            has_timeout: false,
            fault: FaultCode::None,
            fault_at_s: f64::NEG_INFINITY,
            estop_until_s: f64::NEG_INFINITY,
            speed_integral_a: 0.0,
            duty_now: 0.0,
            avg: Averages::default(),
            amp_hours: 0.0,
            amp_hours_charged: 0.0,
            watt_hours: 0.0,
            watt_hours_charged: 0.0,
            last_command: None,
            last_control_command: None,
            commands: 0,
            bad_payloads: 0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &EscConfig {
        &self.cfg
    }

    /// The present mode.
    pub fn mode(&self) -> EscMode {
        self.mode
    }

    /// The latched fault.
    pub fn fault(&self) -> FaultCode {
        self.fault
    }

    /// Whether the command timeout has expired since the last control command.
    pub fn has_timeout(&self) -> bool {
        self.has_timeout
    }

    /// The last command decoded (any kind).
    pub fn last_command(&self) -> Option<Command> {
        self.last_command
    }

    /// The last SET_* command decoded.
    pub fn last_control_command(&self) -> Option<Command> {
        self.last_control_command
    }

    /// Commands decoded so far.
    pub fn commands_received(&self) -> u64 {
        self.commands
    }

    /// Bytes the frame decoder rejected plus well-framed payloads that were not a known
    /// command.
    pub fn rejected(&self) -> u64 {
        self.decoder.rejected_bytes() + self.bad_payloads
    }

    /// Device side: takes bytes received at `now_s` (the bench must be at `now_s`), obeys
    /// the commands they complete and appends the replies (whole frames) to `out`.
    pub fn handle(&mut self, now_s: f64, bench: &Bench, bytes: &[u8], out: &mut Vec<u8>) {
        self.decoder.push(bytes);
        while let Some(payload) = self.decoder.next_frame() {
            match decode_command(payload) {
                Ok(cmd) => {
                    self.commands += 1;
                    self.last_command = Some(cmd);
                    self.apply(now_s, bench, cmd, out);
                }
                // Unknown ids (VESC Tool asks for much more) are ignored, as by firmware
                // without that feature.
                Err(_) => self.bad_payloads += 1,
            }
        }
    }

    fn apply(&mut self, now_s: f64, bench: &Bench, cmd: Command, out: &mut Vec<u8>) {
        if cmd.feeds_timeout() {
            self.last_control_s = now_s;
            self.has_timeout = false;
        }
        let mode = match cmd {
            Command::FwVersion => {
                encode_reply(&Reply::FwVersion(self.fw_version()), out);
                return;
            }
            Command::GetValues => {
                let v = self.read_values(bench, fields::ALL);
                encode_reply(&Reply::Values(v), out);
                return;
            }
            Command::GetValuesSelective { mask } => {
                let values = self.read_values(bench, mask);
                encode_reply(&Reply::ValuesSelective { mask, values }, out);
                return;
            }
            Command::Alive => return,
            Command::MotorEstop { ms } => {
                self.estop_until_s = now_s + f64::from(ms) * 1e-3;
                self.release();
                return;
            }
            Command::SetDuty(d) if d.abs() < self.cfg.duty_min => EscMode::Released,
            Command::SetDuty(d) => EscMode::Duty(d.clamp(-self.cfg.duty_max, self.cfg.duty_max)),
            Command::SetCurrent(i) if i.abs() < self.cfg.current_min_a => EscMode::Released,
            Command::SetCurrent(i) => EscMode::Current(i),
            Command::SetCurrentBrake(i) if i.abs() < self.cfg.current_min_a => EscMode::Released,
            Command::SetCurrentBrake(i) => EscMode::Brake(i.abs()),
            Command::SetRpm(e) if f64::from(e).abs() < self.cfg.erpm_min => EscMode::Released,
            Command::SetRpm(e) => EscMode::Rpm(f64::from(e)),
        };
        self.last_control_command = Some(cmd);
        if now_s < self.estop_until_s {
            return;
        }
        if self.fault != FaultCode::None {
            let may_clear = mode == EscMode::Released
                && now_s - self.fault_at_s >= self.cfg.fault_stop_s
                && self.condition(bench).is_none();
            if may_clear {
                self.fault = FaultCode::None;
            }
            return;
        }
        if !matches!(mode, EscMode::Rpm(_)) || !matches!(self.mode, EscMode::Rpm(_)) {
            self.speed_integral_a = 0.0;
        }
        self.mode = mode;
    }

    fn release(&mut self) {
        self.mode = EscMode::Released;
        self.speed_integral_a = 0.0;
    }

    fn fw_version(&self) -> FwVersion {
        FwVersion {
            major: self.cfg.fw_major,
            minor: self.cfg.fw_minor,
            hw_name: self.cfg.hw_name.clone(),
            uuid: self.cfg.uuid,
            pairing_done: false,
            test_version: 0,
            hw_type: 0,
            custom_config_num: 0,
            has_phase_filters: false,
            qml_hw: 0,
            qml_app: 0,
            nrf_flags: 0,
            fw_name: String::new(),
            hw_crc: 0,
        }
    }

    /// The fault condition the bench is in right now, if any.
    fn condition(&self, bench: &Bench) -> Option<FaultCode> {
        let c = &self.cfg;
        let driving = self.mode != EscMode::Released;
        if bench.motor_current_a().abs() > c.abs_current_max_a {
            Some(FaultCode::AbsOverCurrent)
        } else if bench.bus_voltage_v() > c.v_in_max_v {
            Some(FaultCode::OverVoltage)
        } else if driving && bench.bus_voltage_v() < c.v_in_min_v {
            Some(FaultCode::UnderVoltage)
        } else if bench.esc_temperature_c() > c.temp_fet_max_c {
            Some(FaultCode::OverTempFet)
        } else if bench.motor_temperature_c() > c.temp_motor_max_c {
            Some(FaultCode::OverTempMotor)
        } else {
            None
        }
    }

    /// The drive for the next physics step of `dt` s starting at `now_s`.
    pub fn control(&mut self, now_s: f64, dt: f64, bench: &Bench) -> Drive {
        if now_s - self.last_control_s > self.cfg.timeout_s {
            if !self.has_timeout {
                self.release();
            }
            self.has_timeout = true;
        }
        if now_s < self.estop_until_s || self.fault != FaultCode::None {
            self.release();
        }
        let p = &self.motor;
        let v_bus = bench.bus_voltage_v();
        let omega = bench.omega();
        let i_max = self.cfg.motor_current_max_a;
        let u_max = self.cfg.duty_max * v_bus;
        let emf = p.k_e * omega;
        // Current loop: feed-forward of the steady voltage plus a proportional term that
        // doubles the electrical bandwidth; saturates at the modulator's limit.
        let current_loop = |target: f64| {
            let target = target.clamp(-i_max, i_max);
            let u = p.r_a * target + emf + p.r_a * (target - bench.motor_current_a());
            u.clamp(-u_max, u_max)
        };
        let u = match self.mode {
            EscMode::Released => {
                self.duty_now = 0.0;
                return Drive::Released;
            }
            EscMode::Duty(d) => {
                let u = d * v_bus;
                let (lo, hi) = (emf - p.r_a * i_max, emf + p.r_a * i_max);
                u.clamp(lo.min(hi), hi.max(lo)).clamp(-u_max, u_max)
            }
            EscMode::Current(i) => current_loop(i),
            EscMode::Brake(i) => current_loop(-i * (omega / 10.0).clamp(-1.0, 1.0)),
            EscMode::Rpm(erpm) => {
                let target = identify::units::rpm_to_rad_s(erpm / f64::from(p.pole_pairs));
                let kp = p.j * self.cfg.speed_bandwidth_rad_s / p.k_t;
                let ki = kp * self.cfg.speed_bandwidth_rad_s / 4.0;
                let e = target - omega;
                self.speed_integral_a = (self.speed_integral_a + ki * e * dt).clamp(-i_max, i_max);
                current_loop(kp * e + self.speed_integral_a)
            }
        };
        self.duty_now = if v_bus > 1e-3 { u / v_bus } else { 0.0 };
        Drive::Voltage(u)
    }

    /// Books one physics step of `dt` s that ended at `now_s`: averages, charge, energy and
    /// fault detection.
    pub fn observe(&mut self, now_s: f64, dt: f64, bench: &Bench) {
        let i = bench.motor_current_a();
        let i_in = bench.input_current_a();
        let v_bus = bench.bus_voltage_v();
        let (vd, vq) = self.dq_voltages(bench);
        let a = &mut self.avg;
        a.motor_a += i;
        a.input_a += i_in;
        a.iq_a += i;
        a.vd_v += vd;
        a.vq_v += vq;
        a.n += 1;
        let ah = i_in * dt / 3600.0;
        let wh = ah * v_bus;
        if ah >= 0.0 {
            self.amp_hours += ah;
            self.watt_hours += wh;
        } else {
            self.amp_hours_charged -= ah;
            self.watt_hours_charged -= wh;
        }
        if self.fault == FaultCode::None
            && let Some(code) = self.condition(bench)
        {
            self.fault = code;
            self.fault_at_s = now_s;
            self.release();
        }
    }

    fn dq_voltages(&self, bench: &Bench) -> (f64, f64) {
        if self.mode == EscMode::Released {
            return (0.0, 0.0);
        }
        let omega_e = bench.omega() * f64::from(self.motor.pole_pairs);
        (
            -omega_e * self.motor.l_a * bench.motor_current_a(),
            bench.armature_voltage_v(),
        )
    }

    /// The realtime values now, without resetting the averages.
    pub fn peek_values(&self, bench: &Bench) -> Values {
        let pp = f64::from(self.motor.pole_pairs);
        let a = &self.avg;
        let (vd, vq) = self.dq_voltages(bench);
        let i = bench.motor_current_a();
        let mean = |sum: f64, now: f64| if a.n > 0 { sum / a.n as f64 } else { now };
        let steps_per_rev = 6.0 * pp;
        let angle = bench.angle_rev();
        Values {
            temp_fet_c: bench.esc_temperature_c(),
            temp_motor_c: bench.motor_temperature_c(),
            avg_motor_current_a: mean(a.motor_a, i),
            avg_input_current_a: mean(a.input_a, bench.input_current_a()),
            avg_id_a: mean(a.id_a, 0.0),
            avg_iq_a: mean(a.iq_a, i),
            duty: self.duty_now,
            erpm: (bench.speed_rpm() * pp) as i32,
            v_in_v: bench.bus_voltage_v(),
            amp_hours: self.amp_hours,
            amp_hours_charged: self.amp_hours_charged,
            watt_hours: self.watt_hours,
            watt_hours_charged: self.watt_hours_charged,
            tachometer: (angle * steps_per_rev).floor() as i32,
            tachometer_abs: (bench.abs_angle_rev() * steps_per_rev).floor() as i32,
            fault: self.fault,
            pid_pos_deg: angle.rem_euclid(1.0) * 360.0,
            controller_id: self.cfg.controller_id,
            temp_mos_c: [bench.esc_temperature_c(); 3],
            avg_vd_v: mean(a.vd_v, vd),
            avg_vq_v: mean(a.vq_v, vq),
            has_timeout: self.has_timeout,
            kill_sw_active: false,
            present: fields::ALL,
        }
    }

    /// The realtime values, resetting the averages whose fields `mask` carries (as the
    /// firmware does on every read).
    pub fn read_values(&mut self, bench: &Bench, mask: u32) -> Values {
        let v = self.peek_values(bench);
        let averaged = fields::AVG_MOTOR_CURRENT
            | fields::AVG_INPUT_CURRENT
            | fields::AVG_ID
            | fields::AVG_IQ
            | fields::AVG_VD
            | fields::AVG_VQ;
        if mask & averaged != 0 {
            self.avg = Averages::default();
        }
        v
    }
}
