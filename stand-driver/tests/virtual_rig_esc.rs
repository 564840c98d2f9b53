//! The virtual VESC, driven over its wire protocol in simulated time: what a host sees
//! when it commands duty, current or speed, goes silent, reads averages or over-loads it.

use identify::units::{rad_s_to_rpm, rpm_to_rad_s};
use stand_driver::protocol::vesc::{
    Command, FaultCode, FrameDecoder, Reply, Values, decode_reply, encode_command, fields,
};
use stand_driver::sim::{EscMode, Rig, RigConfig};

/// A host on the ESC link, in simulated time.
struct Host {
    rig: Rig,
    decoder: FrameDecoder,
    replies: Vec<Reply>,
}

impl Host {
    fn new(rig: Rig) -> Self {
        Self {
            rig,
            decoder: FrameDecoder::new(),
            replies: Vec::new(),
        }
    }

    fn preset(name: &str) -> Self {
        Self::new(Rig::preset(name, 7).expect("preset"))
    }

    fn send(&mut self, cmd: Command) {
        let mut frame = Vec::new();
        encode_command(&cmd, &mut frame);
        let mut out = Vec::new();
        let now = self.rig.time_s();
        self.rig.feed_esc(now, &frame, &mut out);
        self.decoder.push(&out);
        while let Some(payload) = self.decoder.next_frame() {
            self.replies
                .push(decode_reply(payload).expect("the ESC's reply decodes"));
        }
    }

    fn values(&mut self) -> Values {
        self.send(Command::GetValues);
        match self.replies.pop() {
            Some(Reply::Values(v)) => v,
            other => panic!("expected a GET_VALUES reply, got {other:?}"),
        }
    }

    fn selective(&mut self, mask: u32) -> Values {
        self.send(Command::GetValuesSelective { mask });
        match self.replies.pop() {
            Some(Reply::ValuesSelective { mask: m, values }) => {
                assert_eq!(m, mask);
                values
            }
            other => panic!("expected a selective reply, got {other:?}"),
        }
    }

    /// Runs for `duration` s, sending `keepalive` every 0.1 s if given.
    fn run(&mut self, duration: f64, keepalive: Option<Command>) {
        let end = self.rig.time_s() + duration;
        while self.rig.time_s() + 0.1 <= end + 1e-9 {
            self.rig.advance(0.1);
            if let Some(cmd) = keepalive {
                self.send(cmd);
            }
        }
        self.rig.advance_to(end);
    }
}

#[test]
fn duty_sets_the_armature_voltage_and_the_speed_settles_where_the_model_says() {
    let mut host = Host::preset("15x8");
    host.send(Command::SetDuty(0.5));
    host.run(3.0, Some(Command::Alive));
    // The first read averages over the spin-up; the second over the last 0.5 s.
    host.values();
    host.run(0.5, Some(Command::Alive));
    let v = host.values();
    let truth = host.rig.truth();
    let motor = &host.rig.config().bench.motor;
    let k_q = truth.k_q_nm_per_rad_s2;
    // U_a = duty × V_bus, with the bus sagged by the battery's resistance.
    let (omega, current) = motor.steady_state(0.5 * v.v_in_v, k_q);
    let rpm = f64::from(v.erpm) / f64::from(truth.pole_pairs);
    assert!(
        (rpm - rad_s_to_rpm(omega)).abs() / rad_s_to_rpm(omega) < 0.005,
        "{rpm} r/min vs model {}",
        rad_s_to_rpm(omega)
    );
    assert!((v.avg_motor_current_a - current).abs() < 0.03 * current + 0.2);
    assert!((v.duty - 0.5).abs() < 1e-3, "duty {}", v.duty);
    assert!(v.v_in_v < truth.bus_voltage_v, "the bus sags under load");
    // Input current = duty × motor current (power balance of an ideal bridge).
    assert!((v.avg_input_current_a - 0.5 * v.avg_motor_current_a).abs() < 0.1);
    // True thrust at that speed is C_th n².
    let thrust = host.rig.bench().thrust_n();
    let n = host.rig.bench().speed_rpm();
    assert!((thrust - truth.c_th_n_per_rpm2 * n * n).abs() < 1e-9 * thrust);
    assert_eq!(v.fault, FaultCode::None);
    assert!(!v.has_timeout);
}

#[test]
fn erpm_is_rpm_times_pole_pairs_and_the_tachometer_counts_six_steps_per_pole_pair() {
    let mut host = Host::preset("21x10");
    host.send(Command::SetDuty(0.4));
    host.run(2.0, Some(Command::Alive));
    let pp = f64::from(host.rig.truth().pole_pairs);
    let v = host.values();
    let rpm = host.rig.bench().speed_rpm();
    assert!(
        (f64::from(v.erpm) - rpm * pp).abs() <= 1.0,
        "{} vs {}",
        v.erpm,
        rpm * pp
    );
    let revs = host.rig.bench().angle_rev();
    assert!(revs > 10.0);
    assert!((f64::from(v.tachometer) - revs * 6.0 * pp).abs() <= 1.0);
    assert_eq!(v.tachometer, v.tachometer_abs, "it only turned forwards");
    assert!(v.amp_hours > 0.0 && v.watt_hours > v.amp_hours * 30.0);
}

