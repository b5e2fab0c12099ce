"""firmware_model: the controller half of the emulator pair, written as MCU/DSP firmware would be.

The paper's six sliding-mode speed controllers and a linear ESO in fixed-point integers (see
QFORMATS.md), each with a float twin written from the paper's equations for tests. Their
parameters (laws.py) come in two shipped gain sets, ``paper`` and ``tuned`` (gain_sets.py).

    from firmware_model import CONTROLLER_NAMES, make_controller
    ctrl = make_controller("super_twisting", {"gains": "paper"}, motor_cfg, 1e-4, 10.0)
    iqref_q16 = ctrl.step(wref_q16, w_q16, iq_q16)
"""

from firmware_model.factory import make_controller
from firmware_model.gain_sets import BUILTIN_SETS, GainsError, gain_set, resolve_gains, write_gains_file
from firmware_model.laws import CONTROLLER_NAMES, LAWS, PAPER_NAMES, TABLE_GAINS, law_params
from firmware_model.params import default_gains, validate_gains

__all__ = [
    "BUILTIN_SETS",
    "CONTROLLER_NAMES",
    "LAWS",
    "PAPER_NAMES",
    "TABLE_GAINS",
    "GainsError",
    "default_gains",
    "gain_set",
    "law_params",
    "make_controller",
    "resolve_gains",
    "validate_gains",
    "write_gains_file",
]
