//! Cancelling a Monte Carlo study: the callback's `Break` stops the study promptly, with
//! fewer than all runs done, and nothing is reported after it.
#![allow(clippy::unwrap_used)]

use std::ops::ControlFlow;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use control::altitude::ControllerKind;
use control::monte_carlo::{MonteCarloError, MonteCarloSpec, run_monte_carlo_until};
use control::scenario::{RunSetup, Scenario, simulate};

const KINDS: [ControllerKind; 2] = [ControllerKind::Adrc, ControllerKind::Pid];

#[test]
fn a_break_after_n_simulations_stops_the_study_with_fewer_runs_done() {
    let s = Scenario::preset("case1").unwrap();
    // What one simulation costs here, to say what "promptly" means on this machine.
    let t0 = Instant::now();
    let setup = RunSetup::new(&s, ControllerKind::Adrc, s.vehicle().unwrap(), None).unwrap();
    simulate(&s, &setup, true).unwrap();
    let one = t0.elapsed();

    let spec = MonteCarloSpec::paper(500, 7);
    let total = spec.runs * KINDS.len();
    let stop_after = 6;
    let calls = AtomicUsize::new(0);
    let seen = Mutex::new(Vec::new());
    let t0 = Instant::now();
    let out = run_monte_carlo_until(&s, &spec, &KINDS, None, &|done, t| {
        assert_eq!(t, total);
        calls.fetch_add(1, Ordering::SeqCst);
        seen.lock().unwrap().push(done);
        if done >= stop_after {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    });
    let took = t0.elapsed();
    let threads = rayon::current_num_threads();
    let Err(MonteCarloError::Cancelled { done, total: t }) = out else {
        panic!("expected a cancelled study, got {out:?}");
    };
    assert_eq!(t, total);
    // The runs in flight when the break came finish their current simulation (one per
    // thread), then stop: nothing else starts.
    assert!(
        done >= stop_after && done <= stop_after + threads,
        "{done} simulations done, break at {stop_after}, {threads} threads"
    );
    // The first `Break` is the last call: runs finishing after it report nothing.
    let calls = calls.into_inner();
    assert_eq!(calls, stop_after, "progress calls after the break");
    let mut seen = seen.into_inner().unwrap();
    seen.sort_unstable();
    assert_eq!(seen, (1..=stop_after).collect::<Vec<_>>());
    // Far from the full study: it would take about `total / threads` simulation times.
    let full = one * (total / threads) as u32;
    println!("one simulation {one:?}, cancelled study {took:?} ({done}/{total}), full ≈ {full:?}");
    assert!(took < full / 10, "took {took:?}, the full study ≈ {full:?}");
}

#[test]
fn a_break_on_the_first_simulation_of_a_single_threaded_study_runs_nothing_more() {
    let s = Scenario::preset("case1").unwrap();
    let spec = MonteCarloSpec::paper(20, 1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let out = pool
        .install(|| run_monte_carlo_until(&s, &spec, &KINDS, None, &|_, _| ControlFlow::Break(())));
    match out {
        Err(MonteCarloError::Cancelled { done, total }) => {
            assert_eq!((done, total), (1, 40));
        }
        other => panic!("expected a cancelled study, got {other:?}"),
    }
}

#[test]
fn a_study_that_is_never_stopped_returns_every_run() {
    let s = Scenario::preset("case1").unwrap();
    let spec = MonteCarloSpec::paper(4, 3);
    let r =
        run_monte_carlo_until(&s, &spec, &KINDS, None, &|_, _| ControlFlow::Continue(())).unwrap();
    assert_eq!(r.factors.len(), 4);
    assert!(r.controllers.iter().all(|c| c.runs.len() == 4));
}
