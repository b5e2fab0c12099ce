"""Where each ring column goes in the Rerun entity tree, and how it is drawn.

One table per ring role (plant, controller). Every known column gets an entity path and a legend
name that carries its unit. Columns not in the tables go under ``/controller/<name>`` (under
``/controller/<role>/<name>`` if that path is already taken). ``k`` and ``t`` are the timelines
(``tick`` and ``sim_time``), not series.

Entity tree (top level): /speed /currents /voltages /load /controller /timing/{plant,ctrl} (µs)
/timing/misses (counts) /bus /plant /events. The blueprint (viz/blueprint.py) shows these subtrees as plots.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = [
    "CTRL",
    "ESO_RAW_ALIASES",
    "ESO_TORQUE_ALIASES",
    "PLANT",
    "Series",
    "map_columns",
    "ring_role",
]

Style = Literal["line", "step", "spiky", "chatter"]
"""line: linear, default aggregation; step: staircase (states, counters, steps of T_L);
spiky: keep the maximum when zoomed out (lateness, execution time); chatter: keep min and max
when zoomed out (switching control, so that chattering stays visible)."""


@dataclass(frozen=True)
class Series:
    """One ring column shown as one scalar series."""

    column: str
    path: str
    label: str
    style: Style = "line"
    visible: bool = True


def _s(path: str, label: str, style: Style = "line", visible: bool = True) -> tuple[str, str, Style, bool]:
    return (path, label, style, visible)


# Plant ring (docs/interfaces.md, "Ring columns"), SI units.
PLANT: dict[str, tuple[str, str, Style, bool]] = {
    "w": _s("/speed/true", "ω true [rad/s]"),
    "w_meas": _s("/speed/measured", "ω measured [rad/s]"),
    "theta": _s("/plant/theta", "θ [rad]"),
    "i_d": _s("/currents/i_d", "i_d [A]"),
    "i_q": _s("/currents/i_q", "i_q [A]"),
    "iq_cmd": _s("/currents/iq_applied", "iq* applied by the drive [A]", "chatter"),
    "i_d_meas": _s("/currents/i_d_meas", "i_d measured [A]", "line", False),
    "i_q_meas": _s("/currents/i_q_meas", "i_q measured [A]", "line", False),
    "u_d": _s("/voltages/u_d", "u_d [V]", "chatter"),
    "u_q": _s("/voltages/u_q", "u_q [V]", "chatter"),
    "u_mag": _s("/voltages/u_mag", "|u| [V]", "chatter"),
    "u_limit": _s("/voltages/u_limit", "|u| limit [V]", "step"),
    "T_L": _s("/load/T_L", "T_L [N·m]", "step"),
    "T_e": _s("/load/T_e", "T_e [N·m]", "chatter"),
    "speed_raw": _s("/bus/raw/speed_raw", "SpeedFeedback.Speed [2^-16 rad/s]"),
    "angle_raw": _s("/bus/raw/angle_raw", "SpeedFeedback.Angle [2π/65536 rad]"),
    "id_raw": _s("/bus/raw/id_raw", "CurrentFeedback.Id [2^-11 A]"),
    "iq_raw": _s("/bus/raw/iq_raw", "CurrentFeedback.Iq [2^-11 A]"),
    "cmd_seq": _s("/bus/raw/cmd_seq", "k of the applied command [tick]", "step"),
    "late": _s("/timing/misses/plant/late", "stale command held [1 = yes]", "spiky"),
    "drive_state": _s("/plant/drive_state", "drive state [0 init 2 run 3 safe 4 fault 5 stop]", "step"),
    "lateness_us": _s("/timing/plant/lateness_us", "plant tick lateness [µs]", "spiky"),
    "exec_us": _s("/timing/plant/exec_us", "plant tick execution [µs]", "spiky"),
    "missed_periods": _s("/timing/misses/plant/missed_periods", "plant missed periods [cumulative]", "step"),
    "overruns": _s("/timing/misses/plant/overruns", "plant overruns [cumulative]", "step"),
    "t_start_us": _s("/timing/plant/clock/t_start_us", "plant tick start since T0 [µs]", "line", False),
    "tx_0x110": _s("/bus/plant/counters/tx_0x110", "SpeedFeedback sent [cumulative]", "line", False),
    "tx_0x120": _s("/bus/plant/counters/tx_0x120", "CurrentFeedback sent [cumulative]", "line", False),
    "tx_0x701": _s("/bus/plant/counters/tx_0x701", "PlantStatus sent [cumulative]", "line", False),
    "rx_0x100": _s("/bus/plant/counters/rx_0x100", "CurrentCommand received [cumulative]", "line", False),
    "rx_0x702": _s("/bus/plant/counters/rx_0x702", "ControllerStatus received [cumulative]", "line", False),
    "fb_status": _s("/bus/plant/feedback_status", "CurrentFeedback state<<8 | flags", "line", False),
    "rx_frames": _s("/bus/counters/rx_frames", "plant rx frames [cumulative]", "step"),
    "rx_bad": _s("/bus/dropped/rx_bad", "plant rx bad frames [cumulative]", "step"),
    "tx_dropped": _s("/bus/dropped/tx_dropped", "plant tx dropped [cumulative]", "step"),
    "faults_injected": _s("/bus/dropped/faults_injected", "faults injected [cumulative]", "step"),
}

# Controller ring: fixed columns, then the firmware's TELEMETRY_FIELDS (SI). The firmware's field
# names are matched against the alias lists below; extend them when TELEMETRY_FIELDS changes.
CTRL: dict[str, tuple[str, str, Style, bool]] = {
    "w_ref": _s("/speed/reference", "ω_ref [rad/s]", "step"),
    "iq_ref": _s("/currents/iq_ref", "iq* [A]", "chatter"),
    "iqref_raw": _s("/bus/raw/iqref_raw", "CurrentCommand.IqRef [2^-16 A]", "chatter"),
    "w_raw": _s("/bus/raw/w_raw", "speed used by the controller [2^-16 rad/s]"),
    "iq_raw_used": _s("/bus/raw/iq_raw_used", "iq used by the controller [2^-16 A]"),
    "iq_seq_used": _s("/bus/raw/iq_seq_used", "k of the current feedback used [tick]", "step"),
    "sat_count": _s("/controller/saturation/sat_count", "saturations [cumulative]", "step"),
    "lateness_us": _s("/timing/ctrl/lateness_us", "controller rx lateness [µs]", "spiky"),
    "exec_us": _s("/timing/ctrl/exec_us", "controller execution, rx to send [µs]", "spiky"),
    "deadline_miss": _s("/timing/misses/ctrl/deadline_miss", "deadline miss [1 = yes]", "spiky"),
    "feedback_timeouts": _s("/timing/misses/ctrl/feedback_timeouts", "feedback timeouts [cumulative]", "step"),
    "t_recv_us": _s("/timing/ctrl/clock/t_recv_us", "y_k received, since T0 [µs]", "line", False),
    "t_send_us": _s("/timing/ctrl/clock/t_send_us", "u_k sent, since T0 [µs]", "line", False),
    "rx_bad": _s("/bus/dropped/ctrl_rx_bad", "controller rx bad frames [cumulative]", "step"),
    # firmware TELEMETRY_FIELDS (firmware_model/qformats.py), SI
    "e": _s("/controller/e", "e = ω_ref − ω [rad/s]"),
    "s": _s("/controller/s", "sliding variable s [rad/s: CSMC ISMC FOSMC; rad/s²: TSMC ASMC STSMC]", "chatter"),
    "integ": _s("/controller/integ", "λ∫e (ISMC), fractional part of s (FOSMC) [rad/s]; di_q*/dt (STSMC) [A/s]"),
    "iq_ff": _s("/controller/iq_ff", "ESO feed-forward −d̂/χ [A]"),
    "iq_unsat": _s("/currents/iq_unsat", "iq* before the ±Imax clamp [A]", "chatter", False),
}
# Other names the firmware might use for the same quantities (first match wins).
_CTRL_ALIASES: dict[tuple[str, ...], tuple[str, str, Style, bool]] = {
    ("eso_w", "w_hat", "z1", "w_est"): _s("/speed/eso", "ω̂ ESO [rad/s]"),
    ("gain", "k_hat", "K_hat", "k_adapt", "adaptive_gain"): _s(
        "/controller/adaptive_gain", "adaptive switching gain Ω [rad/s³]"),
    ("u1", "st_v", "v_st", "u_int"): _s(
        "/controller/super_twisting/u1", "switching integral: ∫sgn term/χ [A]; STSMC u1 [A/s]", "chatter"),
}
ESO_TORQUE_ALIASES = ("TL_hat", "T_L_hat", "eso_TL", "TL_est", "T_hat")
"""ESO load-torque estimate already converted to N·m (shown against T_L)."""
ESO_RAW_ALIASES = ("eso_d", "d_hat", "f_hat", "z2", "d_est")
"""Raw ESO disturbance estimate (rad/s², or the firmware's own unit); shown under /load only if no
N·m estimate is in the ring."""

Role = Literal["plant", "ctrl", "other"]


def ring_role(ring_name: str, columns: tuple[str, ...] | list[str]) -> Role:
    """Role of a ring from its name suffix (``-plant``, ``-ctrl``), else from its columns."""
    low = ring_name.lower()
    if low.endswith(("-plant", "_plant")):
        return "plant"
    if low.endswith(("-ctrl", "_ctrl", "-controller")):
        return "ctrl"
    cols = set(columns)
    if "w_ref" in cols or "iq_ref" in cols:
        return "ctrl"
    if "w" in cols and "i_q" in cols:
        return "plant"
    return "other"


def map_columns(
    role: Role, columns: tuple[str, ...] | list[str], taken: set[str] | None = None, *,
    torque_from_eso: bool = False,
) -> list[Series]:
    """Series for every column of a ring of `role` except the timelines ``k`` and ``t``.

    `taken` (updated in place) holds entity paths already used by other rings, so that two rings
    never write the same path. `torque_from_eso`: the caller derives T̂_L [N·m] from the raw ESO
    estimate itself (viz/derived.py), so the raw one [rad/s²] goes under /load/raw (not plotted).
    """
    taken = set() if taken is None else taken
    cols = [c for c in columns if c not in ("k", "t")]
    table: dict[str, tuple[str, str, Style, bool]] = {}
    if role == "plant":
        table = dict(PLANT)
    elif role == "ctrl":
        table = dict(CTRL)
        for names, spec in _CTRL_ALIASES.items():
            for c in cols:
                if c in names and c not in table:
                    table[c] = spec
                    break
        torque = [c for c in cols if c in ESO_TORQUE_ALIASES]
        raw = [c for c in cols if c in ESO_RAW_ALIASES]
        if raw:
            table[raw[0]] = _s(f"/load/raw/{raw[0]}", "ESO disturbance estimate d̂ [rad/s²]")
        if torque:
            table[torque[0]] = _s("/load/eso", "T̂_L ESO estimate [N·m]", "line")
        elif raw and not torque_from_eso:
            table[raw[0]] = _s("/load/eso_raw", "ESO disturbance estimate d̂ [rad/s²]")
    out: list[Series] = []
    for c in cols:
        if c in table:
            path, label, style, visible = table[c]
        else:
            path, label, style, visible = f"/controller/{c}", c, "line", True
        if path in taken:
            path = f"/controller/{role}/{c}" if path.startswith("/controller/") else f"{path}/{role}"
        n = 2
        base = path
        while path in taken:
            path = f"{base}_{n}"
            n += 1
        taken.add(path)
        out.append(Series(c, path, label, style, visible))
    return out
