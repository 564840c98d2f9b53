//! Temporary: dumps metrics exactly, to compare before/after optimisation.
#![allow(missing_docs, clippy::unwrap_used)]
use control::altitude::ControllerKind;
use control::monte_carlo::{FactorDist, MonteCarloSpec, Perturbation, run_monte_carlo};
use control::scenario::{Scenario, run_scenario};

fn main() {
    for case in ["case1", "case2", "flight-test"] {
        let s = Scenario::preset(case).unwrap();
        for kind in [ControllerKind::Adrc, ControllerKind::Pid] {
            let r = run_scenario(&s, kind, None, true).unwrap();
            println!("{case} {kind:?} {:?}", r.metrics);
            println!("{case} {kind:?} series {}", serde_json::to_string(&r.series).unwrap().len());
            let h: f64 = r.series.iter().map(|p| p.altitude_m * p.t_s + p.speed_rpm + p.voltage_v + p.thrust_n).sum();
            println!("{case} {kind:?} serieshash {h:?}");
            let r2 = run_scenario(&s, kind, None, false).unwrap();
            assert_eq!(r.metrics, r2.metrics);
        }
    }
    let s = Scenario::preset("case1").unwrap();
    let spec = MonteCarloSpec::paper(24, 7);
    let r = run_monte_carlo(&s, &spec, &[ControllerKind::Adrc, ControllerKind::Pid], None, &|_, _| {}).unwrap();
    println!("mc paper {}", serde_json::to_string(&r).unwrap());
    let mut spec = MonteCarloSpec::paper(12, 9);
    spec.perturbations.push(Perturbation { param: "k_t_rotor".into(), dist: FactorDist::Uniform { rel: 0.1 } });
    spec.perturbations.push(Perturbation { param: "r_a".into(), dist: FactorDist::Normal { rel_sigma: 0.1 } });
    let r = run_monte_carlo(&s, &spec, &[ControllerKind::Adrc, ControllerKind::Pid], None, &|_, _| {}).unwrap();
    println!("mc rotor {}", serde_json::to_string(&r).unwrap());
}
