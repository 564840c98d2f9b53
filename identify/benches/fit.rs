//! Through-origin least squares `F = k ω²` on 10⁶ samples (QR via faer), the size
//! `numpy_baseline.py` times numpy's `lstsq` on.

use identify::fit::linalg::least_squares;
use identify::fit::propeller_fit::fit_origin;

fn main() {
    divan::main();
}

const N: usize = 1_000_000;

/// Deterministic data: speeds 200–900 rad/s, thrust k ω² with a ±1 % pseudo-random ripple.
fn data() -> (Vec<f64>, Vec<f64>) {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let w: Vec<f64> = (0..N).map(|_| 200.0 + 700.0 * next()).collect();
    let f: Vec<f64> = w
        .iter()
        .map(|w| 5.7e-5 * w * w * (1.0 + 0.02 * (next() - 0.5)))
        .collect();
    (w, f)
}

/// The QR least-squares solve alone on the design column ω² (what numpy's lstsq does).
#[divan::bench(sample_count = 20)]
fn qr_lstsq_1e6(bencher: divan::Bencher) {
    let (w, f) = data();
    let w2: Vec<f64> = w.iter().map(|v| v * v).collect();
    bencher.bench(|| {
        least_squares("bench", &[divan::black_box(&w2)], divan::black_box(&f)).map(|r| r.coef[0])
    });
}

/// The full through-origin fit: sort by speed, build ω², QR, residuals, R², interval.
#[divan::bench(sample_count = 20)]
fn fit_origin_1e6(bencher: divan::Bencher) {
    let (w, f) = data();
    bencher.bench(|| {
        fit_origin("bench", divan::black_box(&w), divan::black_box(&f)).map(|r| r.k.value)
    });
}
