//! Sweeps on the rig runtime against the in-process virtual rig (real links, real bytes):
//! results match the simulator's truth, run files are written as it goes, and every way a
//! sweep can end leaves the motor stopped.
#![allow(clippy::unwrap_used)]

mod sweep_support;

use std::time::Duration;

use stand_driver::client::{Clients, RigClient};
use stand_driver::program::{SweepProgram, SweepRecord, SweepUpdate};
use stand_driver::protocol::vesc::Command;
use stand_driver::runfile::{Outcome, RAW_FILE, SUMMARY_FILE, spawn_writer};
use stand_driver::runtime::RigHandle;
use stand_driver::safety::{CutoffReason, Limits};
use stand_driver::sim::{Rig, VirtualRig};
use stand_driver::stand::LinkedStand;
use stand_driver::sweep::plan::{CommandUnit, Shape, SweepPlan};
use sweep_support::{Proxy, runtime, stand_for};

const S: &str = "test";

/// The identification test runs alone (a write lock) and the others side by side (read
/// locks): its step responses want a host loop that other rigs do not crowd.
static MACHINE: tokio::sync::RwLock<()> = tokio::sync::RwLock::const_new(());

fn short_plan(values: Vec<f64>) -> SweepPlan {
    SweepPlan {
        shape: Shape::List { values },
        settle_s: 0.4,
        measure_s: 0.3,
        ..SweepPlan::default()
    }
}

