"""make_controller: the one entry point (docs/interfaces.md, "firmware_model API")."""

from __future__ import annotations

from firmware_model.build import build_fixed
from firmware_model.params import resolve
from firmware_model.smc_float import FLOAT_CLASSES

ARITHMETICS = ("fixed", "float")


def make_controller(
    name: str,
    controller_cfg: dict | None,
    motor_cfg: dict,
    Ts: float,
    i_max: float,
    arithmetic: str = "fixed",
):
    """A configured controller.

    name: one of CONTROLLER_NAMES; controller_cfg: {"name", "gains": {...}, "eso": {"enabled",
    "bandwidth" [rad/s], "input": "measured"|"command"}}; motor_cfg: R, L, psi_f, p, J, B (SI);
    Ts [s]; i_max [A]. ``arithmetic="fixed"``: step(wref_q16, w_q16, iq_q16) -> iqref_q16 (ints);
    ``"float"``: the float twin, step(wref [rad/s], w [rad/s], iq [A]) -> iq* [A].
    Raises ValueError (one line) on any invalid input.
    """
    if arithmetic not in ARITHMETICS:
        raise ValueError(f"arithmetic must be one of {', '.join(ARITHMETICS)}, got {arithmetic!r}")
    design = resolve(name, controller_cfg, motor_cfg, Ts, i_max)
    if arithmetic == "float":
        return FLOAT_CLASSES[name](design)
    return build_fixed(design)
