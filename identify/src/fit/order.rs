//! Putting paired samples in speed order, in close to linear time.
//!
//! The runs test reads the residuals in speed order, so every through-origin fit sorts its
//! points by speed first. For large inputs the points are distributed into at most 1024
//! buckets by value (between the smallest and largest speed; the bucket of a speed never
//! decreases as the speed grows), and each bucket in turn, in cache, until about eight
//! points remain, which are sorted by insertion. Small inputs, or speeds that are not all
//! finite, use the standard library's stable sort. Either way the order is that of
//! [`f64::total_cmp`] and stable (equal speeds keep their order).

/// Below this many points the standard library's stable sort is used.
const BUCKET_MIN_LEN: usize = 2048;
/// Points per bucket on average.
const POINTS_PER_BUCKET: usize = 8;
/// Buckets per distribution at most: few enough that the writes into them stay in cache,
/// so a large input goes through two levels of buckets.
const MAX_BUCKETS: usize = 1024;
/// Segments up to this size are sorted by insertion.
const INSERTION_MAX_LEN: usize = 32;
/// From this many points the top-level buckets are sorted on two threads.
const PARALLEL_MIN_LEN: usize = 1 << 17;
/// Levels of buckets before a segment is handed to the standard sort (speeds spread so
/// unevenly that a level barely splits them).
const MAX_DEPTH: usize = 4;

/// The pairs `(speeds[i], values[i])` sorted by speed (stable, in the order of
/// [`f64::total_cmp`]), as two vectors. Pairs beyond the shorter slice are ignored.
pub(crate) fn sort_by_speed(speeds: &[f64], values: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = speeds.len().min(values.len());
    let (speeds, values) = (&speeds[..n], &values[..n]);
    if speeds.is_sorted_by(|a, b| a.total_cmp(b).is_le()) {
        return (speeds.to_vec(), values.to_vec());
    }
    if n < BUCKET_MIN_LEN || !speeds.iter().all(|x| x.is_finite()) {
        let mut out = (speeds.to_vec(), values.to_vec());
        standard_sort(&mut out.0, &mut out.1);
        return out;
    }
    let mut out = (vec![0.0; n], vec![0.0; n]);
    let bounds = distribute(speeds, values, range(speeds), &mut out.0, &mut out.1);
    let (speeds_out, values_out) = (&mut out.0[..], &mut out.1[..]);
    if n >= PARALLEL_MIN_LEN {
        // The buckets are independent: the upper half goes to a second thread (the same
        // result, whichever finishes first).
        let k = bounds.partition_point(|&b| b < n / 2).min(bounds.len() - 1);
        let split = bounds[k];
        let upper: Vec<usize> = bounds[k..].iter().map(|b| b - split).collect();
        let (s_lo, s_hi) = speeds_out.split_at_mut(split);
        let (v_lo, v_hi) = values_out.split_at_mut(split);
        let upper_half = std::sync::Mutex::new(Some((s_hi, v_hi)));
        // Runs once, on whichever thread takes the upper half first.
        let sort_upper = || {
            let taken = upper_half.lock().ok().and_then(|mut half| half.take());
            if let Some((s, v)) = taken {
                sort_buckets(s, v, &upper);
            }
        };
        std::thread::scope(|scope| {
            let spawned = std::thread::Builder::new().spawn_scoped(scope, sort_upper);
            sort_buckets(s_lo, v_lo, &bounds[..=k]);
            if spawned.is_err() {
                // No second thread to be had: this one sorts the upper half too.
                sort_upper();
            }
        });
    } else {
        sort_buckets(speeds_out, values_out, &bounds);
    }
    out
}

/// Sorts every bucket `bounds[i]..bounds[i + 1]` of the segment in place.
fn sort_buckets(speeds: &mut [f64], values: &mut [f64], bounds: &[usize]) {
    // Each top-level bucket is small: it is sorted through a scratch of its size.
    let largest = bounds.windows(2).map(|b| b[1] - b[0]).max().unwrap_or(0);
    let mut scratch = (vec![0.0; largest], vec![0.0; largest]);
    for b in bounds.windows(2) {
        let (s, e) = (b[0], b[1]);
        sort_segment(
            &mut speeds[s..e],
            &mut values[s..e],
            &mut scratch.0,
            &mut scratch.1,
            1,
        );
    }
}

/// The standard library's stable sort of the pairs, in place.
fn standard_sort(speeds: &mut [f64], values: &mut [f64]) {
    let mut pairs: Vec<(f64, f64)> = speeds.iter().copied().zip(values.iter().copied()).collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    for ((s, v), (x, y)) in speeds.iter_mut().zip(values.iter_mut()).zip(pairs) {
        *s = x;
        *v = y;
    }
}

/// Stable insertion sort: a point moves only past strictly larger speeds.
fn insertion_sort(speeds: &mut [f64], values: &mut [f64]) {
    for i in 1..speeds.len() {
        let (x, y) = (speeds[i], values[i]);
        let mut j = i;
        while j > 0 && speeds[j - 1].total_cmp(&x).is_gt() {
            speeds[j] = speeds[j - 1];
            values[j] = values[j - 1];
            j -= 1;
        }
        speeds[j] = x;
        values[j] = y;
    }
}

/// The smallest and the largest speed.
fn range(speeds: &[f64]) -> (f64, f64) {
    speeds
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        })
}

