//! Benchmarks: one 200 s case-2 run per controller (1 kHz inner loop, 4 electrical motors),
//! and a 1000-run Monte Carlo of case 1 with both controllers on every core.
//! The NumPy baseline of the same case-2 model is `numpy_baseline.py` beside this file.

use control::altitude::ControllerKind;
use control::monte_carlo::{MonteCarloSpec, run_monte_carlo};
use control::scenario::{Scenario, run_scenario};

fn main() {
    divan::main();
    // The NumPy baseline of the same case-2 run, timed in the same `cargo bench` for the
    // ratio. Skipped (with a note) where python3 or NumPy is missing.
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/numpy_baseline.py");
    match std::process::Command::new("python3").arg(script).output() {
        Ok(out) if out.status.success() => {
            println!(
                "NumPy baseline (case 2, 200 s):\n{}",
                String::from_utf8_lossy(&out.stdout)
            );
        }
        Ok(out) => println!(
            "NumPy baseline skipped: {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("failed")
        ),
        Err(e) => println!("NumPy baseline skipped: cannot run python3: {e}"),
    }
}

/// 200 s of simulated flight; real-time factor = 200 s / the time shown.
#[divan::bench(args = [ControllerKind::Adrc, ControllerKind::Pid])]
fn case2_200_s(bencher: divan::Bencher, kind: ControllerKind) {
    let s = Scenario::preset("case2").expect("preset");
    bencher.bench(|| run_scenario(&s, kind, None, false).expect("runs").metrics);
}

/// 1000 runs of case 1 (k_t, k_q ±20 %), ADRC only, in parallel.
#[divan::bench(sample_count = 1, sample_size = 1)]
fn monte_carlo_1000_case1_adrc() {
    let s = Scenario::preset("case1").expect("preset");
    let spec = MonteCarloSpec::paper(1000, 7);
    let r = run_monte_carlo(&s, &spec, &[ControllerKind::Adrc], None, &|_, _| {}).expect("runs");
    divan::black_box(r);
}

/// 1000 runs × 2 controllers of case 1 (k_t, k_q ±20 %), in parallel.
#[divan::bench(sample_count = 1, sample_size = 1)]
fn monte_carlo_1000_case1() {
    let s = Scenario::preset("case1").expect("preset");
    let spec = MonteCarloSpec::paper(1000, 7);
    let r = run_monte_carlo(
        &s,
        &spec,
        &[ControllerKind::Adrc, ControllerKind::Pid],
        None,
        &|_, _| {},
    )
    .expect("runs");
    divan::black_box(r);
}
