//! Temporary: one case-1 run per controller, for profiling.
#![allow(missing_docs, clippy::unwrap_used)]
use control::altitude::ControllerKind;
use control::scenario::{Scenario, run_scenario};

fn main() {
    let s = Scenario::preset("case1").unwrap();
    let n: usize = std::env::args().nth(1).map_or(1, |a| a.parse().unwrap());
    let t = std::time::Instant::now();
    for _ in 0..n {
        for kind in [ControllerKind::Adrc, ControllerKind::Pid] {
            std::hint::black_box(run_scenario(&s, kind, None, false).unwrap());
        }
    }
    println!("{:.3} ms per run", t.elapsed().as_secs_f64() * 1e3 / (2 * n) as f64);
}
