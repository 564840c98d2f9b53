//! ESC → host replies: firmware version and realtime values (full and selective).

use super::DecodeError;
use super::command::id;
use super::fault::FaultCode;
use super::framing::encode_frame_with;
use super::wire::{Reader, put_c_string, put_f16, put_f32};

/// Bit numbers of the GET_VALUES fields, as used by GET_VALUES_SELECTIVE masks and by
/// [`Values::present`].
pub mod fields {
    /// temp_fet, i16 /10 °C.
    pub const TEMP_FET: u32 = 1 << 0;
    /// temp_motor, i16 /10 °C.
    pub const TEMP_MOTOR: u32 = 1 << 1;
    /// avg_motor_current, i32 /100 A.
    pub const AVG_MOTOR_CURRENT: u32 = 1 << 2;
    /// avg_input_current, i32 /100 A.
    pub const AVG_INPUT_CURRENT: u32 = 1 << 3;
    /// avg_id, i32 /100 A.
    pub const AVG_ID: u32 = 1 << 4;
    /// avg_iq, i32 /100 A.
    pub const AVG_IQ: u32 = 1 << 5;
    /// duty_now, i16 /1000.
    pub const DUTY: u32 = 1 << 6;
    /// rpm (electrical), i32.
    pub const ERPM: u32 = 1 << 7;
    /// v_in, i16 /10 V.
    pub const V_IN: u32 = 1 << 8;
    /// amp_hours, i32 /1e4 Ah.
    pub const AMP_HOURS: u32 = 1 << 9;
    /// amp_hours_charged, i32 /1e4 Ah.
    pub const AMP_HOURS_CHARGED: u32 = 1 << 10;
    /// watt_hours, i32 /1e4 Wh.
    pub const WATT_HOURS: u32 = 1 << 11;
    /// watt_hours_charged, i32 /1e4 Wh.
    pub const WATT_HOURS_CHARGED: u32 = 1 << 12;
    /// tachometer, i32 steps.
    pub const TACHOMETER: u32 = 1 << 13;
    /// tachometer_abs, i32 steps.
    pub const TACHOMETER_ABS: u32 = 1 << 14;
    /// fault code, u8.
    pub const FAULT: u32 = 1 << 15;
    /// pid_pos_now, i32 /1e6 °.
    pub const PID_POS: u32 = 1 << 16;
    /// controller_id, u8.
    pub const CONTROLLER_ID: u32 = 1 << 17;
    /// temp_mos1..3, 3 × i16 /10 °C.
    pub const TEMP_MOS: u32 = 1 << 18;
    /// avg_vd, i32 /1000 V.
    pub const AVG_VD: u32 = 1 << 19;
    /// avg_vq, i32 /1000 V.
    pub const AVG_VQ: u32 = 1 << 20;
    /// status byte (has_timeout, kill_sw_active), u8.
    pub const STATUS: u32 = 1 << 21;
    /// Number of defined fields.
    pub const COUNT: u32 = 22;
    /// Every field: the firmware 6.x/7.x GET_VALUES reply (74-byte payload).
    pub const ALL: u32 = (1 << COUNT) - 1;
    /// The firmware 5.x GET_VALUES reply (73 bytes: no status byte).
    pub const FW5: u32 = ALL & !STATUS;
    /// The firmware 3.x GET_VALUES reply (65 bytes: ends after temp_mos1..3).
    pub const FW3: u32 = (1 << 19) - 1;
    /// Bytes each field occupies on the wire, indexed by bit number.
    pub const SIZES: [usize; COUNT as usize] = [
        2, 2, 4, 4, 4, 4, 2, 4, 2, 4, 4, 4, 4, 4, 4, 1, 4, 1, 6, 4, 4, 1,
    ];

    /// Payload length (id byte included) of a GET_VALUES reply carrying exactly `mask`.
    pub fn payload_len(mask: u32) -> usize {
        1 + SIZES
            .iter()
            .enumerate()
            .filter(|(bit, _)| mask & (1 << bit) != 0)
            .map(|(_, size)| size)
            .sum::<usize>()
    }
}

