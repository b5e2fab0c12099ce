"""Sensors as an encoder and ADCs give them, quantised to the raw integers of the feedback frames.

* angle: an encoder of 2^bits counts per mechanical revolution, sent as an ``angle_bits`` angle
  (with fewer encoder bits the low bits are zero);
* speed: the true speed plus seeded Gaussian noise, or (``speed_from_encoder``) the M-method
  Δcounts/Ts of the quantised angle; sent in counts of ``speed_lsb``, clipped to ``speed_range``;
* currents: i_d, i_q plus seeded Gaussian noise, sent in counts of ``current_lsb``; the ADC clips
  at ``current_range`` and clips are counted.

The LSBs and ranges are the feedback frames' (emulator.run.adapt takes them from the DBC). Noise
is drawn once per run from ``seed`` (one value per tick and channel), so a run is reproducible and
lockstep replays it exactly.
"""

from __future__ import annotations

import math

import numpy as np

from emulator.physics import kernel
from emulator.physics.params import SensorParams

TWO_PI = 2.0 * math.pi


class Sensors:
    """Turns the plant state at t_k into the raw integers of the feedback frames."""

    def __init__(self, cfg: SensorParams, n_ticks: int, Ts: float) -> None:
        self.Ts = Ts
        self.bits = cfg.encoder_bits
        self.counts = 1 << cfg.encoder_bits
        self.shift = cfg.angle_bits - cfg.encoder_bits
        self.from_encoder = cfg.speed_from_encoder
        self.speed_per_count = 1.0 / cfg.speed_lsb
        self.current_per_count = 1.0 / cfg.current_lsb
        self.speed_min, self.speed_max = cfg.speed_range
        self.current_min, self.current_max = cfg.current_range
        rng = np.random.default_rng(cfg.seed)
        n = n_ticks + 1
        # pre-drawn noise, as Python float lists: indexing a list is cheaper than a numpy array
        self.noise_w = (
            (rng.standard_normal(n) * cfg.speed_noise_std).tolist() if cfg.speed_noise_std else None
        )
        if cfg.current_noise_std:
            self.noise_d = (rng.standard_normal(n) * cfg.current_noise_std).tolist()
            self.noise_q = (rng.standard_normal(n) * cfg.current_noise_std).tolist()
        else:
            self.noise_d = self.noise_q = None
        self.last_count: int | None = None
        self.adc_clips = 0  # current samples clipped at the int16 range
        self.speed_clips = 0
        # the same model for the compiled kernel (kernel.sense): arrays, not lists
        S = np.zeros(kernel.N_SENSOR_PARAMS)
        S[kernel.S_COUNTS], S[kernel.S_SHIFT], S[kernel.S_FROM_ENC], S[kernel.S_TS] = (
            self.counts, self.shift, float(self.from_encoder), Ts)
        S[kernel.S_NOISE] = float(self.noise_w is not None or self.noise_d is not None)
        S[kernel.S_SPEED_SCALE], S[kernel.S_SPEED_LSB] = self.speed_per_count, cfg.speed_lsb
        S[kernel.S_SPEED_MIN], S[kernel.S_SPEED_MAX] = cfg.speed_range
        S[kernel.S_CURRENT_SCALE], S[kernel.S_CURRENT_LSB] = self.current_per_count, cfg.current_lsb
        S[kernel.S_CURRENT_MIN], S[kernel.S_CURRENT_MAX] = cfg.current_range
        self.S = S
        zeros = np.zeros(n)
        self.nw = np.asarray(self.noise_w, dtype=np.float64) if self.noise_w is not None else zeros
        self.nd = np.asarray(self.noise_d, dtype=np.float64) if self.noise_d is not None else zeros
        self.nq = np.asarray(self.noise_q, dtype=np.float64) if self.noise_q is not None else zeros
        self.st = np.zeros(4, dtype=np.int64)
        self._sense = kernel.sense

    def sample_compiled(self, k: int, x: np.ndarray) -> tuple[int, int, int, int]:
        """:meth:`sample` by the compiled kernel, from the state vector x (i_d, i_q, ω, θ, …)."""
        return self._sense(x, self.S, k, self.nw, self.nd, self.nq, self.st)

    @property
    def clips(self) -> int:
        """ADC clips of either path."""
        return self.adc_clips + int(self.st[2])

    def sample(self, k: int, w: float, theta: float, i_d: float, i_q: float) -> tuple[int, int, int, int]:
        """(speed_raw, angle_raw, id_raw, iq_raw) at tick k, in counts of the frames' signals."""
        count = int((theta % TWO_PI) * self.counts / TWO_PI) % self.counts  # floor: encoder edge count
        angle_raw = count << self.shift
        if self.from_encoder:
            last = self.last_count
            dc = 0 if last is None else (count - last + self.counts // 2) % self.counts - self.counts // 2
            w_meas = dc * TWO_PI / self.counts / self.Ts
            self.last_count = count
        else:
            w_meas = w
        if self.noise_w is not None:
            w_meas += self.noise_w[k]
        speed_raw = round(w_meas * self.speed_per_count)
        if speed_raw > self.speed_max or speed_raw < self.speed_min:
            speed_raw = self.speed_max if speed_raw > 0 else self.speed_min
            self.speed_clips += 1
        if self.noise_d is not None:
            i_d += self.noise_d[k]
            i_q += self.noise_q[k]
        id_raw = round(i_d * self.current_per_count)
        iq_raw = round(i_q * self.current_per_count)
        lo, hi = self.current_min, self.current_max
        if id_raw > hi or id_raw < lo:
            id_raw = hi if id_raw > 0 else lo
            self.adc_clips += 1
        if iq_raw > hi or iq_raw < lo:
            iq_raw = hi if iq_raw > 0 else lo
            self.adc_clips += 1
        return speed_raw, angle_raw, id_raw, iq_raw