/// Distributes finite speeds (and their values, in input order within a bucket) into
/// buckets by value over their range `(lo, hi)`, from `src` into `dst`; returns the bucket
/// boundaries. The bucket of a speed never decreases as the speed grows: every step is
/// monotonic, rounding included.
fn distribute(
    src_s: &[f64],
    src_v: &[f64],
    (lo, hi): (f64, f64),
    dst_s: &mut [f64],
    dst_v: &mut [f64],
) -> Vec<usize> {
    let n = src_s.len();
    let buckets = (n / POINTS_PER_BUCKET).clamp(2, MAX_BUCKETS);
    // A range that overflows gives a zero scale, hence one bucket: slow, still correct.
    let scale = buckets as f64 / (hi - lo);
    let bucket = |x: f64| (((x - lo) * scale) as usize).min(buckets - 1);
    let mut start = vec![0usize; buckets + 1];
    for &x in src_s {
        start[bucket(x) + 1] += 1;
    }
    for i in 0..buckets {
        start[i + 1] += start[i];
    }
    let mut next = start.clone();
    for (&x, &y) in src_s.iter().zip(src_v) {
        let slot = &mut next[bucket(x)];
        dst_s[*slot] = x;
        dst_v[*slot] = y;
        *slot += 1;
    }
    start
}

/// Sorts one segment in place, with `tmp` (at least as long) as scratch.
fn sort_segment(
    speeds: &mut [f64],
    values: &mut [f64],
    tmp_s: &mut [f64],
    tmp_v: &mut [f64],
    depth: usize,
) {
    let n = speeds.len();
    if n <= INSERTION_MAX_LEN {
        insertion_sort(speeds, values);
        return;
    }
    let (lo, hi) = range(speeds);
    // Equal speeds (or only zeros of both signs), or too deep: the standard sort (which is
    // linear on runs that are already in order).
    if lo == hi || depth >= MAX_DEPTH {
        standard_sort(speeds, values);
        return;
    }
    let (tmp_s, tmp_v) = (&mut tmp_s[..n], &mut tmp_v[..n]);
    let bounds = distribute(speeds, values, (lo, hi), tmp_s, tmp_v);
    speeds.copy_from_slice(tmp_s);
    values.copy_from_slice(tmp_v);
    for b in bounds.windows(2) {
        let (s, e) = (b[0], b[1]);
        sort_segment(
            &mut speeds[s..e],
            &mut values[s..e],
            tmp_s,
            tmp_v,
            depth + 1,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference: the standard stable sort of the pairs.
    fn reference(speeds: &[f64], values: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let mut pairs: Vec<(f64, f64)> =
            speeds.iter().copied().zip(values.iter().copied()).collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        pairs.into_iter().unzip()
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    fn pseudo_random(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 11) as f64 / (1u64 << 53) as f64
            })
            .collect()
    }

    /// `sort_by_speed` gives bit for bit the standard stable sort of the pairs.
    fn check(speeds: &[f64]) {
        // The values record the input position, so a change of order among ties shows.
        let values: Vec<f64> = (0..speeds.len()).map(|i| i as f64).collect();
        let (ws, vs) = sort_by_speed(speeds, &values);
        let (wr, vr) = reference(speeds, &values);
        assert_eq!(bits(&ws), bits(&wr));
        assert_eq!(bits(&vs), bits(&vr));
    }

    #[test]
    fn bucket_order_is_the_stable_sort_order() {
        let n = 50_000;
        let u = pseudo_random(2 * n, 0x9E37_79B9_7F4A_7C15);
        // Continuous speeds over two binary orders of magnitude.
        check(&u[..n].iter().map(|r| 200.0 + 700.0 * r).collect::<Vec<_>>());
        // Many ties (0.5 rad/s steps), negative speeds, both zeros.
        let mut ties: Vec<f64> = u[n..]
            .iter()
            .map(|r| (1800.0 * r).round() * 0.5 - 10.0)
            .collect();
        ties[7] = -0.0;
        ties[8] = 0.0;
        check(&ties);
        // Clustered: nine points in ten at one speed fill one bucket far past insertion size.
        let clustered: Vec<f64> = u[..n]
            .iter()
            .enumerate()
            .map(|(i, r)| if i % 10 == 0 { 1000.0 * r } else { 300.0 })
            .collect();
        check(&clustered);
        // Large enough for the second thread.
        let large = pseudo_random(PARALLEL_MIN_LEN + 12_345, 3);
        check(&large.iter().map(|r| 200.0 + 700.0 * r).collect::<Vec<_>>());
        // Spread over 300 binary orders of magnitude: most levels split off only the top.
        check(
            &(0..n)
                .map(|i| 2f64.powi((i * 7919 % 601) as i32 - 300))
                .collect::<Vec<_>>(),
        );
        // A range too wide to scale, and a non-finite speed (the standard sort).
        let mut wide = ties.clone();
        wide[3] = -1.5e308;
        wide[4] = 1.5e308;
        check(&wide);
        wide[5] = f64::NAN;
        wide[6] = f64::NEG_INFINITY;
        check(&wide);
    }

    #[test]
    fn short_sorted_and_ragged_inputs() {
        assert_eq!(
            sort_by_speed(&[3.0, 1.0, 2.0], &[30.0, 10.0, 20.0, 99.0]),
            (vec![1.0, 2.0, 3.0], vec![10.0, 20.0, 30.0])
        );
        let sorted: Vec<f64> = (0..5000).map(f64::from).collect();
        let (w, v) = sort_by_speed(&sorted, &sorted);
        assert_eq!((w, v), (sorted.clone(), sorted));
        assert_eq!(sort_by_speed(&[], &[1.0]), (vec![], vec![]));
    }
}
