//! [`Rig`]: one bench with its VESC and its rig board, advanced together in simulated time.
//!
//! Sans-IO like its parts: every method takes the present time as an argument. The rig
//! steps the physics at a fixed `dt` up to the time it is given, running the ESC's control
//! law before each step and the board's sampling after it, so both links see ONE motor.

use serde::Serialize;

use super::bench::{Bench, BenchConfig};
use super::board::{BoardConfig, RigBoard};
use super::esc::{EscConfig, VescEmulator};
use super::sensors::{SensorConfig, Sensors};
use super::truth::TrueParams;

/// Everything that defines a virtual rig.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RigConfig {
    /// The physics.
    pub bench: BenchConfig,
    /// The board's sensors (noise, drift, seed).
    pub sensors: SensorConfig,
    /// The VESC.
    pub esc: EscConfig,
    /// The rig board.
    pub board: BoardConfig,
}

impl RigConfig {
    /// A preset (`15x8` or `21x10`, see [`BenchConfig::preset`]) with noise seeded by `seed`.
    pub fn preset(name: &str, seed: u64) -> Option<Self> {
        let bench = BenchConfig::preset(name)?;
        Some(Self {
            esc: EscConfig::for_bench(&bench),
            sensors: SensorConfig {
                seed,
                ..SensorConfig::default()
            },
            board: BoardConfig::default(),
            bench,
        })
    }
}

/// The virtual rig's state.
#[derive(Debug, Clone)]
pub struct Rig {
    cfg: RigConfig,
    bench: Bench,
    esc: VescEmulator,
    board: RigBoard,
    sensors: Sensors,
    steps: u64,
    board_out: Vec<u8>,
}

impl Rig {
    /// A rig at rest at time 0.
    pub fn new(cfg: RigConfig) -> Self {
        let mut board = RigBoard::new(cfg.board.clone());
        let mut board_out = Vec::new();
        board.boot(&mut board_out);
        Self {
            bench: Bench::new(cfg.bench.clone()),
            esc: VescEmulator::new(cfg.esc.clone(), cfg.bench.motor.clone()),
            board,
            sensors: Sensors::new(cfg.sensors.clone()),
            steps: 0,
            board_out,
            cfg,
        }
    }

    /// A preset rig (see [`RigConfig::preset`]).
    pub fn preset(name: &str, seed: u64) -> Option<Self> {
        RigConfig::preset(name, seed).map(Self::new)
    }

    /// The configuration.
    pub fn config(&self) -> &RigConfig {
        &self.cfg
    }

    /// Simulated time, s (a whole number of physics steps).
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.cfg.bench.dt_s
    }

    /// Steps the physics up to `t_s` (never backwards). The ESC's control law runs before
    /// every step, the board samples after it; streamed sample lines collect for
    /// [`Rig::take_board_output`].
    pub fn advance_to(&mut self, t_s: f64) {
        let dt = self.cfg.bench.dt_s;
        let target = (t_s / dt + 1e-9).floor();
        if !target.is_finite() || target <= self.steps as f64 {
            return;
        }
        let target = target as u64;
        while self.steps < target {
            let now = self.time_s();
            let esc_drive = self.esc.control(now, dt, &self.bench);
            let drive = self
                .board
                .pwm_drive(now, &self.bench, &mut self.board_out)
                .unwrap_or(esc_drive);
            self.bench.step(dt, drive);
            self.steps += 1;
            let now = self.time_s();
            self.esc.observe(now, dt, &self.bench);
            self.board
                .after_step(now, &self.bench, &mut self.sensors, &mut self.board_out);
        }
    }

    /// Advances by `duration` s.
    pub fn advance(&mut self, duration_s: f64) {
        self.advance_to(self.time_s() + duration_s);
    }

    /// ESC link: bytes received at `now_s`; replies are appended to `out`.
    pub fn feed_esc(&mut self, now_s: f64, bytes: &[u8], out: &mut Vec<u8>) {
        self.advance_to(now_s);
        let now = self.time_s();
        self.esc.handle(now, &self.bench, bytes, out);
    }

    /// Board link: bytes received at `now_s`; replies (acks, identify, errors) are appended
    /// to `out`, after any samples streamed up to now.
    pub fn feed_board(&mut self, now_s: f64, bytes: &[u8], out: &mut Vec<u8>) {
        self.advance_to(now_s);
        self.take_board_output(out);
        let now = self.time_s();
        self.board
            .handle(now, &self.bench, &mut self.sensors, bytes, out);
    }

    /// Whether the board needs time to pass on its own (streaming, or armed with its PWM
    /// watchdog running).
    pub fn board_active(&self) -> bool {
        self.board.streaming() || self.board.armed()
    }

    /// Moves the sample lines streamed so far to `out`.
    pub fn take_board_output(&mut self, out: &mut Vec<u8>) {
        out.append(&mut self.board_out);
    }

    /// The physics.
    pub fn bench(&self) -> &Bench {
        &self.bench
    }

    /// The physics, mutable (e.g. to jam the rotor in a test).
    pub fn bench_mut(&mut self) -> &mut Bench {
        &mut self.bench
    }

    /// The ESC.
    pub fn esc(&self) -> &VescEmulator {
        &self.esc
    }

    /// The ESC, mutable.
    pub fn esc_mut(&mut self) -> &mut VescEmulator {
        &mut self.esc
    }

    /// The rig board.
    pub fn board(&self) -> &RigBoard {
        &self.board
    }

    /// The true parameters behind the simulation.
    pub fn truth(&self) -> TrueParams {
        TrueParams::new(&self.cfg)
    }
}
