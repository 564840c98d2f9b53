//! The rig owner's [`Stand`] over stand-driver's clients: a rig board (load cells, optical
//! rpm, streamed samples) and optionally a VESC on its own link, real hardware or the
//! in-process [`VirtualRig`] (which speaks the very same bytes).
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
use stand_driver::client::{ClientError, RigClient, Stand as Clients, VescClient};
use stand_driver::protocol::rig::RigSample;
use stand_driver::protocol::vesc::{Values, fields};
use stand_driver::sim::runner::{VirtualRig, VirtualRigConfig};
use stand_driver::sim::truth::TrueParams;
use stand_driver::transport::Address;

use super::{RigError, Sample, Stand};

/// Poll interval while a reply is awaited within a cycle's grace.
const REPLY_POLL: Duration = Duration::from_micros(50);
/// A board that has sent nothing for this long is lost.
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

fn link(e: ClientError) -> RigError {
    RigError::Link(e.to_string())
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
    label: String,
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
            .field("label", &self.label)
            .finish_non_exhaustive()
    }
}

impl LinkedStand {
    fn new(
        clients: Clients,
        pole_pairs: u32,
        label: String,
        virtual_rig: Option<VirtualRig>,
    ) -> Self {
        Self {
            clients,
            pole_pairs: f64::from(pole_pairs.max(1)),
            label,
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
    pub fn virtual_rig(prop: &str, seed: u64) -> Result<(Self, TrueParams), RigError> {
        let cfg = VirtualRigConfig::preset(prop, seed)
            .map_err(|e| RigError::Link(format!("virtual rig: {e}")))?;
        Self::virtual_rig_with(cfg)
    }

    /// A virtual rig from a full configuration (e.g. links paced at real baud rates).
    pub fn virtual_rig_with(cfg: VirtualRigConfig) -> Result<(Self, TrueParams), RigError> {
        let rig =
            VirtualRig::spawn(cfg).map_err(|e| RigError::Link(format!("virtual rig: {e}")))?;
        let truth = rig.truth();
        let esc = rig
            .connect_esc()
            .map_err(|e| RigError::Link(format!("virtual rig: {e}")))?;
        let board = rig
            .connect_board()
            .map_err(|e| RigError::Link(format!("virtual rig: {e}")))?;
        let clients = Clients::new(RigClient::new(board), Some(VescClient::new(esc)));
        let s = Self::new(clients, truth.pole_pairs, "virtual".into(), Some(rig));
        Ok((s, truth))
    }

    /// Hardware: the rig board at `rig` and, when given, the VESC at `esc`; `pole_pairs`
    /// converts the VESC's electrical rpm.
    pub async fn open(
        rig: &Address,
        esc: Option<&Address>,
        pole_pairs: u32,
    ) -> Result<Self, RigError> {
        let mut clients = Clients::open(rig, esc).await.map_err(link)?;
        clients.arm().await.map_err(link)?;
        let label = match esc {
            Some(e) => format!("{rig} + {e}"),
            None => rig.to_string(),
        };
        Ok(Self::new(clients, pole_pairs, label, None))
    }

    /// Takes every board sample already received, keeping the newest.
    async fn drain_board(&mut self) -> Result<(), RigError> {
        // Polled once without waiting (`next_sample` is cancel-safe). Not a zero timeout:
        // tokio's timer would first wait for its next millisecond tick, which at 250 Hz
        // costs a third of the cycle.
        while let Some(r) = self.clients.rig.next_sample().now_or_never() {
            self.board = Some(r.map_err(link)?);
            self.board_at = Instant::now();
        }
        if self.board_at.elapsed() > BOARD_SILENCE {
            return Err(RigError::Link(format!(
                "{}: the rig board sent no sample for {} ms",
                self.clients.rig.label(),
                self.board_at.elapsed().as_millis()
            )));
        }
        Ok(())
    }

    async fn start_stream(&mut self) -> Result<(), RigError> {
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
    ) -> Result<Option<(Reading, Values)>, RigError> {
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
            return Ok(self.last);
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
                }
                Err(e) => {
                    // A lost reply: the next command starts afresh (dropping late answers).
                    self.in_flight.clear();
                    return Err(link(e));
                }
            }
        }
        Ok(self.last)
    }

    async fn read(&mut self, wait_until: Instant) -> Result<Sample, RigError> {
        self.start_stream().await?;
        let esc_values = self.esc_values(wait_until).await?;
        let now = Instant::now();
        Ok(match esc_values {
            Some((reading, v)) => {
                let b = reading.board.unwrap_or_default();
                Sample {
                    thrust_n: b.thrust_n,
                    torque_nm: b.torque_nm,
                    speed_rpm: f64::from(v.erpm) / self.pole_pairs,
                    optical_speed_rpm: b.speed_rpm,
                    current_a: v.avg_motor_current_a,
                    // The board's shunt is on the supply side.
                    input_current_a: b.current_a,
                    voltage_v: self.slow.voltage_v,
                    temperature_c: self.slow.temperature_c,
                    esc_fault_code: v.fault.to_u8(),
                    age_s: now.saturating_duration_since(reading.asked).as_secs_f64(),
                }
            }
            None => {
                self.drain_board().await?;
                let b = self.board.unwrap_or_default();
                Sample {
                    thrust_n: b.thrust_n,
                    torque_nm: b.torque_nm,
                    speed_rpm: b.speed_rpm,
                    optical_speed_rpm: b.speed_rpm,
                    current_a: b.current_a,
                    input_current_a: b.current_a,
                    voltage_v: b.voltage_v,
                    temperature_c: b.temperature_c,
                    esc_fault_code: 0,
                    age_s: 0.0,
                }
            }
        })
    }

    async fn send(&mut self, duty: f64) -> Result<(), RigError> {
        match self.clients.esc.as_mut() {
            Some(esc) => {
                let mask = mask_of(self.cycles);
                self.cycles = self.cycles.wrapping_add(1);
                esc.set_duty_and_request(duty, mask, self.in_flight.is_empty())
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
            None => self
                .clients
                .rig
                .throttle(1000.0 + 1000.0 * duty.clamp(0.0, 1.0))
                .await
                .map_err(link),
        }
    }
}

impl Stand for LinkedStand {
    fn sample(&mut self, wait_until: Instant) -> BoxFuture<'_, Result<Sample, RigError>> {
        Box::pin(self.read(wait_until))
    }

    fn command(&mut self, duty: f64) -> BoxFuture<'_, Result<(), RigError>> {
        Box::pin(self.send(duty))
    }

    fn tare(&mut self) -> BoxFuture<'_, Result<(), RigError>> {
        Box::pin(async move { self.clients.rig.tare().await.map_err(link) })
    }

    fn label(&self) -> String {
        self.label.clone()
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
