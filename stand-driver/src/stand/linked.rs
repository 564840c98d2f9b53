//! [`LinkedStand`]: the [`Stand`] over stand-driver's clients: a rig board (load cells,
//! optical rpm, streamed samples) and optionally a VESC on its own link, real hardware or
//! the in-process [`VirtualRig`] (which speaks the very same bytes).
//!
//! One cycle is pipelined: [`Stand::command`] writes SET_DUTY and the GET_VALUES_SELECTIVE
//! request for the next sample together, and returns; the reply crosses the wire while the
//! owner waits for its next tick, and [`Stand::sample`] collects it (waiting only for what is
//! still on the wire), with the rig-board sample that was newest when the request went out
//! (the board streams on its own; the cycle never waits for it), so that one sample's ESC
//! and board readings are of one instant (stamped a period apart, they made a sweep's step
//! responses look a period early, and J came out 4 % low). A PWM rig gets its throttle from
//! the board instead.
//!
//! At 115200 baud a cycle's bytes are SET_DUTY (10) + the request (10) out and a 19-byte
//! reply back (eRPM, motor current, fault code): ≈ 3.4 ms on the wire for a 4 ms (250 Hz)
//! cycle. The slow quantities ride along in turn: the input voltage every
//! [`VOLTAGE_EVERY`] cycles, the temperatures every [`TEMPERATURE_EVERY`].

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use futures::FutureExt;
use futures::future::BoxFuture;

use super::{Sample, Stand, StandError, StandInfo};
use crate::client::{ClientError, Clients, EscKind, RigClient, VescClient};
use crate::command::Duty;
use crate::protocol::rig::{Channel, RigIdentity, RigSample};
use crate::protocol::vesc::{Values, fields};
use crate::sim::runner::{VirtualRig, VirtualRigConfig};
use crate::sim::truth::TrueParams;
use crate::transport::Address;

/// Poll interval while a reply is awaited within a cycle's grace.
const REPLY_POLL: Duration = Duration::from_micros(50);
/// A board (or an ESC) that has sent nothing for this long is lost.
const BOARD_SILENCE: Duration = Duration::from_millis(500);
/// Fields read from the VESC every cycle: a 19-byte reply, so that SET_DUTY (10 bytes), the
/// request (10) and the reply fit a 4 ms cycle at 115200 baud with room to spare.
const MASK: u32 = fields::ERPM | fields::AVG_MOTOR_CURRENT | fields::FAULT;
/// Every this many cycles the input voltage is read as well (+2 bytes).
pub const VOLTAGE_EVERY: u32 = 5;
/// Every this many cycles the temperatures are read as well (+4 bytes; they change slowly).
pub const TEMPERATURE_EVERY: u32 = 25;

/// The GET_VALUES_SELECTIVE mask of cycle number `cycle`: the slow fields take turns so that
/// no cycle carries both.
fn mask_of(cycle: u32) -> u32 {
    let mut mask = MASK;
    if cycle.is_multiple_of(VOLTAGE_EVERY) {
        mask |= fields::V_IN;
    } else if cycle % TEMPERATURE_EVERY == 1 {
        mask |= fields::TEMP_MOTOR | fields::TEMP_FET;
    }
    mask
}

fn link(e: ClientError) -> StandError {
    StandError::from(e)
}

/// A value of the ESC: NaN (never read yet) is no reading.
fn channel(x: f64) -> Option<f64> {
    (!x.is_nan()).then_some(x)
}

/// A value of the board's channel `c`. A channel its `ID` line says it lacks arrives as `-`
/// (NaN) and is no reading; a fitted channel reading NaN is a broken sensor, passed on for
/// the safety monitor to cut on. Without an `ID` (the in-process virtual board), NaN is
/// no reading.
fn board_channel(board: Option<&RigIdentity>, c: Channel, x: f64) -> Option<f64> {
    match board {
        Some(id) => id.has(c).then_some(x),
        None => channel(x),
    }
}

/// The VESC readings that are not read every cycle, as last read.
#[derive(Debug, Clone, Copy)]
struct SlowReadings {
    voltage_v: f64,
    temperature_c: f64,
}

