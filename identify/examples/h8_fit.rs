//! Temporary: timing of fit_origin, and the new least squares against the previous code.
#![allow(missing_docs, clippy::unwrap_used)]
use faer::Mat;
use faer::prelude::SolveLstsq;
use identify::fit::linalg::least_squares;
use identify::fit::propeller_fit::fit_origin;

fn old_ls(columns: &[&[f64]], y: &[f64]) -> (Vec<f64>, Vec<f64>, f64) {
    let n = y.len();
    let p = columns.len();
    let x = Mat::from_fn(n, p, |i, j| columns[j][i]);
    let b = Mat::from_fn(n, 1, |i, _| y[i]);
    let qr = x.qr();
    let sol = qr.solve_lstsq(&b);
    let coef: Vec<f64> = (0..p).map(|j| sol[(j, 0)]).collect();
    let r = qr.thin_R();
    let rd = (0..p).map(|j| r[(j, j)]).collect();
    let residuals: Vec<f64> = (0..n)
        .map(|i| y[i] - (0..p).map(|j| columns[j][i] * coef[j]).sum::<f64>())
        .collect();
    (coef, rd, residuals.iter().map(|e| e * e).sum())
}

fn main() {
    let n = 1_000_000;
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = || { state ^= state << 13; state ^= state >> 7; state ^= state << 17; (state >> 11) as f64 / (1u64 << 53) as f64 };
    let w: Vec<f64> = (0..n).map(|_| 200.0 + 700.0 * next()).collect();
    let f: Vec<f64> = w.iter().map(|w| 5.7e-5 * w * w * (1.0 + 0.02 * (next() - 0.5))).collect();
    for m in [10usize, 3000, 1_000_000] {
        let w2: Vec<f64> = w[..m].iter().map(|v| v * v).collect();
        let w3: Vec<f64> = w[..m].iter().map(|v| v * v * v).collect();
        let ones = vec![1.0; m];
        for cols in [vec![&w2[..]], vec![&w2[..], &w3[..]], vec![&w[..m], &ones[..], &w2[..]]] {
            let (c, _rd, rss) = old_ls(&cols, &f[..m]);
            let new = least_squares("x", &cols, &f[..m]).unwrap();
            assert_eq!(c, new.coef, "m={m} p={}", cols.len());
            assert_eq!(rss.to_bits(), new.rss.to_bits());
            println!("m={m} p={} identical coef {:?}", cols.len(), c);
        }
    }
    let w2: Vec<f64> = w.iter().map(|v| v * v).collect();
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let a = Mat::from_fn(n, 1, |i, _| w2[i]);
        let t1 = t.elapsed();
        let t = std::time::Instant::now();
        let b = faer::MatRef::from_column_major_slice(&w2, n, 1).to_owned();
        let t2 = t.elapsed();
        let t = std::time::Instant::now();
        let c = least_squares("x", &[&w2], &f).unwrap();
        let t3 = t.elapsed();
        let t = std::time::Instant::now();
        let d = old_ls(&[&w2], &f);
        let t4 = t.elapsed();
        println!("from_fn {t1:?} to_owned {t2:?} new ls {t3:?} old ls {t4:?}");
        std::hint::black_box((a, b, c, d));
    }
    let mut best = f64::MAX;
    for _ in 0..15 {
        let t = std::time::Instant::now();
        let r = fit_origin("x", &w, &f).unwrap();
        best = best.min(t.elapsed().as_secs_f64());
        std::hint::black_box(r);
    }
    println!("fit_origin best {:.2} ms", best * 1e3);
}
