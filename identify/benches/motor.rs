//! The motor model's two users: the simulator's fixed step (the virtual rig's bench at
//! 0.1 ms) and the speed-only duty-step fit (six 1 s transients at 250 Hz, as a sweep's
//! raw samples give them).
//!
//! `cargo bench --workspace --bench motor`.

use identify::dataset::TimeSeries;
use identify::fit::Estimate;
use identify::fit::motor_fit::fit_mechanical;
use identify::motor::{DiscreteMotor, MotorParams, MotorState};
use identify::propeller::Propeller;

fn main() {
    divan::main();
}

fn motor() -> MotorParams {
    MotorParams::preset("at4125-540kv").expect("preset")
}

/// One simulated second at the virtual rig's 0.1 ms step.
#[divan::bench(sample_count = 50)]
fn fixed_step_1e4_steps_of_0p1ms(bencher: divan::Bencher) {
    let m = DiscreteMotor::new(motor(), 1e-4);
    let k_q = Propeller::preset("15x8").expect("preset").k_q;
    bencher.bench(|| {
        let mut s = MotorState::default();
        for _ in 0..10_000 {
            m.step(&mut s, divan::black_box(22.2), |w| k_q * w * w.abs());
        }
        s
    });
}

/// Six speed-only transients 0.2 → 0.8 duty on 22.2 V, 250 Hz, speed rounded to 1 r/min.
fn transients() -> Vec<TimeSeries> {
    let m = motor();
    let k_q = Propeller::preset("15x8").expect("preset").k_q;
    let sim = DiscreteMotor::new(m.clone(), 1e-4);
    let (w0, i0) = m.steady_state(0.2 * 22.2, k_q);
    let mut st = MotorState {
        current: i0,
        omega: w0,
    };
    let rpm = identify::units::rad_s_to_rpm(1.0);
    let mut out = Vec::new();
    let mut duty = 0.2;
    for next in [0.3, 0.4, 0.5, 0.6, 0.7, 0.8] {
        let mut ts = TimeSeries::default();
        for k in 0..251 {
            let d = if k == 0 { duty } else { next };
            ts.t_s.push(k as f64 * 4e-3);
            ts.voltage_v.push(d * 22.2);
            ts.speed_rad_s.push((st.omega * rpm).round() / rpm);
            if k < 250 {
                for _ in 0..40 {
                    sim.step(&mut st, d * 22.2, |w| k_q * w * w.abs());
                }
            }
        }
        duty = next;
        out.push(ts);
    }
    out
}

/// The whole speed-only fit (three LM runs: the fit and one refit per fixed constant).
#[divan::bench(sample_count = 10)]
fn fit_mechanical_six_steps_250hz(bencher: divan::Bencher) {
    let steps = transients();
    let m = motor();
    let r_a = Estimate::new(m.r_a, 0.0075 * m.r_a, 7.0);
    let k_e = Estimate::new(m.k_e, 0.002 * m.k_e, 7.0);
    bencher
        .bench(|| fit_mechanical(divan::black_box(&steps), r_a, k_e).map(|d| d.estimates[0].value));
}