impl Default for SlowReadings {
    fn default() -> Self {
        Self {
            voltage_v: f64::NAN,
            temperature_c: f64::NAN,
        }
    }
}

impl SlowReadings {
    /// Takes the slow fields a reply with `mask` carries.
    fn take(&mut self, mask: u32, v: &Values) {
        if mask & fields::V_IN != 0 {
            self.voltage_v = v.v_in_v;
        }
        if mask & (fields::TEMP_MOTOR | fields::TEMP_FET) != 0 {
            self.temperature_c = v.temp_motor_c.max(v.temp_fet_c);
        }
    }
}

/// When a request was sent, and the board's newest sample at that moment.
#[derive(Debug, Clone, Copy)]
struct Reading {
    asked: Instant,
    board: Option<RigSample>,
}

/// A rig board plus optional VESC.
pub struct LinkedStand {
    clients: Clients,
    pole_pairs: f64,
    info: StandInfo,
    /// Whether the board's PWM output is armed (THR is refused otherwise).
    board_armed: bool,
    /// Whether a board sample arrived since the last [`Stand::sample`] (PWM rigs).
    board_new: bool,
    board: Option<RigSample>,
    board_at: Instant,
    streaming: bool,
    cycles: u32,
    /// The GET_VALUES_SELECTIVE requests whose replies have not been collected, oldest
    /// first: when each was sent (the time its reply describes; the ESC samples on receipt,
    /// a wire time later: 1.7 ms at 115200 baud, µs in process) and the newest board sample
    /// then, so that a sample's ESC and board readings are of one instant.
    in_flight: VecDeque<Reading>,
    /// The newest VESC reply with its request (reused while its successor is still on the
    /// wire).
    last: Option<(Reading, Values)>,
    slow: SlowReadings,
    /// Keeps the in-process virtual rig running (`None` on hardware).
    virtual_rig: Option<VirtualRig>,
}

impl std::fmt::Debug for LinkedStand {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LinkedStand")
            .field("label", &self.info.label)
            .finish_non_exhaustive()
    }
}

impl LinkedStand {
    /// A stand over `clients` already connected (e.g. links through a test proxy), named
    /// `label`; `pole_pairs` converts the VESC's eRPM.
    pub fn from_clients(clients: Clients, pole_pairs: u32, label: &str) -> Self {
        let info = StandInfo {
            label: label.to_owned(),
            esc_kind: StandInfo::kind_name(clients.kind()),
            ..StandInfo::default()
        };
        Self::new(clients, pole_pairs, info, None)
    }

    fn new(
        clients: Clients,
        pole_pairs: u32,
        info: StandInfo,
        virtual_rig: Option<VirtualRig>,
    ) -> Self {
        Self {
            clients,
            pole_pairs: f64::from(pole_pairs.max(1)),
            info,
            board_armed: false,
            board_new: false,
            board: None,
            board_at: Instant::now(),
            streaming: false,
            cycles: 0,
            in_flight: VecDeque::new(),
            last: None,
            slow: SlowReadings::default(),
            virtual_rig,
        }
    }

    /// The built-in virtual rig with propeller preset `prop` (noise seeded with `seed`),
    /// unpaced (as fast as a USB link). Returns the stand and the rig's true constants.
    pub fn virtual_rig(prop: &str, seed: u64) -> Result<(Self, TrueParams), StandError> {
        let cfg = VirtualRigConfig::preset(prop, seed)
            .map_err(|e| StandError::Link(format!("virtual rig: {e}")))?;
        Self::virtual_rig_with(cfg)
    }

