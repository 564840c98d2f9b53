#!/usr/bin/env python3
"""NumPy baseline of the case-2 simulation timed by `closed_loop.rs` (for the speed ratio).

The same model and rates as `control` (crate docs): demonstrator vehicle (11.5 kg, four
U8 KV100 + APC 21x10, 44.4 V), exact-ZOH motors at 1 ms with the propeller torque at a
predicted mid-step speed, the vehicle advanced with the acceleration held over the step,
drag and axial inflow, the 4 m/s gust plus 3 m/s constant wind from 100 s; the default
double-loop LADRC (outer 100 Hz, 2nd order; inner 1 kHz, 1st order) and PID. The four
rotors are vectorised with NumPy; the time loop is Python. SciPy is not needed.

Usage: python3 numpy_baseline.py [seconds]   (default 200 s of simulated time)
Prints the wall time per controller and the max |error| after 100 s, to compare with
`thrustlab sim --scenario case2` (ADRC 0.436 m, PID 0.894 m).
"""
import math
import sys
import time

import numpy as np

G0 = 9.80665
RPM2 = (30.0 / math.pi) ** 2


def expm(m):
    """Matrix exponential by scaling and squaring with a Taylor series."""
    norm = np.abs(m).sum(axis=1).max()
    s = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    a = m / 2.0**s
    term = np.eye(len(m))
    out = np.eye(len(m))
    for k in range(1, 21):
        term = term @ a / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


# Vehicle (preset "demonstrator") and motor ("u8-kv100"), propeller ("21x10").
MASS, ROTORS, BATTERY, CDA, RHO, K_AXIAL = 11.5, 4, 44.4, 0.30, 1.225, 0.7
KE = 60.0 / (2 * math.pi * 100.0)
RA, LA, J, B, TF = 0.19, 150e-6, 3.0e-3, 2.0e-5, 0.04
KT_PROP, KQ_PROP, PITCH = 2.8418e-6 * RPM2, 9.262e-8 * RPM2, 10 * 0.0254
DT, OUTER_EVERY = 1e-3, 10
DT_OUT = DT * OUTER_EVERY


def friction(w):
    return TF * np.tanh(w / 1.0)


def steady_state(u):
    a = RA * KQ_PROP / KE
    b = RA * B / KE + KE
    c = RA * TF / KE - u
    return (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)


M4 = np.zeros((4, 4))
M4[0, 0], M4[0, 1], M4[1, 0], M4[1, 1] = -RA / LA, -KE / LA, KE / J, -B / J
M4[0, 2], M4[1, 3] = 1.0 / LA, -1.0 / J
E = expm(M4 * DT)
PHI, GU, GL = E[:2, :2], E[:2, 2], E[:2, 3]

F_MAX = ROTORS * KT_PROP * steady_state(BATTERY) ** 2
W_HOVER = math.sqrt(MASS * G0 / ROTORS / KT_PROP)
I_HOVER = (KQ_PROP * W_HOVER**2 + B * W_HOVER + TF * math.tanh(W_HOVER)) / KE
U_HOVER = RA * I_HOVER + KE * W_HOVER
B0_SPEED = KE / (J * RA)


def wind(t):
    return (4.0 if 100.0 <= t < 120.0 else 0.0) + (3.0 if t >= 100.0 else 0.0)


class Eso:
    """Current-form discrete ESO, all poles at exp(-w_o T); n states, vectorised over k."""

    def __init__(self, n, dt, omega_o, b0, z0):
        order = n - 1
        self.a = np.array([[dt ** (j - i) / math.factorial(j - i) if j >= i else 0.0
                            for j in range(n)] for i in range(n)])
        self.b = np.array([b0 * dt ** (order - i) / math.factorial(order - i) if i < order
                           else 0.0 for i in range(n)])
        beta = math.exp(-omega_o * dt)
        q = 1 - beta
        if n == 2:
            self.l = np.array([1 - beta**2, q * q / dt])
        else:
            self.l = np.array([1 - beta**3, 1.5 * q * q * (1 + beta) / dt, q**3 / dt**2])
        self.z = np.array(z0, dtype=float)

    def update(self, y, u_prev):
        p = self.a @ self.z + np.multiply.outer(self.b, u_prev)
        self.z = p + np.multiply.outer(self.l, y - p[0])