#[test]
fn silence_for_one_second_releases_the_motor_and_reports_has_timeout() {
    let mut host = Host::preset("15x8");
    host.send(Command::SetDuty(0.3));
    // GET_VALUES does not feed the timeout.
    for _ in 0..9 {
        host.rig.advance(0.1);
        let v = host.values();
        assert!(!v.has_timeout);
    }
    assert!(matches!(host.rig.esc().mode(), EscMode::Duty(_)));
    let spinning = host.rig.bench().omega();
    host.run(0.3, Some(Command::GetValues));
    let v = host.values();
    assert!(v.has_timeout, "1.2 s of polling without a control command");
    assert_eq!(host.rig.esc().mode(), EscMode::Released);
    assert_eq!(host.rig.bench().motor_current_a(), 0.0);
    assert!(host.rig.bench().omega() < spinning, "the rotor coasts down");
    // The next control command clears the flag and drives again.
    host.send(Command::SetDuty(0.3));
    host.rig.advance(0.05);
    let v = host.values();
    assert!(!v.has_timeout);
    assert!(v.avg_motor_current_a > 1.0);
}

#[test]
fn alive_every_tenth_of_a_second_keeps_the_motor_driven() {
    let mut host = Host::preset("15x8");
    host.send(Command::SetDuty(0.3));
    host.run(3.0, Some(Command::Alive));
    let v = host.values();
    assert!(!v.has_timeout);
    assert!(matches!(host.rig.esc().mode(), EscMode::Duty(_)));
    assert!(v.erpm > 10_000);
}

#[test]
fn averages_reset_on_every_read() {
    let mut host = Host::preset("15x8");
    host.send(Command::SetDuty(0.6));
    // The first 0.3 s include the inrush of the spin-up.
    host.run(0.3, None);
    let first = host.values();
    host.run(2.0, Some(Command::Alive));
    host.values();
    host.run(0.5, Some(Command::Alive));
    let settled_current = host.rig.bench().motor_current_a();
    // Reading only the motor current resets it too.
    let second = host.selective(fields::AVG_MOTOR_CURRENT);
    assert!(second.has(fields::AVG_MOTOR_CURRENT) && !second.has(fields::ERPM));
    assert!(
        first.avg_motor_current_a > 1.5 * second.avg_motor_current_a,
        "{} then {}",
        first.avg_motor_current_a,
        second.avg_motor_current_a
    );
    // The last window holds only the last 0.5 s, settled.
    assert!(
        (second.avg_motor_current_a - settled_current).abs() < 0.15 * settled_current,
        "{} vs {settled_current}",
        second.avg_motor_current_a
    );
    // Two pollers: an immediate second read sees only what happened since the first.
    host.rig.advance(0.01);
    let third = host.values();
    assert!((third.avg_motor_current_a - settled_current).abs() < 0.05 * settled_current);
    // Reading without the averaged fields leaves the sums alone.
    host.rig.advance(0.2);
    let rpm_only = host.selective(fields::ERPM | fields::V_IN);
    assert!(rpm_only.erpm > 0 && rpm_only.v_in_v > 10.0);
}

#[test]
fn over_current_latches_a_fault_and_releases_the_motor() {
    let mut cfg = RigConfig::preset("15x8", 3).expect("preset");
    // No current limiting: a hard duty step from rest draws U / R_a ≫ the absolute maximum.
    cfg.esc.motor_current_max_a = 1e6;
    let abs_max = cfg.esc.abs_current_max_a;
    let mut host = Host::new(Rig::new(cfg));
    host.send(Command::SetDuty(0.9));
    host.rig.advance(0.01);
    let v = host.values();
    assert_eq!(v.fault, FaultCode::AbsOverCurrent);
    assert_eq!(host.rig.esc().mode(), EscMode::Released);
    assert_eq!(host.rig.bench().motor_current_a(), 0.0);
    // Latched: a new set-point is ignored.
    host.send(Command::SetDuty(0.2));
    host.rig.advance(0.1);
    assert_eq!(host.values().fault, FaultCode::AbsOverCurrent);
    assert_eq!(host.rig.esc().mode(), EscMode::Released);
    // A zero set-point after the fault-stop time, with the condition gone, clears it.
    host.run(0.5, Some(Command::Alive));
    host.send(Command::SetCurrent(0.0));
    assert_eq!(host.values().fault, FaultCode::None);
    host.send(Command::SetDuty(0.2));
    host.rig.advance(0.2);
    assert!(host.rig.bench().motor_current_a().abs() < abs_max);
    assert!(matches!(host.rig.esc().mode(), EscMode::Duty(_)));
}