/// Realtime values of GET_VALUES / GET_VALUES_SELECTIVE, in SI (plus the firmware's ERPM,
/// Ah, Wh and tachometer steps, named with their unit).
///
/// Fields the reply did not carry (older firmware, or not selected in the mask) hold 0 /
/// `false` / [`FaultCode::None`]; [`Values::present`] says which ones are real. The
/// `Default` value has every field present (a firmware 6.x/7.x reply of zeros).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Values {
    /// MOSFET temperature (filtered), °C.
    pub temp_fet_c: f64,
    /// Motor temperature (filtered), °C.
    pub temp_motor_c: f64,
    /// Motor (phase) current averaged since the last read, A.
    pub avg_motor_current_a: f64,
    /// Input (battery) current averaged since the last read, A.
    pub avg_input_current_a: f64,
    /// d-axis current averaged since the last read, A.
    pub avg_id_a: f64,
    /// q-axis current averaged since the last read, A.
    pub avg_iq_a: f64,
    /// Duty cycle, −1..1.
    pub duty: f64,
    /// Electrical speed, ERPM (mechanical r/min = ERPM / pole pairs).
    pub erpm: i32,
    /// Input voltage, V.
    pub v_in_v: f64,
    /// Charge drawn, Ah.
    pub amp_hours: f64,
    /// Charge regenerated, Ah.
    pub amp_hours_charged: f64,
    /// Energy drawn, Wh.
    pub watt_hours: f64,
    /// Energy regenerated, Wh.
    pub watt_hours_charged: f64,
    /// Tachometer, steps (6 × pole pairs per revolution).
    pub tachometer: i32,
    /// Absolute tachometer, steps.
    pub tachometer_abs: i32,
    /// Active fault.
    pub fault: FaultCode,
    /// Position PID angle, degrees.
    pub pid_pos_deg: f64,
    /// CAN controller id.
    pub controller_id: u8,
    /// The three MOSFET temperatures, °C.
    pub temp_mos_c: [f64; 3],
    /// d-axis voltage averaged since the last read, V.
    pub avg_vd_v: f64,
    /// q-axis voltage averaged since the last read, V.
    pub avg_vq_v: f64,
    /// The ESC's own timeout has expired (status bit 0).
    pub has_timeout: bool,
    /// The kill switch is active (status bit 1).
    pub kill_sw_active: bool,
    /// Which fields the reply carried, bit numbering of [`fields`].
    pub present: u32,
}

impl Default for Values {
    fn default() -> Self {
        Values {
            temp_fet_c: 0.0,
            temp_motor_c: 0.0,
            avg_motor_current_a: 0.0,
            avg_input_current_a: 0.0,
            avg_id_a: 0.0,
            avg_iq_a: 0.0,
            duty: 0.0,
            erpm: 0,
            v_in_v: 0.0,
            amp_hours: 0.0,
            amp_hours_charged: 0.0,
            watt_hours: 0.0,
            watt_hours_charged: 0.0,
            tachometer: 0,
            tachometer_abs: 0,
            fault: FaultCode::None,
            pid_pos_deg: 0.0,
            controller_id: 0,
            temp_mos_c: [0.0; 3],
            avg_vd_v: 0.0,
            avg_vq_v: 0.0,
            has_timeout: false,
            kill_sw_active: false,
            present: fields::ALL,
        }
    }
}

impl Values {
    /// Whether every field in `mask` (bits of [`fields`]) was carried by the reply.
    pub fn has(&self, mask: u32) -> bool {
        self.present & mask == mask
    }

    /// The status byte (bit 0 has_timeout, bit 1 kill_sw_active).
    pub fn status_byte(&self) -> u8 {
        u8::from(self.has_timeout) | (u8::from(self.kill_sw_active) << 1)
    }

    /// This value with only the fields of `mask` kept (others zeroed), as a reply carrying
    /// `mask` would decode.
    pub fn masked(&self, mask: u32) -> Values {
        let mut out = Values {
            present: 0,
            ..Values::default()
        };
        let mut buf = Vec::with_capacity(fields::payload_len(mask));
        for bit in 0..fields::COUNT {
            if mask & (1 << bit) != 0 {
                buf.clear();
                put_field(bit, self, &mut buf);
                // Cannot fail: the buffer holds exactly this field.
                let _ = get_field(bit, &mut out, &mut Reader::new(&buf));
            }
        }
        out
    }
}

fn put_field(bit: u32, v: &Values, out: &mut Vec<u8>) {
    match bit {
        0 => put_f16(out, v.temp_fet_c, 10.0),
        1 => put_f16(out, v.temp_motor_c, 10.0),
        2 => put_f32(out, v.avg_motor_current_a, 100.0),
        3 => put_f32(out, v.avg_input_current_a, 100.0),
        4 => put_f32(out, v.avg_id_a, 100.0),
        5 => put_f32(out, v.avg_iq_a, 100.0),
        6 => put_f16(out, v.duty, 1000.0),
        7 => out.extend_from_slice(&v.erpm.to_be_bytes()),
        8 => put_f16(out, v.v_in_v, 10.0),
        9 => put_f32(out, v.amp_hours, 1e4),
        10 => put_f32(out, v.amp_hours_charged, 1e4),
        11 => put_f32(out, v.watt_hours, 1e4),
        12 => put_f32(out, v.watt_hours_charged, 1e4),
        13 => out.extend_from_slice(&v.tachometer.to_be_bytes()),
        14 => out.extend_from_slice(&v.tachometer_abs.to_be_bytes()),
        15 => out.push(v.fault.to_u8()),
        16 => put_f32(out, v.pid_pos_deg, 1e6),
        17 => out.push(v.controller_id),
        18 => v.temp_mos_c.iter().for_each(|&t| put_f16(out, t, 10.0)),
        19 => put_f32(out, v.avg_vd_v, 1000.0),
        20 => put_f32(out, v.avg_vq_v, 1000.0),
        21 => out.push(v.status_byte()),
        _ => {}
    }
}

