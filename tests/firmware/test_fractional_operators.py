"""FOSMC's fractional operators: the firmware's Grünwald–Letnikov MACs against the closed forms of
D^q t^p, and no kick of i_q* when a sample leaves the memory beyond what the GL weights predict."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_model import make_controller
from firmware_model.build import fractional_weights
from firmware_model.mac import SampleRing, mac, weight_vector
from firmware_model.tables import gl_weights
from tests.firmware.plant_sim import CHI, LSB, MOTOR

H = 1e-4  # the control period [s]
ALPHA, BETA = 0.8, 0.7  # the paper's orders


def closed_form(q: float, p: float, t: np.ndarray) -> np.ndarray:
    """D^q of t^p from 0 (Riemann–Liouville = Grünwald–Letnikov for t^p, p > −1)."""
    return math.gamma(p + 1.0) / math.gamma(p + 1.0 - q) * t ** (p - q)


def run_macs(g: dict, e: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, float, float]:
    """S and T [rad/s, rad/s²] of the firmware's two MACs over the samples e [rad/s] (taken in Q16),
    and the most the Q16 rounding of the samples can move each through its weights (½ LSB·Σ|w|)."""
    (sw, qd), (tw, qt) = fractional_weights(g, H, n)
    ws, wt = weight_vector(sw), weight_vector(tw)
    ring = SampleRing(n)
    S, T = [], []
    for x in e:
        ring.push(round(float(x) * 65536.0))
        S.append(mac(ws, ring.window()) * 2.0 ** -(qd + 16))
        T.append(mac(wt, ring.window()) * 2.0 ** -(qt + 16))
    noise_s = 0.5 * LSB * float(np.sum(np.abs(ws))) * 2.0**-qd
    noise_t = 0.5 * LSB * float(np.sum(np.abs(wt))) * 2.0**-qt
    return np.array(S), np.array(T), noise_s, noise_t


@pytest.mark.parametrize(
    ("ki", "kd", "p", "q_s", "q_t"),
    [
        (1.0, 0.0, 1.0, -ALPHA, 1.0 - ALPHA),  # D^(−0.8) t and D^(0.2) t
        (0.0, 1.0, 1.0, BETA, 1.0 + BETA),  # D^(0.7) t and D^(1.7) t
        (0.0, 1.0, 2.0, BETA, 1.0 + BETA),  # D^(0.7) t² and D^(1.7) t²
        (1.0, 0.0, 0.5, -ALPHA, 1.0 - ALPHA),  # D^(−0.8) √t and D^(0.2) √t
    ],
)
def test_the_firmware_macs_match_the_closed_forms_of_t_to_the_p(ki, kd, p, q_s, q_t):
    n = 2000  # every sample since t0 stays in the memory: the printed GL sum
    t = np.arange(n) * H
    e = 500.0 * (t / t[-1]) ** p  # rad/s, within the history's ±1024
    S, T, noise_s, noise_t = run_macs({"ki": ki, "kd": kd, "alpha": ALPHA, "beta": BETA}, e, n)
    scale = 500.0 / t[-1] ** p
    sel = slice(n // 2, n)  # away from t0, where GL's O(h) error is relatively largest
    for got, q, noise in ((S, q_s, noise_s), (T, q_t, noise_t)):
        want = scale * closed_form(q, p, t[sel])
        # GL is first-order in h (~|q|·h/t here, below 0.2 %) + the samples' Q16 rounding seen
        # through the weights (large for D^(1.7): its weights carry h^(−1.7))
        err = np.abs(got[sel] - want)
        assert np.all(err <= 2e-3 * np.abs(want) + noise), (q, p, float(np.max(err / np.abs(want))), noise)


def test_a_sample_leaving_the_memory_moves_iq_by_its_own_last_weight_only():
    n = 256
    g = {"base": "paper", "memory": n, "ks": 0.0, "w": 40.0}
    ctrl = make_controller("fractional", {"gains": g, "eso": {"enabled": False}}, MOTOR, H, 10.0)
    E = 1.0  # a constant error of 1 rad/s from t0 (the first command stays below ±Imax)
    iq = [ctrl.step(round(E / LSB), 0, 0) * LSB for _ in range(n + 40)]
    du = np.diff(iq)
    # the GL weights' prediction: with e constant, the step at k adds (w·d_k + c_k)·E/χ; once
    # the memory is full (k ≥ N) nothing is added and nothing but the oldest weight is lost
    ki, kd = 30.0, 0.002  # the paper's
    d = ki * H**ALPHA * np.array(gl_weights(-ALPHA, n)) + kd * H**-BETA * np.array(gl_weights(BETA, n))
    c = ki * H ** (ALPHA - 1.0) * np.array(gl_weights(1.0 - ALPHA, n)) + kd * H ** (-1.0 - BETA) * np.array(
        gl_weights(1.0 + BETA, n))  # fmt: skip
    last = abs(g["w"] * d[-1] + c[-1]) * E / CHI  # [A]: what the oldest sample carried
    jump = abs(du[n] - du[n - 1])  # the change of slope where the first sample leaves
    assert jump <= last + 4 * LSB, (jump, last)
    assert np.all(np.abs(du[n:]) <= 4 * LSB)  # the memory is full: i_q* holds still
    # the backward difference of the truncated S (the other way to form T) would carry
    # −d_(N−1)·e_(k−N)/h at this sample: far above what is allowed here
    kick = abs(d[-1]) * E / (H * CHI)
    assert kick > 20 * (last + 4 * LSB), (kick, last)