    /// A virtual rig from a full configuration (e.g. links paced at real baud rates).
    pub fn virtual_rig_with(cfg: VirtualRigConfig) -> Result<(Self, TrueParams), StandError> {
        let rig =
            VirtualRig::spawn(cfg).map_err(|e| StandError::Link(format!("virtual rig: {e}")))?;
        let truth = rig.truth();
        let esc = rig
            .connect_esc()
            .map_err(|e| StandError::Link(format!("virtual rig: {e}")))?;
        let board = rig
            .connect_board()
            .map_err(|e| StandError::Link(format!("virtual rig: {e}")))?;
        let clients = Clients::new(RigClient::new(board), Some(VescClient::new(esc)));
        let info = StandInfo {
            label: "virtual".into(),
            esc_kind: StandInfo::kind_name(EscKind::Vesc),
            esc_hardware: Some("thrustlab-virtual".into()),
            esc_firmware: Some("6.05".into()),
            board: Some("thrustlab virtual rig board".into()),
            missing: Vec::new(),
        };
        Ok((Self::new(clients, truth.pole_pairs, info, Some(rig)), truth))
    }

    /// Hardware: the rig board at `rig` and, when given, the VESC at `esc`; `pole_pairs`
    /// converts the VESC's electrical rpm.
    pub async fn open(
        rig: &Address,
        esc: Option<&Address>,
        pole_pairs: u32,
    ) -> Result<Self, StandError> {
        let clients = Clients::open(rig, esc).await.map_err(link)?;
        let label = match esc {
            Some(e) => format!("{rig} + {e}"),
            None => rig.to_string(),
        };
        let info = StandInfo {
            label,
            esc_kind: StandInfo::kind_name(clients.kind()),
            ..StandInfo::default()
        };
        let mut s = Self::new(clients, pole_pairs, info, None);
        s.describe().await;
        // Whatever the motor was doing before we came, it stops now.
        let errors = s.stop_all().await;
        if let Some(e) = errors.into_iter().next() {
            return Err(e);
        }
        Ok(s)
    }

    /// Asks both devices who they are, for [`Stand::info`] (missing answers stay `None`).
    async fn describe(&mut self) {
        let id = self.clients.identify().await;
        self.info.esc_hardware = id.esc_fw.as_ref().map(|f| f.hw_name.clone());
        self.info.esc_firmware = id.esc_fw.map(|f| format!("{}.{:02}", f.major, f.minor));
        self.info.board = id.rig_id;
        self.info.missing = self
            .clients
            .rig
            .board()
            .map(|b| b.missing_notes().into_iter().map(str::to_owned).collect())
            .unwrap_or_default();
    }

    /// [`Stand::stop`].
    async fn stop_all(&mut self) -> Vec<StandError> {
        self.board_armed = false;
        self.in_flight.clear();
        self.clients.stop().await.into_iter().map(link).collect()
    }

    /// Takes every board sample already received, keeping the newest.
    async fn drain_board(&mut self) -> Result<(), StandError> {
        // Polled once without waiting (`next_sample` is cancel-safe). Not a zero timeout:
        // tokio's timer would first wait for its next millisecond tick, which at 250 Hz
        // costs a third of the cycle.
        while let Some(r) = self.clients.rig.next_sample().now_or_never() {
            self.board = Some(r.map_err(link)?);
            self.board_at = Instant::now();
            self.board_new = true;
        }
        if self.board_at.elapsed() > BOARD_SILENCE {
            return Err(StandError::Link(format!(
                "{}: the rig board sent no sample for {} ms",
                self.clients.rig.label(),
                self.board_at.elapsed().as_millis()
            )));
        }
        Ok(())
    }

    async fn start_stream(&mut self) -> Result<(), StandError> {
        if !self.streaming {
            self.clients.rig.start_stream().await.map_err(link)?;
            self.streaming = true;
            self.board_at = Instant::now();
        }
        Ok(())
    }