fn get_field(bit: u32, v: &mut Values, r: &mut Reader<'_>) -> Result<(), DecodeError> {
    match bit {
        0 => v.temp_fet_c = r.f16("temp_fet", 10.0)?,
        1 => v.temp_motor_c = r.f16("temp_motor", 10.0)?,
        2 => v.avg_motor_current_a = r.f32("avg_motor_current", 100.0)?,
        3 => v.avg_input_current_a = r.f32("avg_input_current", 100.0)?,
        4 => v.avg_id_a = r.f32("avg_id", 100.0)?,
        5 => v.avg_iq_a = r.f32("avg_iq", 100.0)?,
        6 => v.duty = r.f16("duty_now", 1000.0)?,
        7 => v.erpm = r.i32("rpm")?,
        8 => v.v_in_v = r.f16("v_in", 10.0)?,
        9 => v.amp_hours = r.f32("amp_hours", 1e4)?,
        10 => v.amp_hours_charged = r.f32("amp_hours_charged", 1e4)?,
        11 => v.watt_hours = r.f32("watt_hours", 1e4)?,
        12 => v.watt_hours_charged = r.f32("watt_hours_charged", 1e4)?,
        13 => v.tachometer = r.i32("tachometer")?,
        14 => v.tachometer_abs = r.i32("tachometer_abs")?,
        15 => v.fault = FaultCode::from_u8(r.u8("fault_code")?),
        16 => v.pid_pos_deg = r.f32("pid_pos_now", 1e6)?,
        17 => v.controller_id = r.u8("controller_id")?,
        18 => {
            // One field of three i16: all or nothing.
            let b: [u8; 6] = r.array("temp_mos1..3")?;
            v.temp_mos_c = [
                f64::from(i16::from_be_bytes([b[0], b[1]])) / 10.0,
                f64::from(i16::from_be_bytes([b[2], b[3]])) / 10.0,
                f64::from(i16::from_be_bytes([b[4], b[5]])) / 10.0,
            ];
        }
        19 => v.avg_vd_v = r.f32("avg_vd", 1000.0)?,
        20 => v.avg_vq_v = r.f32("avg_vq", 1000.0)?,
        21 => {
            let s = r.u8("status")?;
            v.has_timeout = s & 1 != 0;
            v.kill_sw_active = s & 2 != 0;
        }
        _ => return Ok(()),
    }
    v.present |= 1 << bit;
    Ok(())
}

/// Firmware version reply (COMM_FW_VERSION).
///
/// Older firmware sends fewer trailing fields; absent ones decode as 0 / `false` / empty.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct FwVersion {
    /// Firmware major version.
    pub major: u8,
    /// Firmware minor version.
    pub minor: u8,
    /// Hardware name (at most 64 bytes are encoded).
    pub hw_name: String,
    /// STM32 unique id.
    pub uuid: [u8; 12],
    /// VESC Tool pairing done.
    pub pairing_done: bool,
    /// Test (beta) build number, 0 for releases.
    pub test_version: u8,
    /// Hardware type (0 VESC, 1 VESC BMS, 2 custom module).
    pub hw_type: u8,
    /// Custom configuration count.
    pub custom_config_num: u8,
    /// The hardware has phase filters.
    pub has_phase_filters: bool,
    /// QML hardware flags.
    pub qml_hw: u8,
    /// QML app flags.
    pub qml_app: u8,
    /// NRF flags.
    pub nrf_flags: u8,
    /// Firmware name (at most 64 bytes are encoded).
    pub fw_name: String,
    /// Hardware configuration CRC.
    pub hw_crc: u32,
}

/// Longest string [`encode_reply`] writes for `hw_name` / `fw_name`, bytes.
pub const MAX_NAME_LEN: usize = 64;

/// A reply from the ESC.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// COMM_FW_VERSION reply.
    FwVersion(FwVersion),
    /// COMM_GET_VALUES reply. Encoded as the fields of `present` in bit order, stopping at the
    /// first absent one, so `present = fields::FW5` gives a firmware 5.x 73-byte reply.
    Values(Values),
    /// COMM_GET_VALUES_SELECTIVE reply: the mask, then the masked fields in bit order.
    ValuesSelective {
        /// The mask echoed by the ESC.
        mask: u32,
        /// The values; on decoding, `present = mask` (known bits only).
        values: Values,
    },
}

