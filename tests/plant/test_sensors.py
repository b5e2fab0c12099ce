"""Sensors: the compiled model equals the Python reference, and quantisation is to the frame LSBs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from emulator.physics.sensors import Sensors
from emulator.run.adapt import plant_params
from emulator.run.scenario import Scenario


def sensor_params(**cfg):
    """The sensors of a scenario, quantised to the DBC's scales (as the plant gets them)."""
    return plant_params(Scenario.model_validate({"sensors": cfg})).sensors


@pytest.mark.parametrize("cfg", [
    {},
    {"speed_noise_std": 0.5, "current_noise_std": 0.05, "seed": 3},
    {"encoder_bits": 12, "speed_from_encoder": True},
])  # fmt: skip
def test_compiled_sensors_equal_the_python_reference(cfg):
    from numba.core.registry import CPUDispatcher

    from emulator.physics import kernel

    assert isinstance(kernel.sense, CPUDispatcher)  # numba's, not the interpreted reference
    n = 3000
    a = Sensors(sensor_params(**cfg), n, 1e-4)
    b = Sensors(sensor_params(**cfg), n, 1e-4)
    rng = np.random.default_rng(0)
    theta = 0.0
    for k in range(n):
        w = 300 * math.sin(k / 300) + rng.normal(0, 1)
        theta += w * 1e-4
        x = np.array([rng.normal(0, 3), rng.normal(0, 30 if k % 500 == 0 else 5), w, theta - 50.0])
        ya = a.sample(k, float(x[2]), float(x[3]), float(x[0]), float(x[1]))
        yb = b.sample_compiled(k, x)
        assert ya == tuple(int(v) for v in yb), k
    assert a.adc_clips == b.clips > 0


def test_quantisation_to_frame_lsb():
    s = Sensors(sensor_params(), 10, 1e-4)
    speed, angle, i_d, i_q = s.sample_compiled(0, np.array([1.0, -2.5, 73.3, math.pi]))
    assert speed == round(73.3 * 65536)
    assert angle == 32768  # π rad = half a revolution of 65536 counts
    assert (i_d, i_q) == (2048, -5120)
    coarse = Sensors(sensor_params(encoder_bits=10), 10, 1e-4)
    _, angle, _, _ = coarse.sample_compiled(0, np.array([0.0, 0.0, 0.0, 1.0]))
    assert angle % 64 == 0 and angle == int(1.0 / (2 * math.pi) * 1024) * 64