    /// The newest VESC reply and when it was asked for. Takes every reply that has
    /// arrived; with none new, waits for one until `wait_until`, then goes on with the
    /// previous one (the loop keeps its rate; the sample is a cycle older). A reply two
    /// requests behind is waited for in full: a dead link shows as a timeout.
    async fn esc_values(
        &mut self,
        wait_until: Instant,
    ) -> Result<Option<(Reading, Values, bool)>, StandError> {
        if self.clients.esc.is_none() {
            return Ok(None);
        }
        if self.in_flight.is_empty() {
            // Nothing asked yet (the first cycle, or after a lost reply): ask for everything
            // the slow rotation would bring.
            self.drain_board().await?;
            let asked = Reading {
                asked: Instant::now(),
                board: self.board,
            };
            let mask = MASK | fields::V_IN | fields::TEMP_MOTOR | fields::TEMP_FET;
            let Some(esc) = self.clients.esc.as_mut() else {
                return Ok(None);
            };
            let (m, v) = esc.get_values_selective(mask).await.map_err(link)?;
            self.slow.take(m, &v);
            self.last = Some((asked, v));
            return Ok(Some((asked, v, true)));
        }
        let Some(esc) = self.clients.esc.as_mut() else {
            return Ok(None);
        };
        let mut new = false;
        loop {
            while let Some((m, v)) = esc.try_receive_values_selective().map_err(link)? {
                if let Some(asked) = self.in_flight.pop_front() {
                    self.slow.take(m, &v);
                    self.last = Some((asked, v));
                    new = true;
                }
            }
            if new || self.in_flight.is_empty() || Instant::now() >= wait_until {
                break;
            }
            // The owner has this thread to itself: a short sleep, finer than tokio's timer.
            std::thread::sleep(REPLY_POLL);
        }
        if !new && self.in_flight.len() >= 2 {
            match esc.receive_values_selective().await {
                Ok((m, v)) => {
                    let asked = self.in_flight.pop_front().unwrap_or(Reading {
                        asked: Instant::now(),
                        board: self.board,
                    });
                    self.slow.take(m, &v);
                    self.last = Some((asked, v));
                    new = true;
                }
                Err(e) => {
                    // A lost reply: the next command starts afresh (dropping late answers).
                    self.in_flight.clear();
                    return Err(link(e));
                }
            }
        }
        Ok(self.last.map(|(r, v)| (r, v, new)))
    }

    async fn read(&mut self, grace: Duration) -> Result<Sample, StandError> {
        // The ages count to the cycle, which calls this first thing: to the moment of the
        // call, not of the return, which waits for the reply (up to `grace`) and, on a
        // loaded host, for the scheduler. Counted to the return, a row's time
        // (`cycle − age`) would move back by each read's own wait: jittered, even out of
        // order.
        let called = Instant::now();
        self.start_stream().await?;
        let esc_values = self.esc_values(Instant::now() + grace).await?;
        let now = Instant::now();
        Ok(match esc_values {
            Some((reading, _, _)) if now.duration_since(reading.asked) > BOARD_SILENCE => {
                // Replies stopped while requests still go out (a broken TX or RX wire).
                return Err(StandError::Link(format!(
                    "{}: the ESC has not answered for {} ms",
                    self.info.label,
                    now.duration_since(reading.asked).as_millis()
                )));
            }
            Some((reading, v, fresh)) => {
                // Before the board's first sample its channels are absent, not zero.
                let id = self.clients.rig.board();
                let b = |c: Channel, f: fn(&RigSample) -> f64| {
                    reading
                        .board
                        .as_ref()
                        .and_then(|b| board_channel(id, c, f(b)))
                };
                let erpm = f64::from(v.erpm);
                Sample {
                    thrust_n: b(Channel::Thrust, |b| b.thrust_n),
                    torque_nm: b(Channel::Torque, |b| b.torque_nm),
                    esc_speed_rpm: Some(erpm / self.pole_pairs),
                    erpm: Some(erpm),
                    optical_speed_rpm: b(Channel::Rpm, |b| b.speed_rpm),
                    motor_current_a: Some(v.avg_motor_current_a),
                    // The board's shunt is on the supply side.
                    battery_current_a: b(Channel::Current, |b| b.current_a),
                    voltage_v: channel(self.slow.voltage_v),
                    temperature_c: channel(self.slow.temperature_c),
                    vibration_m_s2: b(Channel::Vibration, |b| b.vibration_m_s2),
                    esc_fault_code: v.fault.to_u8(),
                    age_s: called
                        .saturating_duration_since(reading.asked)
                        .as_secs_f64(),
                    fresh,
                }
            }
            None => {
                self.drain_board().await?;
                let fresh = std::mem::take(&mut self.board_new);
                let id = self.clients.rig.board();
                let b = |c: Channel, f: fn(&RigSample) -> f64| {
                    self.board.as_ref().and_then(|b| board_channel(id, c, f(b)))
                };
                Sample {
                    thrust_n: b(Channel::Thrust, |b| b.thrust_n),
                    torque_nm: b(Channel::Torque, |b| b.torque_nm),
                    esc_speed_rpm: None,
                    erpm: None,
                    optical_speed_rpm: b(Channel::Rpm, |b| b.speed_rpm),
                    motor_current_a: None,
                    battery_current_a: b(Channel::Current, |b| b.current_a),
                    voltage_v: b(Channel::Voltage, |b| b.voltage_v),
                    temperature_c: b(Channel::Temperature, |b| b.temperature_c),
                    vibration_m_s2: b(Channel::Vibration, |b| b.vibration_m_s2),
                    esc_fault_code: 0,
                    age_s: called
                        .saturating_duration_since(self.board_at)
                        .as_secs_f64(),
                    fresh,
                }
            }
        })
    }

