//! # thrustlab (server)
//!
//! The axum dashboard server behind `thrustlab serve`: [`app`] builds the router from an
//! [`AppState`] (the rig runtime's handle, the job manager, the data directory and the
//! security settings). The command line lives in the binary (`src/main.rs`, `src/cli/`).
//! Nothing here drives a motor: stand-driver's rig runtime does, for the command line and
//! the server alike.
//!
//! * [`jobs`], [`storage`]: job states and the persisted runs.
//! * [`sweep`], [`speed_test`], [`speed_loop`]: the requests of what runs on the rig, and
//!   control's controllers plugged into stand-driver's speed-test program.
//! * [`simulation`]: the altitude simulation's request, computation and report.
//! * [`bounds`]: the numeric bounds of every request, one definition for the check and
//!   the description.
//! * [`report`]: the self-contained HTML report of sweep runs (CLI and API).
//! * [`api`], [`security`], [`error`], [`openapi`], [`serve`]: the HTTP side (the routes,
//!   the guards and sessions, the error body, the generated description, the connection
//!   loop with its timeouts).

pub mod api;
pub mod bounds;
pub mod error;
pub mod jobs;
pub mod openapi;
pub mod report;
pub mod security;
pub mod serve;
pub mod simulation;
pub mod speed_loop;
pub mod speed_test;
pub mod storage;
pub mod sweep;

use std::sync::{Arc, Mutex, RwLock};

use identify::motor::MotorParams;
use stand_driver::program::{SpeedBounds, StepSpec};
use stand_driver::runtime::{RigHandle, RuntimeConfig};
use stand_driver::safety::Limits;
use stand_driver::stand::{LinkedStand, StandError};

pub use api::app;

/// Largest request body accepted, bytes.
pub const BODY_LIMIT_BYTES: usize = 64 * 1024;

/// What the server knows about the mounted rig.
#[derive(Debug, Clone, PartialEq)]
pub struct RigInfo {
    /// `virtual` or the hardware address.
    pub label: String,
    /// Propeller mounted.
    pub prop: String,
    /// Whether it is the built-in virtual rig (then mounting another preset swaps its
    /// bench: [`AppState::mount_virtual`]).
    pub is_virtual: bool,
    /// The motor: the virtual rig's truth, or the hardware's preset.
    pub motor: MotorParams,
    /// Nominal battery voltage, V.
    pub supply_v: f64,
    /// The limits of the bench.
    pub limits: Limits,
    /// Default speed-loop rate, Hz.
    pub loop_rate_hz: f64,
}

impl RigInfo {
    /// The built-in virtual rig, from its true constants.
    pub fn from_truth(t: &stand_driver::sim::truth::TrueParams, prop: &str) -> Self {
        Self {
            label: "virtual".into(),
            prop: prop.to_owned(),
            is_virtual: true,
            motor: MotorParams {
                r_a: t.r_a_ohm,
                l_a: t.l_a_h,
                k_e: t.k_e_v_s_per_rad,
                k_t: t.k_t_nm_per_a,
                j: t.j_kg_m2,
                b: t.b_nm_s_per_rad,
                t_f: t.t_f_nm,
                pole_pairs: t.pole_pairs,
            },
            supply_v: t.bus_voltage_v,
            limits: Limits::for_preset(prop).unwrap_or_default(),
            loop_rate_hz: 500.0,
        }
    }

    /// A hardware stand `label` with propeller `prop` (it picks the limits) on `motor` (a
    /// preset) and a battery of `supply_v`.
    pub fn for_hardware(label: String, prop: &str, motor: MotorParams, supply_v: f64) -> Self {
        Self {
            label,
            prop: prop.to_owned(),
            is_virtual: false,
            motor,
            supply_v,
            limits: Limits::for_preset(prop).unwrap_or_default(),
            // A 115200-baud VESC UART carries about 250 SET_DUTY + GET_VALUES_SELECTIVE a
            // second.
            loop_rate_hz: 250.0,
        }
    }

    /// The default ADRC input gain of the rig's motor, `K_t / (J R_a)`, (rad/s²)/V.
    pub fn b0(&self) -> f64 {
        self.motor.k_t / (self.motor.j * self.motor.r_a)
    }

    /// The bounds of the speed loop's output on this bench.
    pub fn speed_bounds(&self) -> SpeedBounds {
        SpeedBounds::for_motor(self.motor.k_e, self.motor.k_t, self.motor.r_a, &self.limits)
    }

    /// Highest speed a speed test may ask for, r/min (90 % of the speed limit).
    pub fn max_rpm(&self) -> f64 {
        0.9 * self.limits.max_speed_rpm
    }

    /// The default speed step of this bench.
    pub fn default_step(&self) -> StepSpec {
        StepSpec::default_for(self.limits.max_speed_rpm)
    }
}