/// Runs `plan` on `rig` (armed by the test), optionally unslewed, its run files in `files`;
/// the record, the outcome and the commands of the progress updates.
async fn sweep(
    rig: &RigHandle,
    plan: SweepPlan,
    unslewed: bool,
    files: Option<&std::path::Path>,
) -> (SweepRecord, Outcome, Vec<f64>) {
    let commands = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let seen = commands.clone();
    let update = Box::new(move |u: SweepUpdate| {
        if let SweepUpdate::Progress { command, .. } = u {
            seen.lock().unwrap().push(command);
        }
    });
    let (p, done) = SweepProgram::new(plan.clone(), unslewed, update).unwrap();
    let mut p = p.with_pole_pairs(Some(7));
    let writer = files.map(|dir| {
        let meta = stand_driver::runfile::RunMeta {
            unslewed,
            ..sweep_support::meta(&plan)
        };
        let (tx, h) = spawn_writer(dir.to_owned(), meta).unwrap();
        p.stream_run_files(tx);
        h
    });
    rig.arm(S).await.unwrap();
    rig.start(S, "sweep", Box::new(p)).await.unwrap();
    let (record, outcome) = done.await.unwrap();
    if let Some(h) = writer {
        h.join().unwrap().unwrap();
    }
    let c = commands.lock().unwrap().clone();
    (record, outcome, c)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_completed_sweep_matches_the_truth_and_writes_run_files() {
    let _shared = MACHINE.read().await;
    let vr = VirtualRig::preset("15x8", 7).unwrap();
    let truth = vr.truth();
    let rig = runtime(stand_for(&vr), Limits::default()).await;
    let dir = tempfile::tempdir().unwrap();
    let (rec, outcome, _) = sweep(
        &rig,
        short_plan(vec![0.2, 0.4, 0.6]),
        false,
        Some(dir.path()),
    )
    .await;
    assert_eq!(outcome, Outcome::Completed);
    assert_eq!(rec.summaries.len(), 3);
    let mut last_thrust = 0.0;
    for s in &rec.summaries {
        let n = s.speed_rpm().unwrap();
        let f = s.thrust_n().unwrap();
        let expected = truth.c_th_n_per_rpm2 * n * n;
        // Noise of the mean, the bounded drift, creep, and the tachometer's quantisation.
        let tol = 4.0 * truth.thrust_noise_n / (s.samples as f64).sqrt()
            + truth.thrust_drift_bound_n
            + truth.creep_fraction * expected
            + 2e-3 * expected;
        assert!(
            (f - expected).abs() < tol,
            "step {}: thrust {f} N vs C_th n² = {expected} N at {n} r/min (tol {tol})",
            s.step
        );
        assert!(f > last_thrust, "thrust rises with duty");
        last_thrust = f;
        // 250 rows/s over a 0.3 s window, a few lost to replies still on the wire.
        assert!(s.samples > 55 && s.samples <= 76, "{} samples", s.samples);
        // The ESC's mechanical speed agrees with the optical one.
        let esc = s.mean[4].unwrap();
        assert!((esc - n).abs() < 0.02 * n, "{esc} vs {n} r/min");
        // The VESC channels are there: motor voltage = duty × battery voltage.
        let motor_v = s.mean[11].unwrap();
        let bus_v = s.mean[2].unwrap();
        assert!((motor_v - s.command * bus_v).abs() < 0.05 * bus_v);
    }
    // The ESC heard a command every cycle, and the last word was zero.
    assert!(!vr.with_rig(|r| r.esc().has_timeout()));
    assert!(sweep_support::eventually_zero(&vr).await);
    // The files: a row per fresh reading, a row per step.
    let raw = std::fs::read_to_string(dir.path().join(RAW_FILE)).unwrap();
    assert_eq!(raw.lines().count() as u64, 1 + rec.samples);
    let summary = std::fs::read_to_string(dir.path().join(SUMMARY_FILE)).unwrap();
    assert_eq!(summary.lines().count(), 1 + 3);
    rig.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancelling_stops_the_motor_at_once_and_lets_it_coast() {
    let _shared = MACHINE.read().await;
    let vr = VirtualRig::preset("15x8", 2).unwrap();
    let rig = runtime(stand_for(&vr), Limits::default()).await;
    let r2 = rig.clone();
    tokio::spawn(async move {
        tokio::time::sleep(Duration::from_millis(1500)).await;
        r2.cancel("sweep", "by the test").await;
    });
    let (rec, outcome, _) = sweep(&rig, short_plan(vec![0.5, 0.5, 0.5, 0.5]), false, None).await;
    assert!(matches!(outcome, Outcome::Cancelled { .. }), "{outcome:?}");
    assert!(rec.summaries.len() < 4);
    assert!(sweep_support::eventually_zero(&vr).await);
    // The motor spins down (released), it is not held.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let rpm = vr.with_rig(|r| r.bench().speed_rpm());
    assert!(rpm < 2500.0, "still at {rpm} r/min");
    rig.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_limit_trips_the_sweep_in_its_first_step() {
    let _shared = MACHINE.read().await;
    // Each at a value the plan's 0.6 duty crosses.
    let base = Limits::default();
    let cases = [
        (
            Limits {
                max_current_a: 3.0,
                ..base
            },
            CutoffReason::OverCurrent,
        ),
        (
            Limits {
                max_speed_rpm: 3000.0,
                ..base
            },
            CutoffReason::OverSpeed,
        ),
        (
            Limits {
                max_thrust_n: 5.0,
                ..base
            },
            CutoffReason::OverThrust,
        ),
        (
            Limits {
                max_torque_nm: 0.1,
                ..base
            },
            CutoffReason::OverTorque,
        ),
        (
            Limits {
                min_voltage_v: 23.0,
                ..base
            },
            CutoffReason::UnderVoltage,
        ),
    ];
    for (i, (limits, reason)) in cases.into_iter().enumerate() {
        let vr = VirtualRig::preset("15x8", 10 + i as u64).unwrap();
        let rig = runtime(stand_for(&vr), limits).await;
        let (rec, outcome, _) = sweep(&rig, short_plan(vec![0.6, 0.6]), false, None).await;
        match &outcome {
            Outcome::CutOff { cutoff, message } => {
                assert_eq!(cutoff.reason, reason, "{message}");
                assert!(rec.summaries.is_empty(), "tripped in the first step");
            }
            o => panic!("{reason:?}: expected a cutoff, got {o:?}"),
        }
        assert!(sweep_support::eventually_zero(&vr).await, "{reason:?}");
        assert!(!rig.status().armed);
        rig.shutdown().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_rig_link_dropping_mid_sweep_is_a_lost_link_and_the_files_stay_readable() {
    let _shared = MACHINE.read().await;
    let vr = VirtualRig::preset("15x8", 3).unwrap();
    let board = Proxy::new(vr.connect_board().unwrap());
    let stand = sweep_support::stand_from(board.link(), vr.connect_esc().unwrap());
    let rig = runtime(stand, Limits::default()).await;
    let dir = tempfile::tempdir().unwrap();
    let cut = board.cut_after(Duration::from_millis(2500));
    let (rec, outcome, _) = sweep(
        &rig,
        short_plan(vec![0.3, 0.4, 0.5, 0.6]),
        false,
        Some(dir.path()),
    )
    .await;
    cut.await.unwrap();
    match &outcome {
        Outcome::CutOff { cutoff, .. } => assert_eq!(cutoff.reason, CutoffReason::LinkLost),
        o => panic!("expected a lost link, got {o:?}"),
    }
    assert!(!rec.summaries.is_empty() && rec.summaries.len() < 4);
    assert!(sweep_support::eventually_zero(&vr).await);
    // The partial files are readable: every line complete, every number parses.
    let raw = std::fs::read_to_string(dir.path().join(RAW_FILE)).unwrap();
    assert!(raw.lines().count() > 300);
    for line in raw.lines().skip(1) {
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(
            fields.len(),
            4 + stand_driver::runfile::N_CHANNELS,
            "{line}"
        );
        fields[0].parse::<f64>().unwrap();
    }
    let summary = std::fs::read_to_string(dir.path().join(SUMMARY_FILE)).unwrap();
    assert_eq!(summary.lines().count(), 1 + rec.summaries.len());
    rig.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_silent_board_is_a_lost_link() {
    let _shared = MACHINE.read().await;
    let vr = VirtualRig::preset("15x8", 4).unwrap();
    let board = Proxy::new(vr.connect_board().unwrap());
    let stand = sweep_support::stand_from(board.link(), vr.connect_esc().unwrap());
    let rig = runtime(stand, Limits::default()).await;
    // The board stops talking but the link stays open (a hung microcontroller).
    let mute = board.mute_after(Duration::from_millis(1500));
    let (_, outcome, _) = sweep(&rig, short_plan(vec![0.3, 0.3, 0.3]), false, None).await;
    mute.await.unwrap();
    match &outcome {
        Outcome::CutOff { cutoff, .. } => assert_eq!(cutoff.reason, CutoffReason::LinkLost),
        o => panic!("expected a lost link, got {o:?}"),
    }
    assert!(sweep_support::eventually_zero(&vr).await);
    rig.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_broken_tx_wire_lets_the_escs_own_timeout_stop_the_motor() {
    let _shared = MACHINE.read().await;
    let vr = VirtualRig::preset("15x8", 5).unwrap();
    let esc = Proxy::new(vr.connect_esc().unwrap());
    let stand = sweep_support::stand_from(vr.connect_board().unwrap(), esc.link());
    let rig = runtime(stand, Limits::default()).await;
    // Host → ESC bytes stop arriving: no command, no request answered.
    let mute = esc.mute_upstream_after(Duration::from_millis(1500));
    let (_, outcome, _) = sweep(&rig, short_plan(vec![0.4, 0.4, 0.4]), false, None).await;
    mute.await.unwrap();
    assert!(
        matches!(&outcome, Outcome::CutOff { cutoff, .. } if cutoff.reason == CutoffReason::LinkLost),
        "{outcome:?}"
    );
    // The ESC's own watchdog released the motor after its 1 s timeout.
    tokio::time::sleep(Duration::from_millis(1200)).await;
    let (timed_out, last) =
        vr.with_rig(|r| (r.esc().has_timeout(), r.esc().last_control_command()));
    assert!(timed_out, "the ESC timed out on the silent host");
    assert!(
        matches!(last, Some(Command::SetDuty(d)) if d > 0.1),
        "{last:?}: the zero never arrived"
    );
    rig.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pwm_rig_sweeps_in_microseconds_after_the_escs_arming_and_ends_disarmed() {
    let _shared = MACHINE.read().await;
    let vr = VirtualRig::preset("15x8", 8).unwrap();
    let truth = vr.truth();
    let mut clients = Clients::new(RigClient::new(vr.connect_board().unwrap()), None);
    clients.pwm_arming = Duration::from_millis(2200);
    let rig = runtime(
        LinkedStand::from_clients(clients, 7, "pwm"),
        Limits::default(),
    )
    .await;
    let plan = SweepPlan {
        unit: CommandUnit::ThrottleUs,
        ..short_plan(vec![1300.0, 1500.0])
    };
    let (rec, outcome, _) = sweep(&rig, plan, false, None).await;
    assert_eq!(outcome, Outcome::Completed);
    assert_eq!(rec.steps.len(), 2);
    for s in &rec.summaries {
        let n = s.speed_rpm().unwrap();
        assert!(
            n > 1000.0,
            "the motor turned at {} µs: {n} r/min",
            s.command
        );
        let expected = truth.c_th_n_per_rpm2 * n * n;
        assert!((s.thrust_n().unwrap() - expected).abs() < 0.05 * expected + 0.1);
        assert!(s.mean[11].is_none(), "no VESC channels on a PWM rig");
    }
    assert!(rec.steps[1].thrust_n > rec.steps[0].thrust_n);
    rig.disarm(S).await.unwrap();
    // Stopped by the board: 1000 µs and disarmed.
    let stopped = |r: &Rig| !r.board().armed() && r.board().throttle_us() <= 1000.0;
    assert!(sweep_support::eventually(&vr, stopped).await);
    rig.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ramp_is_summarised_per_bin_within_the_slew_limit() {
    let _shared = MACHINE.read().await;
    let vr = VirtualRig::preset("15x8", 12).unwrap();
    let rig = runtime(stand_for(&vr), Limits::default()).await;
    let plan = SweepPlan {
        shape: Shape::Ramp {
            from: 0.2,
            to: 0.5,
            duration_s: 2.0,
            bins: 4,
        },
        settle_s: 0.3,
        slew_per_s: Some(0.5),
        ..SweepPlan::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let (rec, outcome, _) = sweep(&rig, plan, false, Some(dir.path())).await;
    assert_eq!(outcome, Outcome::Completed);
    let centres: Vec<f64> = rec.summaries.iter().map(|s| s.command).collect();
    for (c, want) in centres.iter().zip([0.2375, 0.3125, 0.3875, 0.4625]) {
        assert!((c - want).abs() < 1e-9, "{centres:?}");
    }
    for w in rec.summaries.windows(2) {
        assert!(w[1].thrust_n() > w[0].thrust_n(), "thrust follows the ramp");
    }
    let counts: Vec<usize> = rec.summaries.iter().map(|s| s.samples).collect();
    assert!(counts.iter().all(|n| (100..=126).contains(n)), "{counts:?}");
    // The slew limit held on what was applied, everywhere, the way back to zero included
    // (rows are one per fresh reading; their times carry the readings' jitter, ≤ 4 ms).
    let raw = std::fs::read_to_string(dir.path().join(RAW_FILE)).unwrap();
    let rows: Vec<(f64, f64)> = raw
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[3].parse::<f64>().unwrap() / 100.0)
        })
        .collect();
    for w in rows.windows(2) {
        let (dt, dd) = (w[1].0 - w[0].0, (w[1].1 - w[0].1).abs());
        assert!(
            dd <= 0.5 * (dt + 0.004) + 1e-9,
            "{dd} in {dt} s at {}",
            w[0].0
        );
    }
    rig.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unslewed_sweep_steps_the_duty_and_its_step_responses_give_j() {
    let _alone = MACHINE.write().await;
    use identify::import::{ImportOptions, load};
    let vr = VirtualRig::preset("15x8", 13).unwrap();
    let truth = vr.truth();
    let rig = runtime(stand_for(&vr), Limits::default()).await;
    let dir = tempfile::tempdir().unwrap();
    let plan = SweepPlan {
        settle_s: 0.6,
        measure_s: 0.3,
        ..short_plan(vec![0.15, 0.25, 0.35, 0.45])
    };
    let (_, outcome, _) = sweep(&rig, plan, true, Some(dir.path())).await;
    assert_eq!(outcome, Outcome::Completed);
    let ds = load(dir.path(), &ImportOptions::default()).unwrap();
    if let Ok(keep) = std::env::var("KEEP_RAW") {
        std::fs::copy(dir.path().join(RAW_FILE), keep).unwrap();
    }
    let fit = identify::fit::motor_fit::fit_motor(
        &ds,
        &identify::fit::motor_fit::MotorFitOptions::for_dataset(&ds),
    );
    let j = fit
        .dynamic
        .as_ref()
        .and_then(|d| d.get("j"))
        .unwrap_or_else(|| panic!("no J: {:?} {:?}", fit.not_identifiable, ds.meta.notes))
        .value;
    // The figure, passing or not: how close a loaded machine gets.
    println!(
        "J = {j:.4e} kg·m², truth {:.4e}: {:+.2} %",
        truth.j_kg_m2,
        100.0 * (j / truth.j_kg_m2 - 1.0)
    );
    assert!(
        (j / truth.j_kg_m2 - 1.0).abs() < 0.05,
        "J = {j} against {}: {:?}; {} steps of {:?} samples; notes {:?}",
        truth.j_kg_m2,
        fit.dynamic,
        ds.steps.len(),
        ds.steps.iter().map(|s| s.t_s.len()).collect::<Vec<_>>(),
        ds.meta.notes
    );
    rig.shutdown().await;
}