def run(kind, seconds):
    z, vz = 500.0, 0.0
    cur = np.full(ROTORS, I_HOVER)
    om = np.full(ROTORS, W_HOVER)
    weight = MASS * G0
    if kind == "adrc":
        outer = Eso(3, DT_OUT, 10.0, 1.0 / MASS, [z, 0.0, 0.0])
        inner = Eso(2, DT, 80.0, B0_SPEED, [np.full(ROTORS, W_HOVER), np.full(ROTORS, -B0_SPEED * U_HOVER)])
        u_out_prev, u_in = 0.0, np.full(ROTORS, U_HOVER)
    else:
        w, wi = 1.0, 20.0
        kp, ki, kd, tau = 3 * MASS, MASS, 3 * MASS, 0.05
        kpi, kii = 2 * wi / B0_SPEED, wi * wi / B0_SPEED
        integ, deriv, z_prev = 0.0, 0.0, z
        integ_in = np.full(ROTORS, U_HOVER)
    omega_ref = W_HOVER
    max_err = 0.0
    steps = int(round(seconds / DT))
    for k in range(steps):
        t = k * DT
        if k % OUTER_EVERY == 0:
            e = z - 500.0
            if t >= 100.0:
                max_err = max(max_err, abs(e))
            if kind == "adrc":
                outer.update(z, u_out_prev)
                zh = outer.z
                v = (1.0 * (500.0 - zh[0]) - 2.0 * zh[1] - zh[2]) * MASS
                f = min(max(weight + v, 0.0), F_MAX)
                u_out_prev = f - weight
            else:
                err = 500.0 - z
                deriv = (tau * deriv - kd * (z - z_prev)) / (tau + DT_OUT)
                z_prev = z
                base = weight + kp * err + deriv
                cand = integ + ki * err * DT_OUT
                un = base + cand
                if not ((un > F_MAX and err > 0) or (un < 0 and err < 0)):
                    integ = min(max(cand, -weight), F_MAX - weight)
                f = min(max(base + integ, 0.0), F_MAX)
            omega_ref = math.sqrt(max(f, 0.0) / (ROTORS * KT_PROP))
        if kind == "adrc":
            inner.update(om, u_in)
            zi = inner.z
            u_in = np.clip((20.0 * (omega_ref - zi[0]) - zi[1]) / B0_SPEED, 0.0, BATTERY)
            u = u_in
        else:
            err = omega_ref - om
            base = kpi * err
            cand = integ_in + kii * err * DT
            un = base + cand
            hold = ((un > BATTERY) & (err > 0)) | ((un < 0) & (err < 0))
            integ_in = np.where(hold, integ_in, np.clip(cand, 0.0, BATTERY))
            u = np.clip(base + integ_in, 0.0, BATTERY)
        w = wind(t)
        v_rel = vz - w
        thrust = np.maximum(KT_PROP * om * om - K_AXIAL * KT_PROP * om * v_rel * 2 * math.pi / PITCH, 0.0)
        rel = w - vz
        acc = (thrust.sum() + 0.5 * RHO * CDA * rel * abs(rel)) / MASS - G0
        free_i = PHI[0, 0] * cur + PHI[0, 1] * om + GU[0] * u
        free_w = PHI[1, 0] * cur + PHI[1, 1] * om + GU[1] * u
        tq = KQ_PROP * om * np.abs(om) + friction(om)
        pred_w = free_w + GL[1] * tq
        mid = 0.5 * (om + pred_w)
        tq = KQ_PROP * mid * np.abs(mid) + friction(mid)
        cur, om = free_i + GL[0] * tq, free_w + GL[1] * tq
        z += vz * DT + 0.5 * acc * DT * DT
        vz += acc * DT
    return max_err


def main():
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 200.0
    for kind in ("adrc", "pid"):
        t0 = time.perf_counter()
        err = run(kind, seconds)
        dt = time.perf_counter() - t0
        print(f"{kind}: {seconds:.0f} s simulated in {dt:.2f} s wall "
              f"(real-time factor {seconds / dt:.1f}); max |error| after 100 s = {err:.4f} m")


if __name__ == "__main__":
    main()