    async fn send(&mut self, duty: Duty) -> Result<(), StandError> {
        match self.clients.esc.as_mut() {
            Some(esc) => {
                let mask = mask_of(self.cycles);
                self.cycles = self.cycles.wrapping_add(1);
                esc.set_duty_and_request(duty.get(), mask, self.in_flight.is_empty())
                    .await
                    .map_err(link)?;
                let asked = Instant::now();
                if self.streaming {
                    self.drain_board().await?;
                }
                self.in_flight.push_back(Reading {
                    asked,
                    board: self.board,
                });
                Ok(())
            }
            // A disarmed board refuses THR (and outputs 1000 µs by itself).
            None if !self.board_armed => Ok(()),
            None => self
                .clients
                .rig
                .throttle(1000.0 + 1000.0 * duty.get())
                .await
                .map_err(link),
        }
    }
}

impl Stand for LinkedStand {
    fn sample(&mut self, grace: Duration) -> BoxFuture<'_, Result<Sample, StandError>> {
        Box::pin(self.read(grace))
    }

    fn command(&mut self, duty: Duty) -> BoxFuture<'_, Result<(), StandError>> {
        Box::pin(self.send(duty))
    }

    fn stop(&mut self) -> BoxFuture<'_, Vec<StandError>> {
        Box::pin(self.stop_all())
    }

    fn arm(&mut self) -> BoxFuture<'_, Result<(), StandError>> {
        Box::pin(async move {
            self.clients.arm().await.map_err(link)?;
            self.board_armed = self.clients.kind() == EscKind::Pwm;
            Ok(())
        })
    }

    fn arming_hold(&self) -> Duration {
        match self.clients.kind() {
            EscKind::Vesc => Duration::ZERO,
            EscKind::Pwm => self.clients.pwm_arming,
        }
    }

    fn tare(&mut self) -> BoxFuture<'_, Result<(), StandError>> {
        Box::pin(async move {
            self.clients.rig.tare().await.map_err(link)?;
            // The board averaged for ≥ 0.5 s and its samples of the old zero were dropped:
            // that silence was asked for.
            self.board_at = Instant::now();
            Ok(())
        })
    }

    fn info(&self) -> StandInfo {
        self.info.clone()
    }
}

impl Drop for LinkedStand {
    fn drop(&mut self) {
        if let Some(rig) = self.virtual_rig.take() {
            rig.shutdown();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slow_fields_take_turns_and_every_cycle_reads_speed_current_and_faults() {
        let masks: Vec<u32> = (0..TEMPERATURE_EVERY * 2).map(mask_of).collect();
        assert!(masks.iter().all(|m| m & MASK == MASK));
        let count = |bit: u32| masks.iter().filter(|m| *m & bit != 0).count() as u32;
        assert_eq!(count(fields::V_IN), 2 * TEMPERATURE_EVERY / VOLTAGE_EVERY);
        assert_eq!(count(fields::TEMP_MOTOR), 2);
        assert!(
            masks
                .iter()
                .all(|m| m & fields::V_IN == 0 || m & fields::TEMP_MOTOR == 0)
        );
    }
}
