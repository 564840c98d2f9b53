//! The discrete LADRC against pyadrc 0.6.1's `StateSpace` (reference-values.md): plant
//! `ÿ = b u` advanced by its exact ZOH step, b₀ = 1, ω_c = 2, ω_o = 10, T = 1 ms, unit step.

use control::adrc::{AdrcOptions, AdrcParams, Ladrc1, Ladrc2, ObserverForm};

const T: f64 = 1e-3;

fn params(b0: f64, u_lim: f64) -> AdrcParams {
    AdrcParams {
        omega_o: 10.0,
        omega_c: 2.0,
        b0,
        dt: T,
        u_min: -u_lim,
        u_max: u_lim,
        rate_limit: None,
    }
}

/// Runs the reference loop; returns y at 1, 2, 3 s, the first four u and z₃ at 3 s.
fn run(mut c: Ladrc2, disturbance: f64) -> ([f64; 3], Vec<f64>, f64) {
    let (mut y, mut v) = (0.0, 0.0);
    let mut out = [0.0; 3];
    let mut first_u = Vec::new();
    for k in 0..=3000 {
        if k % 1000 == 0 && k > 0 {
            out[k / 1000 - 1] = y;
        }
        if k == 3000 {
            break;
        }
        let u = c.update(y, 1.0);
        if k < 4 {
            first_u.push(u);
        }
        let t = k as f64 * T;
        let a = u + if t >= 1.5 { disturbance } else { 0.0 };
        y += T * v + 0.5 * T * T * a;
        v += T * a;
    }
    (out, first_u, c.observer()[2])
}

fn assert_close(got: [f64; 3], want: [f64; 3], what: &str) {
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() < 1e-9, "{what}: got {got:?}, want {want:?}");
    }
}

#[test]
fn nominal_matches_pyadrc() {
    let (y, u, _) = run(Ladrc2::new(params(1.0, 1e9)).expect("valid"), 0.0);
    assert_close(y, [0.5943550985, 0.9085193815, 0.9826487279], "nominal");
    let want_u = [4.0, 3.983992000000, 3.968032064016, 3.952120063728];
    for (g, w) in u.iter().zip(want_u) {
        assert!((g - w).abs() < 1e-9, "u: {u:?}");
    }
}

#[test]
fn observer_gains_match_pyadrc() {
    let c = Ladrc2::new(params(1.0, 1e9)).expect("valid");
    let want = [0.02955447, 0.29553974, 0.98512425];
    for (g, w) in c.observer_gains().iter().zip(want) {
        assert!((g - w).abs() < 5e-9, "L = {:?}", c.observer_gains());
    }
}

#[test]
fn magnitude_limited_matches_pyadrc() {
    let (y, u, _) = run(Ladrc2::new(params(1.0, 1.0)).expect("valid"), 0.0);
    assert_close(y, [0.4445229208, 0.8615667017, 0.9726805347], "limited");
    assert_eq!(u[0], 1.0);
}

#[test]
fn wrong_b0_matches_pyadrc() {
    let (y, _, _) = run(Ladrc2::new(params(0.5, 1e9)).expect("valid"), 0.0);
    assert_close(y, [0.5751973186, 0.8924328103, 0.9854217100], "b0 = 0.5");
    let (y, _, _) = run(Ladrc2::new(params(2.0, 1e9)).expect("valid"), 0.0);
    assert_close(y, [0.5708201723, 0.9954101563, 0.9514747514], "b0 = 2");
}

#[test]
fn input_disturbance_is_estimated_and_rejected() {
    let (y, _, z3) = run(Ladrc2::new(params(1.0, 1e9)).expect("valid"), 0.5);
    assert_close(y, [0.5943550985, 0.9389287089, 1.0037528063], "disturbance");
    assert!((z3 - 0.49998).abs() < 1e-5, "z3 = {z3}");
}

#[test]
fn close_to_the_ideal_continuous_loop() {
    let (y, _, _) = run(Ladrc2::new(params(1.0, 1e9)).expect("valid"), 0.0);
    for (i, yi) in y.iter().enumerate() {
        let t = (i + 1) as f64;
        let ideal = 1.0 - (-2.0 * t).exp() * (1.0 + 2.0 * t);
        assert!((yi - ideal).abs() < 5e-4);
    }
}

