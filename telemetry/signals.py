"""Every telemetry signal, declared once: its ring column, unit, series path and legend.

The plant's and the controller's telemetry rings hold these columns in this order (the nodes write
their rows in it); the viz takes each series path and legend from here; signals.parquet takes the
units (and the controller's stored names); docs/interfaces.md's table is :func:`markdown_table`
(a test keeps them equal). ``k`` and ``t`` are the rings' index columns and the recording's
timelines (``tick``, ``sim_time``), not series.

Units: SI (rad/s, rad, A, V, N·m, s); µs for timing; ``count`` for counters (cumulative unless
said); raw bus integers in counts of their DBC signal's LSB; ``1`` for flags and states.

Series paths (top level): /speed /currents /voltages /load /controller /timing/{plant,ctrl} (µs)
/timing/misses (counts) /bus /plant. A series path names a series and places it in a plot (the
blueprint's plot of that subtree, viz/blueprint.py); the recording stores the series of one ring
as fields of one entity (viz/layout.py), so a path is not a Rerun entity.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Literal

from canbus.frames import NodeState

__all__ = [
    "CONTROLLER_BASE",
    "CONTROLLER_COLUMNS",
    "CONTROLLER_SIGNALS",
    "CONTROLLER_TAIL",
    "PLANT_COLUMNS",
    "PLANT_SIGNALS",
    "Signal",
    "Style",
    "controller_columns",
    "markdown_table",
    "stored_name",
    "units",
]

Style = Literal["line", "step", "spiky", "chatter"]
"""line: linear, default aggregation; step: staircase (states, counters, steps of T_L);
spiky: keep the maximum when zoomed out (lateness, execution time); chatter: keep min and max
when zoomed out (switching control, so that chattering stays visible)."""


@dataclass(frozen=True, slots=True)
class Signal:
    """One ring column."""

    name: str  # ring column
    unit: str  # of its values (see the module docstring)
    path: str | None  # series path: its plot and its name in readers (None: an index column)
    label: str  # legend, without the unit
    style: Style = "line"
    visible: bool = True  # shown by default in its plot
    stored: str | None = None  # its name in signals.parquet, when it differs (controller columns)
    note: str | None = None  # shown in the legend's brackets instead of the unit
    recorded: bool = True  # in recording.rrd (False: signals.parquet only, e.g. absolute clocks)

    @property
    def integer(self) -> bool:
        """True when its values are integers by construction (counters, ticks, flags and states, raw
        bus integers): the recording stores them as int32."""
        return self.unit in ("count", "tick", "1") or self.unit.startswith(("2^-", "2π/"))

    @property
    def legend(self) -> str:
        """The legend with its unit (or note) in brackets."""
        return f"{self.label} [{self.note or self.unit}]"


_STATES = " ".join(f"{m.value} {m.name.lower()}" for m in NodeState)
_S = Signal

PLANT_SIGNALS: tuple[Signal, ...] = (
    _S("k", "tick", None, "tick index"),
    _S("t", "s", None, "time t_k = k·Ts"),
    # the kernel's telemetry block (emulator.physics.kernel.PHYS_COLUMNS), in its order
    _S("w", "rad/s", "/speed/true", "ω true"),
    _S("theta", "rad", "/plant/theta", "θ"),
    _S("i_d", "A", "/currents/i_d", "i_d"),
    _S("i_q", "A", "/currents/i_q", "i_q"),
    _S("u_d", "V", "/voltages/u_d", "u_d", "chatter"),
    _S("u_q", "V", "/voltages/u_q", "u_q", "chatter"),
    _S("u_mag", "V", "/voltages/u_mag", "|u|", "chatter"),
    _S("T_e", "N·m", "/load/T_e", "T_e", "chatter"),
    _S("w_meas", "rad/s", "/speed/measured", "ω measured"),
    _S("i_d_meas", "A", "/currents/i_d_meas", "i_d measured", visible=False),
    _S("i_q_meas", "A", "/currents/i_q_meas", "i_q measured", visible=False),
    _S("speed_raw", "2^-16 rad/s", "/bus/raw/speed_raw", "SpeedFeedback.Speed"),
    _S("angle_raw", "2π/65536 rad", "/bus/raw/angle_raw", "SpeedFeedback.Angle"),
    _S("id_raw", "2^-11 A", "/bus/raw/id_raw", "CurrentFeedback.Id"),
    _S("iq_raw", "2^-11 A", "/bus/raw/iq_raw", "CurrentFeedback.Iq"),
    # the node's
    _S("iq_cmd", "A", "/currents/iq_applied", "iq* given to the drive (0 unless running; the drive clamps it to ±Imax)", "chatter"),
    _S("u_limit", "V", "/voltages/u_limit", "|u| limit Vdc/√3", "step"),
    _S("T_L", "N·m", "/load/T_L", "T_L", "step"),
    _S("cmd_seq", "tick", "/bus/raw/cmd_seq", "k of the applied command (−1 none)", "step"),
    _S("late", "1", "/timing/misses/plant/late", "stale command held", "spiky", note="1 = yes"),
    _S("drive_state", "1", "/plant/drive_state", "drive state", "step", note=_STATES),
    _S("lateness_us", "µs", "/timing/plant/lateness_us", "plant tick lateness", "spiky"),
    _S("exec_us", "µs", "/timing/plant/exec_us", "plant tick execution", "spiky"),
    _S("missed_periods", "count", "/timing/misses/plant/missed_periods", "plant missed periods", "step"),
    _S("overruns", "count", "/timing/misses/plant/overruns", "plant overruns", "step"),
    _S("rx_frames", "count", "/bus/counters/rx_frames", "plant rx frames", "step"),
    _S("rx_bad", "count", "/bus/dropped/rx_bad", "plant rx rejected frames (malformed, foreign IDs, sequence out of range, unsigned RunControl)", "step"),
    _S("tx_dropped", "count", "/bus/dropped/tx_dropped", "plant tx dropped", "step"),
    _S("faults_injected", "count", "/bus/dropped/faults_injected", "faults injected", "step"),
    _S("t_start_us", "µs", "/timing/plant/clock/t_start_us", "plant tick start since T0", recorded=False),
    _S("fb_status", "1", "/bus/plant/feedback_status", "CurrentFeedback DriveState << 8 | DriveFlags", visible=False),
    _S("tx_0x110", "count", "/bus/plant/counters/tx_0x110", "SpeedFeedback sent", visible=False),
    _S("tx_0x120", "count", "/bus/plant/counters/tx_0x120", "CurrentFeedback sent", visible=False),
    _S("tx_0x701", "count", "/bus/plant/counters/tx_0x701", "PlantStatus sent", visible=False),
    _S("rx_0x100", "count", "/bus/plant/counters/rx_0x100", "CurrentCommand received", visible=False),
    _S("rx_0x702", "count", "/bus/plant/counters/rx_0x702", "ControllerStatus received", visible=False),
)

CONTROLLER_BASE: tuple[Signal, ...] = (
    _S("k", "tick", None, "sample index"),
    _S("t", "s", None, "time t_k = k·Ts"),
    _S("w_ref", "rad/s", "/speed/reference", "ω_ref", "step"),
    _S("iq_ref", "A", "/currents/iq_ref", "iq*", "chatter"),
    _S("iqref_raw", "2^-16 A", "/bus/raw/iqref_raw", "CurrentCommand.IqRef", "chatter"),
    _S("w_raw", "2^-16 rad/s", "/bus/raw/w_raw", "speed used by the controller"),
    _S("iq_raw_used", "2^-16 A", "/bus/raw/iq_raw_used", "iq used by the controller"),
    _S("iq_seq_used", "tick", "/bus/raw/iq_seq_used", "k of the current feedback used", "step"),
)
# the firmware's TELEMETRY_FIELDS (firmware_model/qformats.py), in its order, SI
CONTROLLER_FIELDS: tuple[Signal, ...] = (
    _S("e", "rad/s", "/controller/e", "e = ω_ref − ω"),
    _S("s", "rad/s | rad/s²", "/controller/s", "sliding variable s", "chatter",
       note="rad/s: CSMC ISMC FOSMC; rad/s²: TSMC ASMC STSMC"),
    _S("eso_w", "rad/s", "/speed/eso", "ω̂ ESO"),
    _S("eso_d", "rad/s²", "/load/raw/eso_d", "ESO disturbance estimate d̂"),
    _S("integ", "rad/s | A/s", "/controller/integ", "λ∫e (ISMC), fractional part of s (FOSMC); di_q*/dt (STSMC)",
       note="rad/s; A/s for STSMC"),
    _S("u1", "A | A/s", "/controller/super_twisting/u1", "switching integral ∫sgn term/χ; STSMC u1", "chatter",
       note="A; A/s for STSMC"),
    _S("gain", "rad/s³", "/controller/adaptive_gain", "adaptive switching gain Ω"),
    _S("iq_ff", "A", "/controller/iq_ff", "ESO feed-forward −d̂/χ"),
    _S("iq_unsat", "A", "/currents/iq_unsat", "iq* before the ±Imax clamp", "chatter", visible=False),
)
CONTROLLER_TAIL: tuple[Signal, ...] = (
    _S("sat_count", "count", "/controller/saturation/sat_count", "saturations", "step", stored="ctrl_sat_count"),
    _S("t_recv_us", "µs", "/timing/ctrl/clock/t_recv_us", "y_k received, since T0", stored="ctrl_t_recv_us", recorded=False),
    _S("t_send_us", "µs", "/timing/ctrl/clock/t_send_us", "u_k sent, since T0", stored="ctrl_t_send_us", recorded=False),
    _S("exec_us", "µs", "/timing/ctrl/exec_us", "controller execution, rx to send", "spiky", stored="ctrl_exec_us"),
    _S("feedback_timeouts", "count", "/timing/misses/ctrl/feedback_timeouts", "feedback timeouts", "step",
       stored="ctrl_feedback_timeouts"),
    _S("rx_bad", "count", "/bus/dropped/ctrl_rx_bad", "controller rx rejected frames (malformed, out of the sequence window, unsigned RunControl)", "step", stored="ctrl_rx_bad"),
)
CONTROLLER_SIGNALS: tuple[Signal, ...] = CONTROLLER_BASE + CONTROLLER_FIELDS + CONTROLLER_TAIL

PLANT_COLUMNS: list[str] = [s.name for s in PLANT_SIGNALS]
CONTROLLER_COLUMNS: list[str] = [s.name for s in CONTROLLER_SIGNALS]
_BY_ROLE = {"plant": {s.name: s for s in PLANT_SIGNALS}, "ctrl": {s.name: s for s in CONTROLLER_SIGNALS}}


def signal(role: str, name: str) -> Signal | None:
    """The declaration of column ``name`` of a ``role`` ring ("plant" or "ctrl"), or None."""
    return _BY_ROLE.get(role, {}).get(name)


def controller_columns(fields: tuple[str, ...] | list[str] | None = None) -> list[str]:
    """The controller ring's columns: its base, the firmware's telemetry ``fields`` (the declared
    ones, in order; None = none, as the scripted source's), its tail."""
    declared = [s.name for s in CONTROLLER_FIELDS]
    if fields is not None and list(fields) != declared:
        raise ValueError(f"the firmware's telemetry fields {list(fields)} are not the declared {declared}")
    mid = declared if fields is not None else []
    return [s.name for s in CONTROLLER_BASE] + mid + [s.name for s in CONTROLLER_TAIL]


def stored_name(name: str) -> str:
    """The name of a controller column in signals.parquet."""
    s = _BY_ROLE["ctrl"].get(name)
    return s.stored if s is not None and s.stored else name


def units() -> dict[str, str]:
    """signals.parquet column → unit (the plant's columns and the controller's stored names)."""
    out = {s.name: s.unit for s in PLANT_SIGNALS}
    out.update({s.stored or s.name: s.unit for s in CONTROLLER_SIGNALS if s.name not in ("k", "t")})
    return out


def markdown_table() -> str:
    """The ring columns as the Markdown table of docs/interfaces.md."""
    lines = ["| ring | column | unit | series path | meaning |", "|---|---|---|---|---|"]
    for ring, sigs in (("plant", PLANT_SIGNALS), ("controller", CONTROLLER_SIGNALS)):
        for s in sigs:
            name = s.name if not s.stored else f"{s.name} (stored as {s.stored})"
            where = f"`{s.path}`" if s.path and s.recorded else "timeline" if not s.path else "signals.parquet only"
            lines.append(f"| {ring} | `{name}` | {s.unit} | {where} | {s.label} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # python -m telemetry.signals: print the table for docs/interfaces.md
    sys.stdout.write(markdown_table())