impl Reply {
    /// Appends the payload (id first, no framing) to `out`.
    pub fn encode_payload(&self, out: &mut Vec<u8>) {
        match self {
            Reply::FwVersion(fw) => {
                out.push(id::FW_VERSION);
                out.push(fw.major);
                out.push(fw.minor);
                put_c_string(out, &fw.hw_name, MAX_NAME_LEN);
                out.extend_from_slice(&fw.uuid);
                out.extend_from_slice(&[
                    u8::from(fw.pairing_done),
                    fw.test_version,
                    fw.hw_type,
                    fw.custom_config_num,
                    u8::from(fw.has_phase_filters),
                    fw.qml_hw,
                    fw.qml_app,
                    fw.nrf_flags,
                ]);
                put_c_string(out, &fw.fw_name, MAX_NAME_LEN);
                out.extend_from_slice(&fw.hw_crc.to_be_bytes());
            }
            Reply::Values(v) => {
                out.push(id::GET_VALUES);
                for bit in 0..fields::COUNT {
                    if v.present & (1 << bit) == 0 {
                        break;
                    }
                    put_field(bit, v, out);
                }
            }
            Reply::ValuesSelective { mask, values } => {
                out.push(id::GET_VALUES_SELECTIVE);
                out.extend_from_slice(&mask.to_be_bytes());
                for bit in 0..fields::COUNT {
                    if mask & (1 << bit) != 0 {
                        put_field(bit, values, out);
                    }
                }
            }
        }
    }
}

/// Device side: appends the whole frame for `reply` to `out` (`out` is not cleared).
pub fn encode_reply(reply: &Reply, out: &mut Vec<u8>) {
    encode_frame_with(out, |o| reply.encode_payload(o));
}

/// Host side: parses a frame payload sent by the ESC.
///
/// A GET_VALUES reply may end after any whole field (older firmware sends fewer fields);
/// a field cut in the middle is an error. Bytes after the known fields are ignored (newer
/// firmware appends fields).
pub fn decode_reply(payload: &[u8]) -> Result<Reply, DecodeError> {
    let mut r = Reader::new(payload);
    let id = r.u8("reply id").map_err(|_| DecodeError::Empty)?;
    match id {
        id::GET_VALUES => decode_values(&mut r).map(Reply::Values),
        id::GET_VALUES_SELECTIVE => {
            let mask = r.u32("GET_VALUES_SELECTIVE mask")?;
            let mut values = Values {
                present: 0,
                ..Values::default()
            };
            for bit in 0..fields::COUNT {
                if mask & (1 << bit) != 0 {
                    get_field(bit, &mut values, &mut r)?;
                }
            }
            Ok(Reply::ValuesSelective { mask, values })
        }
        id::FW_VERSION => decode_fw_version(&mut r).map(Reply::FwVersion),
        other => Err(DecodeError::UnknownReply { id: other }),
    }
}

fn decode_values(r: &mut Reader<'_>) -> Result<Values, DecodeError> {
    let mut v = Values {
        present: 0,
        ..Values::default()
    };
    for bit in 0..fields::COUNT {
        if r.remaining() == 0 {
            break;
        }
        get_field(bit, &mut v, r)?;
    }
    Ok(v)
}

fn decode_fw_version(r: &mut Reader<'_>) -> Result<FwVersion, DecodeError> {
    let mut fw = FwVersion {
        major: r.u8("fw major")?,
        minor: r.u8("fw minor")?,
        ..FwVersion::default()
    };
    // Each later field is optional (older firmware) but never cut in half.
    if r.remaining() == 0 {
        return Ok(fw);
    }
    fw.hw_name = r.c_string("hw_name")?;
    if r.remaining() == 0 {
        return Ok(fw);
    }
    fw.uuid = r.array("uuid")?;
    // pairing_done, test_version, hw_type, custom_config_num, has_phase_filters, qml_hw,
    // qml_app, nrf_flags: one byte each.
    let mut bytes = [0u8; 8];
    for b in &mut bytes {
        if r.remaining() == 0 {
            break;
        }
        *b = r.u8("fw version flags")?;
    }
    fw.pairing_done = bytes[0] != 0;
    fw.test_version = bytes[1];
    fw.hw_type = bytes[2];
    fw.custom_config_num = bytes[3];
    fw.has_phase_filters = bytes[4] != 0;
    fw.qml_hw = bytes[5];
    fw.qml_app = bytes[6];
    fw.nrf_flags = bytes[7];
    if r.remaining() == 0 {
        return Ok(fw);
    }
    fw.fw_name = r.c_string("fw_name")?;
    if r.remaining() == 0 {
        return Ok(fw);
    }
    fw.hw_crc = r.u32("hw_crc")?;
    Ok(fw)
}