#[test]
fn predictive_form_is_stable_and_close() {
    let opts = AdrcOptions {
        form: ObserverForm::Predictive,
        ..AdrcOptions::default()
    };
    // With an exact model the innovation is zero and both forms coincide.
    let (y, _, _) = run(
        Ladrc2::with_options(params(1.0, 1e9), opts).expect("valid"),
        0.0,
    );
    assert_close(
        y,
        [0.5943550985, 0.9085193815, 0.9826487279],
        "predictive, exact model",
    );
    // With b₀ wrong the estimate lags one sample: close to the current form, not identical.
    let (y, _, _) = run(
        Ladrc2::with_options(params(0.5, 1e9), opts).expect("valid"),
        0.0,
    );
    let d = (y[0] - 0.5751973186).abs();
    assert!(d < 5e-3 && d > 1e-9, "{y:?}");
    assert!((y[2] - 0.9854217100).abs() < 5e-3, "{y:?}");
}

#[test]
fn observer_stays_stable_where_forward_euler_would_not() {
    // ω_o T = 5: a forward-Euler ESO diverges; the exact one has its poles at e^{−5}.
    let mut p = params(1.0, 1e9);
    p.omega_o = 5000.0;
    let (y, _, _) = run(Ladrc2::new(p).expect("valid"), 0.0);
    assert!(y.iter().all(|v| v.is_finite()));
    assert!((y[2] - 0.9826).abs() < 2e-3, "{y:?}");
}

#[test]
fn rate_limit_bounds_the_change_of_u() {
    let mut p = params(1.0, 1e9);
    p.rate_limit = Some(100.0);
    let mut c = Ladrc2::new(p).expect("valid");
    let mut prev = 0.0;
    for _ in 0..100 {
        let u = c.update(0.0, 1.0);
        assert!((u - prev).abs() <= 100.0 * T + 1e-12);
        prev = u;
    }
}

#[test]
fn first_order_tracks_a_first_order_plant_with_a_disturbance() {
    // ẏ = 3u + 2 (b₀ = 2 deliberately wrong), exact ZOH; ω_c = 5, ω_o = 20.
    let p = AdrcParams {
        omega_o: 20.0,
        omega_c: 5.0,
        b0: 2.0,
        dt: T,
        u_min: -10.0,
        u_max: 10.0,
        rate_limit: None,
    };
    let mut c = Ladrc1::new(p).expect("valid");
    let mut y = 0.0;
    for _ in 0..6000 {
        let u = c.update(y, 1.0);
        y += T * (3.0 * u + 2.0);
    }
    assert!((y - 1.0).abs() < 1e-6, "y = {y}");
    // z = [ŷ, f̂]; here f = ẏ − b₀u = u + 2 with u → −2/3 at rest, so f̂ → 4/3.
    let z = c.observer();
    assert_eq!(z.len(), 2);
    assert!((z[0] - 1.0).abs() < 1e-6);
    assert!((z[1] - 4.0 / 3.0).abs() < 1e-4, "f̂ = {}", z[1]);
    c.reset(0.5);
    assert_eq!(c.observer(), &[0.5, 0.0]);
}

#[test]
fn invalid_parameters_are_refused() {
    let mut p = params(1.0, 1.0);
    p.dt = 0.0;
    assert!(Ladrc1::new(p).is_err());
    let mut p = params(1.0, 1.0);
    p.u_min = 2.0;
    assert!(Ladrc2::new(p).is_err());
    assert!(Ladrc2::new(params(0.0, 1.0)).is_err());
}

#[test]
fn reference_shaping_softens_the_control_effort() {
    use control::adrc::ReferenceShaping;
    let peak_u = |reference: ReferenceShaping| {
        let opts = AdrcOptions {
            reference,
            ..AdrcOptions::default()
        };
        let mut c = Ladrc2::with_options(params(1.0, 1e9), opts).expect("valid");
        c.reset(0.0);
        let (mut y, mut v, mut peak) = (0.0, 0.0, 0.0f64);
        for _ in 0..15000 {
            let u = c.update(y, 1.0);
            peak = peak.max(u.abs());
            y += T * v + 0.5 * T * T * u;
            v += T * u;
        }
        (peak, y)
    };
    let (raw, y_raw) = peak_u(ReferenceShaping::None);
    let (pre, y_pre) = peak_u(ReferenceShaping::Prefilter { omega: 1.0 });
    let (td, y_td) = peak_u(ReferenceShaping::TrackingDifferentiator { r: 0.5, h0: T });
    assert_eq!(raw, 4.0); // k_p · 1 on the first sample
    assert!(pre < 0.5 * raw && td < 0.5 * raw, "{raw} {pre} {td}");
    for y in [y_raw, y_pre, y_td] {
        assert!((y - 1.0).abs() < 1e-3, "{y}");
    }
}
