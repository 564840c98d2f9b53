"""Baseline for benches/fit.rs: numpy's lstsq on the same problem size (10^6 samples, one
through-origin column w^2). Run: python3 identify/benches/numpy_baseline.py
(needs numpy; not part of the test suite)."""

import time

import numpy as np

N = 1_000_000
rng = np.random.default_rng(1)
w = 200.0 + 700.0 * rng.random(N)
f = 5.7e-5 * w**2 * (1.0 + 0.02 * (rng.random(N) - 0.5))
x = (w**2)[:, None]

for name, fn in [
    ("lstsq (design column prebuilt)", lambda: np.linalg.lstsq(x, f, rcond=None)),
    ("w^2 + lstsq", lambda: np.linalg.lstsq((w**2)[:, None], f, rcond=None)),
]:
    fn()
    times = []
    for _ in range(20):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    times.sort()
    print(f"numpy {name}: median {times[len(times) // 2] * 1e3:.2f} ms, fastest {times[0] * 1e3:.2f} ms (N = {N})")