#[test]
fn the_current_limit_holds_a_duty_step_below_the_fault_threshold() {
    let mut host = Host::preset("15x8");
    let limit = host.rig.config().esc.motor_current_max_a;
    host.send(Command::SetDuty(0.9));
    let mut peak: f64 = 0.0;
    for _ in 0..500 {
        host.rig.advance(0.001);
        peak = peak.max(host.rig.bench().motor_current_a().abs());
    }
    assert!(peak <= limit * 1.05, "peak {peak} A, limit {limit} A");
    assert_eq!(host.values().fault, FaultCode::None);
}

#[test]
fn set_current_and_set_rpm_are_closed_loops_inside_the_esc() {
    let mut host = Host::preset("15x8");
    host.send(Command::SetCurrent(10.0));
    host.run(0.05, None);
    let i = host.rig.bench().motor_current_a();
    assert!((i - 10.0).abs() < 0.3, "current loop: {i} A");
    let pp = host.rig.truth().pole_pairs;
    let target_rpm = 5000.0;
    host.send(Command::SetRpm((target_rpm * f64::from(pp)) as i32));
    host.run(
        2.0,
        Some(Command::SetRpm((target_rpm * f64::from(pp)) as i32)),
    );
    let rpm = host.rig.bench().speed_rpm();
    assert!(
        (rpm - target_rpm).abs() < 0.005 * target_rpm,
        "speed loop: {rpm} r/min"
    );
    // Braking slows it down faster than coasting and regenerates.
    let mut coast = Host::new(host.rig.clone());
    coast.send(Command::SetCurrent(0.0));
    coast.run(0.3, Some(Command::Alive));
    host.send(Command::SetCurrentBrake(20.0));
    host.run(0.3, Some(Command::SetCurrentBrake(20.0)));
    assert!(host.rig.bench().omega() < coast.rig.bench().omega());
    assert!(host.values().amp_hours_charged > 0.0);
    assert!(host.rig.bench().omega() < rpm_to_rad_s(target_rpm));
}

#[test]
fn fw_version_reports_6_5() {
    let mut host = Host::preset("15x8");
    host.send(Command::FwVersion);
    match host.replies.pop() {
        Some(Reply::FwVersion(fw)) => {
            assert_eq!((fw.major, fw.minor), (6, 5));
            assert!(!fw.hw_name.is_empty());
        }
        other => panic!("expected FW_VERSION, got {other:?}"),
    }
}

#[test]
fn motor_estop_releases_and_ignores_set_points_for_its_duration() {
    let mut host = Host::preset("15x8");
    host.send(Command::SetDuty(0.3));
    host.run(0.5, Some(Command::Alive));
    host.send(Command::MotorEstop { ms: 300 });
    host.send(Command::SetDuty(0.3));
    host.rig.advance(0.2);
    assert_eq!(host.rig.esc().mode(), EscMode::Released);
    host.rig.advance(0.2);
    host.send(Command::SetDuty(0.3));
    assert!(matches!(host.rig.esc().mode(), EscMode::Duty(_)));
}

#[test]
fn get_values_reply_is_the_74_byte_firmware_6_layout_and_the_vesc_crate_decodes_it() {
    let mut host = Host::preset("15x8");
    host.send(Command::SetDuty(0.4));
    host.run(1.0, Some(Command::Alive));
    let mut frame = Vec::new();
    encode_command(&Command::GetValues, &mut frame);
    let mut out = Vec::new();
    let now = host.rig.time_s();
    host.rig.feed_esc(now, &frame, &mut out);
    // 0x02, length, 74-byte payload, CRC (2), 0x03.
    assert_eq!(out.len(), 79);
    assert_eq!(out[1], 74);
    let truth_rpm = host.rig.bench().speed_rpm();
    let (used, reply) = vesc::decode(&out).expect("the vesc crate decodes the reply");
    assert_eq!(used, out.len());
    let vesc::CommandReply::GetValues(v) = reply else {
        panic!("not a GET_VALUES reply: {reply:?}");
    };
    let pp = host.rig.truth().pole_pairs as f32;
    assert!(
        (v.rpm / pp - truth_rpm as f32).abs() < 1.0,
        "{} vs {truth_rpm}",
        v.rpm / pp
    );
    assert!(v.voltage_in > 20.0 && v.voltage_in < 22.3);
    assert!((v.duty_cycle - 0.4).abs() < 0.002);
    assert_eq!(v.fault_code, vesc::FaultCode::None);
    assert_eq!(v.status & 1, 0);
}
