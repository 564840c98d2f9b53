//! The rig owner's [`Stand`] over stand-driver's clients: a rig board (load cells, optical
//! rpm, streamed samples) and optionally a VESC on its own link, real hardware or the
//! in-process [`VirtualRig`] (which speaks the very same bytes).
//!
//! One cycle = SET_DUTY + GET_VALUES_SELECTIVE (eRPM, v_in, motor current, temperatures) on
//! the VESC, then the newest rig-board sample already received (the board streams on its
//! own; the cycle never waits for it). A PWM rig gets its throttle from the board instead.

use std::time::{Duration, Instant};

use futures::future::BoxFuture;
use stand_driver::client::{ClientError, RigClient, Stand as Clients, VescClient};
use stand_driver::protocol::rig::RigSample;
use stand_driver::protocol::vesc::fields;
use stand_driver::sim::runner::{VirtualRig, VirtualRigConfig};
use stand_driver::sim::truth::TrueParams;
use stand_driver::transport::Address;

use super::{RigError, Sample, Stand};

/// A board that has sent nothing for this long is lost.
const BOARD_SILENCE: Duration = Duration::from_millis(500);
/// Fields read from the VESC each cycle: 20 reply bytes, so that SET_DUTY (10 bytes),
/// the request (10) and the reply fit a 4 ms cycle at 115200 baud.
const MASK: u32 = fields::ERPM | fields::V_IN | fields::AVG_MOTOR_CURRENT;
/// Every this many cycles the temperatures are read as well (they change slowly).
const TEMPERATURE_EVERY: u32 = 25;

fn link(e: ClientError) -> RigError {
    RigError::Link(e.to_string())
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
    esc_temperature_c: f64,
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
            esc_temperature_c: f64::NAN,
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
        loop {
            match tokio::time::timeout(Duration::ZERO, self.clients.rig.next_sample()).await {
                Ok(Ok(s)) => {
                    self.board = Some(s);
                    self.board_at = Instant::now();
                }
                Ok(Err(e)) => return Err(link(e)),
                Err(_) => break,
            }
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

    async fn exchange(&mut self, duty: f64) -> Result<Sample, RigError> {
        if !self.streaming {
            self.clients.rig.start_stream().await.map_err(link)?;
            self.streaming = true;
            self.board_at = Instant::now();
        }
        let esc_values = match self.clients.esc.as_mut() {
            Some(e) => {
                e.set_duty(duty).await.map_err(link)?;
                let with_temperature = self.cycles.is_multiple_of(TEMPERATURE_EVERY);
                let mask = if with_temperature {
                    MASK | fields::TEMP_MOTOR | fields::TEMP_FET
                } else {
                    MASK
                };
                self.cycles = self.cycles.wrapping_add(1);
                let (_, v) = e.get_values_selective(mask).await.map_err(link)?;
                if with_temperature {
                    self.esc_temperature_c = v.temp_motor_c.max(v.temp_fet_c);
                }
                Some(v)
            }
            None => {
                self.clients
                    .rig
                    .throttle(1000.0 + 1000.0 * duty.clamp(0.0, 1.0))
                    .await
                    .map_err(link)?;
                None
            }
        };
        self.drain_board().await?;
        let b = self.board.unwrap_or_default();
        Ok(match esc_values {
            Some(v) => Sample {
                thrust_n: b.thrust_n,
                torque_nm: b.torque_nm,
                speed_rpm: f64::from(v.erpm) / self.pole_pairs,
                optical_speed_rpm: b.speed_rpm,
                current_a: v.avg_motor_current_a,
                // The board's shunt is on the supply side.
                input_current_a: b.current_a,
                voltage_v: v.v_in_v,
                temperature_c: self.esc_temperature_c,
            },
            None => Sample {
                thrust_n: b.thrust_n,
                torque_nm: b.torque_nm,
                speed_rpm: b.speed_rpm,
                optical_speed_rpm: b.speed_rpm,
                current_a: b.current_a,
                input_current_a: b.current_a,
                voltage_v: b.voltage_v,
                temperature_c: b.temperature_c,
            },
        })
    }
}

impl Stand for LinkedStand {
    fn cycle(&mut self, duty: f64) -> BoxFuture<'_, Result<Sample, RigError>> {
        Box::pin(self.exchange(duty))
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