/// Everything the handlers share. Cheap to clone.
#[derive(Clone)]
pub struct AppState {
    /// The rig runtime.
    pub rig: RigHandle,
    /// The rig's description (replaced when another preset is mounted on the virtual rig).
    info: Arc<RwLock<Arc<RigInfo>>>,
    /// Serialises mounting, so that the description always matches the stand.
    mount_lock: Arc<tokio::sync::Mutex<()>>,
    /// Jobs of this process.
    pub jobs: jobs::Jobs,
    /// The data directory.
    pub storage: storage::Storage,
    /// Token and bound address.
    pub security: Arc<security::SecurityConfig>,
    /// The session ids issued.
    pub sessions: security::Sessions,
    /// Serialises rig jobs: one at a time, in order of arrival (tokio's mutex is fair).
    pub rig_queue: Arc<tokio::sync::Mutex<()>>,
    /// Serialises simulations (CPU-bound).
    pub sim_queue: Arc<tokio::sync::Semaphore>,
    /// The last identified parameters.
    pub params: Arc<Mutex<Option<identify::params::ParamFile>>>,
    /// Server version.
    pub version: &'static str,
}

impl std::fmt::Debug for AppState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AppState")
            .field("info", &self.info())
            .finish_non_exhaustive()
    }
}

/// Why a propeller could not be mounted on the virtual rig.
#[derive(Debug, thiserror::Error)]
pub enum MountError {
    /// The rig is hardware.
    #[error(
        "prop: the rig is hardware: mount the propeller by hand and name it in the sweep's `prop`"
    )]
    Hardware,
    /// Not a preset.
    #[error("prop: unknown propeller `{0}` (the virtual rig has the presets 15x8, 21x10)")]
    UnknownProp(String),
    /// The new virtual bench could not start.
    #[error("the virtual rig could not start: {0}")]
    Rig(StandError),
    /// The rig refused (another session controls it, a job runs, the motor turns).
    #[error("{0}")]
    Refused(stand_driver::runtime::Refusal),
}

/// Failure to set the server up.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// Unknown propeller preset.
    #[error("unknown propeller `{0}` (presets: 15x8, 21x10)")]
    UnknownProp(String),
    /// The data directory is unusable.
    #[error("data directory: {0}")]
    Storage(#[from] storage::StorageError),
    /// The rig could not be set up.
    #[error("rig: {0}")]
    Rig(StandError),
}

impl AppState {
    /// State for `rig` described by `info`, storing in `storage`, with the newest stored
    /// parameter file as the current parameters. Needs a tokio runtime.
    pub fn new(
        rig: RigHandle,
        info: RigInfo,
        storage: storage::Storage,
        security: security::SecurityConfig,
    ) -> Self {
        let params = storage.latest_params().unwrap_or_else(|e| {
            eprintln!("thrustlab: the stored parameters could not be read: {e}");
            None
        });
        Self {
            rig,
            info: Arc::new(RwLock::new(Arc::new(info))),
            mount_lock: Arc::new(tokio::sync::Mutex::new(())),
            jobs: jobs::Jobs::new(),
            storage,
            security: Arc::new(security),
            sessions: security::Sessions::new(),
            rig_queue: Arc::new(tokio::sync::Mutex::new(())),
            sim_queue: Arc::new(tokio::sync::Semaphore::new(1)),
            params: Arc::new(Mutex::new(params)),
            version: env!("CARGO_PKG_VERSION"),
        }
    }

    /// State with the built-in virtual rig (propeller preset `prop`) and data directory
    /// `data`. Needs a tokio runtime (the rig service is spawned on it).
    pub fn with_virtual_rig(
        prop: &str,
        data: impl Into<std::path::PathBuf>,
        security: security::SecurityConfig,
    ) -> Result<Self, SetupError> {
        if !identify::propeller::Propeller::PRESET_NAMES.contains(&prop) {
            return Err(SetupError::UnknownProp(prop.to_owned()));
        }
        let storage = storage::Storage::open(data)?;
        let seed = rand::random::<u64>();
        let (stand, truth) = LinkedStand::virtual_rig(prop, seed).map_err(SetupError::Rig)?;
        let info = RigInfo::from_truth(&truth, prop);
        let rig = RigHandle::spawn(Box::new(stand), RuntimeConfig::networked(info.limits));
        Ok(Self::new(rig, info, storage, security))
    }

    /// The rig's description.
    pub fn info(&self) -> Arc<RigInfo> {
        self.info
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }

    /// Mounts propeller preset `prop` (with its motor and ESC) on the built-in virtual rig
    /// for `session`: a new virtual bench replaces the old one, with the preset's limits.
    /// Refused on hardware (a real propeller is mounted by hand), while a job runs or the
    /// motor is driven, and for a session that does not control the rig. Mounting the
    /// preset already mounted does nothing.
    pub async fn mount_virtual(&self, session: &str, prop: &str) -> Result<(), MountError> {
        let _one = self.mount_lock.lock().await;
        let info = self.info();
        if !info.is_virtual {
            return Err(MountError::Hardware);
        }
        if !identify::propeller::Propeller::PRESET_NAMES.contains(&prop) {
            return Err(MountError::UnknownProp(prop.to_owned()));
        }
        if info.prop == prop {
            return Ok(());
        }
        let (stand, truth) =
            LinkedStand::virtual_rig(prop, rand::random()).map_err(MountError::Rig)?;
        let mounted = RigInfo {
            loop_rate_hz: info.loop_rate_hz,
            ..RigInfo::from_truth(&truth, prop)
        };
        self.rig
            .mount(session, Box::new(stand), mounted.limits)
            .await
            .map_err(MountError::Refused)?;
        *self
            .info
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = Arc::new(mounted);
        Ok(())
    }

    /// The current parameters (last identify result), if any.
    pub fn current_params(&self) -> Option<identify::params::ParamFile> {
        self.params
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }
}
