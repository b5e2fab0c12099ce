"""Frame specifications of the pmsm-hil bus, derived from ``canbus/pmsm_hil.dbc`` at import.

The DBC is the single source of truth.  At import every message of the DBC is turned into a
:class:`FrameSpec` whose precompiled little-endian :class:`struct.Struct` is *derived* from the
DBC signal layout (start bit, length, signedness → struct code).  A layout that is not
byte-aligned Intel (what the hot path needs) makes the import fail loudly with
:class:`DbcLayoutError`.

Hot path (raw integers, no scaling, a few hundred ns)::

    buf = bytearray(8)
    SPEED_FEEDBACK.struct.pack_into(buf, 0, seq, w_q16, theta_u16)
    seq, w_q16, theta_u16 = SPEED_FEEDBACK.struct.unpack_from(data)

A 24-bit signal (struct has no 3-byte code) takes two struct slots: its low 16 bits, unsigned,
then its high 8 bits, signed when the signal is, so ``value = high << 16 | low`` and
``low, high = value & 0xFFFF, value >> 16`` (:func:`split24`, :func:`join24`).

Meaning, too: the enumerations of states, commands, faults and flags (:class:`NodeState`,
:class:`RunCommand`, :class:`FaultBit`, :class:`DriveFlag`) are checked at
import against the DBC's value tables (``VAL_``), names and values, so the code cannot drift from
the database; ``ENUM_SIGNALS`` says which signal each one describes.

Tools and tests: :func:`decode_message` (SI units, via cantools) and :func:`encode_message`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from pathlib import Path
from struct import Struct
from typing import Any

import cantools

__all__ = [
    "ANGLE_SCALE",
    "CONTROLLER_STATUS",
    "CURRENT_COMMAND",
    "CURRENT_FEEDBACK",
    "DATABASE",
    "DBC_PATH",
    "ENUM_SIGNALS",
    "FRAMES",
    "FRAMES_BY_ID",
    "PLANT_STATUS",
    "Q11_SCALE",
    "Q16_SCALE",
    "RUN_CONTROL",
    "SEQ_MASK",
    "SPEED_FEEDBACK",
    "DbcLayoutError",
    "DriveFlag",
    "FaultBit",
    "FrameSpec",
    "NodeState",
    "RunCommand",
    "check_enums",
    "decode_message",
    "encode_message",
    "join24",
    "load_frames",
    "seq16",
    "seq_unwrap",
    "split24",
    "value_table",
]

DBC_PATH: Path = Path(__file__).with_name("pmsm_hil.dbc")

# Fixed-point formats on the bus (docs/interfaces.md).  Checked against the DBC factors below.
Q16_SCALE: float = 2.0**-16  # Q16.16: rad/s or A per LSB
Q11_SCALE: float = 2.0**-11  # Q4.11: A per LSB
ANGLE_SCALE: float = 2.0 * math.pi / 65536.0  # rad per LSB of theta_u16
SEQ_MASK: int = 0xFFFF  # Seq carries the low 16 bits of the tick index k


class DbcLayoutError(RuntimeError):
    """The DBC describes a layout the struct-based hot path cannot represent."""


class NodeState(enum.IntEnum):
    """``State`` of PlantStatus / ControllerStatus and ``DriveState`` of CurrentFeedback."""

    INIT = 0
    READY = 1  # waiting for the host's start (and, for the controller, for its first sample)
    RUNNING = 2
    SAFE = 3  # plant: watchdog tripped, iq* = 0; controller: feedback timeout
    FAULT = 4  # plant: gates off (the watchdog expired in safe, or the host disabled the drive)
    STOPPED = 5


class FaultBit(enum.IntFlag):
    """``Faults`` bits of the status frames."""

    COMMAND_TIMEOUT = 1 << 0
    FEEDBACK_TIMEOUT = 1 << 1
    HEARTBEAT_LOST = 1 << 2
    MALFORMED_FRAME = 1 << 3
    OVERRUN = 1 << 4
    SATURATION = 1 << 5
    STALLED = 1 << 6


class RunCommand(enum.IntEnum):
    """``Command`` of RunControl."""

    NONE = 0
    START = 1
    STOP = 2
    ENABLE = 3
    DISABLE = 4


class DriveFlag(enum.IntFlag):
    """``DriveFlags`` of CurrentFeedback."""

    VOLTAGE_LIMITED = 1 << 0
    CURRENT_CLAMPED = 1 << 1
    WATCHDOG_TRIPPED = 1 << 2


@dataclass(frozen=True, slots=True)
class FrameSpec:
    """One bus frame, derived from the DBC.

    ``struct`` packs/unpacks the raw signal integers in the order of ``signal_names`` (ascending
    start bit); a 24-bit signal takes two of its slots (low 16 bits, then high 8: see the module
    docstring).  ``scales[i]`` converts raw → SI (SI = raw · scale + offset); ``offsets_bytes[i]``
    and ``sizes[i]`` give where signal *i* sits in the payload (bytes).
    """

    name: str
    frame_id: int
    struct: Struct
    signal_names: tuple[str, ...]
    dlc: int
    scales: tuple[float, ...] = ()
    offsets: tuple[float, ...] = ()
    units: tuple[str, ...] = ()
    raw_min: tuple[int, ...] = ()
    raw_max: tuple[int, ...] = ()
    byte_offsets: tuple[int, ...] = ()
    sizes: tuple[int, ...] = ()
    sender: str = ""
    period_s: float | None = None  # None: sent on event
    counter_signal: str | None = None  # "Seq" (16 bit) or "Counter" (8 bit)

    def index(self, signal: str) -> int:
        """Position of ``signal`` among ``signal_names`` (and the per-signal tuples)."""
        return self.signal_names.index(signal)

    def to_slots(self, values: tuple[int, ...] | list[int]) -> tuple[int, ...]:
        """The struct slots of raw signal values (a 24-bit signal split in two)."""
        out: list[int] = []
        for v, size in zip(values, self.sizes, strict=True):
            out.extend(split24(v) if size == 3 else (v,))
        return tuple(out)

    def from_slots(self, slots: tuple[int, ...]) -> tuple[int, ...]:
        """Raw signal values from the struct's slots (inverse of :meth:`to_slots`)."""
        out, i = [], 0
        for size in self.sizes:
            if size == 3:
                out.append(join24(slots[i], slots[i + 1]))
                i += 2
            else:
                out.append(slots[i])
                i += 1
        return tuple(out)

    def new_message(self) -> Any:
        """A ``can.Message`` of this frame with a zeroed payload, to fill with ``struct.pack_into``
        and send again and again (built once per node, never per sample)."""
        import can

        return can.Message(arbitration_id=self.frame_id, is_extended_id=False, data=bytearray(self.dlc))


_INT_CODES = {8: "b", 16: "h", 24: "Hb", 32: "i", 64: "q"}  # 24 bits: two slots, low 16 then high 8
_FLOAT_CODES = {32: "f", 64: "d"}


def _struct_code(src: str, msg_name: str, sig: Any) -> str:
    """Struct code for one cantools signal, or raise DbcLayoutError."""
    where = f"{src}: {msg_name}.{sig.name}"
    if sig.byte_order != "little_endian":
        raise DbcLayoutError(f"{where} is big-endian (Motorola); the hot path needs Intel byte order")
    if sig.start % 8:
        raise DbcLayoutError(f"{where} starts at bit {sig.start}, not on a byte boundary")
    if sig.is_float:
        code = _FLOAT_CODES.get(sig.length)
    else:
        code = _INT_CODES.get(sig.length)
        if code is not None and not sig.is_signed:
            code = code.upper()
    if code is None:
        raise DbcLayoutError(f"{where} is {sig.length} bits long; byte-aligned signals need 8/16/24/32/64")
    if getattr(sig, "multiplexer_ids", None) or getattr(sig, "is_multiplexer", False):
        raise DbcLayoutError(f"{where} is multiplexed; the hot path needs a fixed layout")
    return code


def _raw_limits(sig: Any, code: str) -> tuple[int, int]:
    """Raw integer range allowed by the DBC min/max intersected with the struct type's range."""
    bits = sig.length
    if sig.is_signed:
        lo, hi = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
    else:
        lo, hi = 0, (1 << bits) - 1
    scale = float(sig.scale)
    offset = float(sig.offset)
    if sig.minimum is not None:
        lo = max(lo, math.ceil((float(sig.minimum) - offset) / scale - 1e-9))
    if sig.maximum is not None:
        hi = min(hi, math.floor((float(sig.maximum) - offset) / scale + 1e-9))
    return lo, hi


def _period_s(message: Any) -> float | None:
    """Cycle time from GenMsgCycleTimeUs (µs, project attribute) or GenMsgCycleTime (ms)."""
    attrs = message.dbc.attributes if message.dbc is not None else {}
    us = attrs.get("GenMsgCycleTimeUs")
    if us is not None and us.value:
        return float(us.value) / 1e6
    if message.cycle_time:
        return float(message.cycle_time) / 1e3
    return None


def _build_spec(message: Any, src: str = DBC_PATH.name) -> FrameSpec:
    """Derive a FrameSpec (and its struct) from one cantools message."""
    if message.is_extended_frame or message.is_fd:
        raise DbcLayoutError(f"{src}: {message.name} must be a classical 11-bit frame")
    signals = sorted(message.signals, key=lambda s: s.start)
    fmt = "<"
    pos = 0  # byte position covered so far
    names, codes, byte_offsets, sizes = [], [], [], []
    for sig in signals:
        code = _struct_code(src, message.name, sig)
        first = sig.start // 8
        if first < pos:
            raise DbcLayoutError(f"{src}: {message.name}.{sig.name} overlaps the previous signal")
        if first > pos:
            fmt += f"{first - pos}x"  # unused bytes
        fmt += code
        names.append(sig.name)
        codes.append(code)
        byte_offsets.append(first)
        sizes.append(sig.length // 8)
        pos = first + sig.length // 8
    if pos > message.length:
        raise DbcLayoutError(f"{src}: {message.name} signals exceed its {message.length}-byte DLC")
    if pos < message.length:
        fmt += f"{message.length - pos}x"
    st = Struct(fmt)
    if st.size != message.length:  # cannot happen with '<' (no alignment), but fail loudly if it does
        raise DbcLayoutError(f"{src}: {message.name} struct {fmt} is {st.size} bytes")
    limits = [_raw_limits(s, c) for s, c in zip(signals, codes, strict=True)]
    counter = next((n for n in ("Seq", "Counter") if n in names), None)
    return FrameSpec(
        name=message.name,
        frame_id=message.frame_id,
        struct=st,
        signal_names=tuple(names),
        dlc=message.length,
        scales=tuple(float(s.scale) for s in signals),
        offsets=tuple(float(s.offset) for s in signals),
        units=tuple(s.unit or "" for s in signals),
        raw_min=tuple(lo for lo, _ in limits),
        raw_max=tuple(hi for _, hi in limits),
        byte_offsets=tuple(byte_offsets),
        sizes=tuple(sizes),
        sender=(message.senders or [""])[0],
        period_s=_period_s(message),
        counter_signal=counter,
    )


def load_frames(dbc_path: str | Path = DBC_PATH) -> tuple[Any, dict[str, FrameSpec]]:
    """Load a DBC with cantools and derive a FrameSpec per message (raises DbcLayoutError)."""
    try:
        db = cantools.database.load_file(str(dbc_path), strict=True)
    except (cantools.database.UnsupportedDatabaseFormatError, OSError) as exc:
        raise DbcLayoutError(f"{dbc_path}: cantools cannot load it: {exc}") from exc
    frames = {m.name: _build_spec(m, Path(dbc_path).name) for m in sorted(db.messages, key=lambda m: m.frame_id)}
    return db, frames


DATABASE, FRAMES = load_frames()
FRAMES_BY_ID: dict[int, FrameSpec] = {spec.frame_id: spec for spec in FRAMES.values()}


def _require(name: str) -> FrameSpec:
    try:
        return FRAMES[name]
    except KeyError:
        raise DbcLayoutError(
            f"{DBC_PATH.name} has no message {name!r} (docs/interfaces.md needs it)"
        ) from None


RUN_CONTROL = _require("RunControl")
CURRENT_COMMAND = _require("CurrentCommand")
SPEED_FEEDBACK = _require("SpeedFeedback")
CURRENT_FEEDBACK = _require("CurrentFeedback")
PLANT_STATUS = _require("PlantStatus")
CONTROLLER_STATUS = _require("ControllerStatus")


def _check_scale(spec: FrameSpec, signal: str, expected: float) -> None:
    got = spec.scales[spec.index(signal)]
    if got != expected:
        raise DbcLayoutError(
            f"{DBC_PATH.name}: {spec.name}.{signal} factor {got!r} != firmware Q format {expected!r}"
        )


# The DBC factors must equal the firmware Q formats exactly (docs/interfaces.md table).
_check_scale(SPEED_FEEDBACK, "Speed", Q16_SCALE)
_check_scale(SPEED_FEEDBACK, "Angle", ANGLE_SCALE)
_check_scale(CURRENT_FEEDBACK, "Id", Q11_SCALE)
_check_scale(CURRENT_FEEDBACK, "Iq", Q11_SCALE)
_check_scale(CURRENT_COMMAND, "IqRef", Q16_SCALE)

#: The signals each enumeration describes (its members are the DBC value table's names, upper-case).
ENUM_SIGNALS: dict[type[enum.IntEnum] | type[enum.IntFlag], tuple[tuple[str, str], ...]] = {
    NodeState: (("PlantStatus", "State"), ("ControllerStatus", "State"), ("CurrentFeedback", "DriveState")),
    RunCommand: (("RunControl", "Command"),),
    FaultBit: (("PlantStatus", "Faults"), ("ControllerStatus", "Faults")),
    DriveFlag: (("CurrentFeedback", "DriveFlags"),),
}


def value_table(frame: str, signal: str, db: Any = None) -> dict[int, str]:
    """The value table (``VAL_``) of one signal of the DBC (or of ``db``): raw value → name."""
    sig = (db or DATABASE).get_message_by_name(frame).get_signal_by_name(signal)
    return {int(v): str(n) for v, n in (sig.choices or {}).items()}


def check_enums(db: Any = None) -> None:
    """Raise DbcLayoutError unless every enumeration equals its signals' value tables in ``db``."""
    for kind, signals in ENUM_SIGNALS.items():
        expected = {int(m.value): m.name.lower() for m in kind}
        for frame, signal in signals:
            table = value_table(frame, signal, db)
            if table != expected:
                raise DbcLayoutError(
                    f"{DBC_PATH.name}: the value table of {frame}.{signal} {table} differs from "
                    f"canbus.frames.{kind.__name__} {expected}"
                )


check_enums()


def split24(value: int) -> tuple[int, int]:
    """The two struct slots of a 24-bit signal's raw value: (low 16 bits, high 8 bits)."""
    return value & 0xFFFF, value >> 16


def join24(low: int, high: int) -> int:
    """A 24-bit signal's raw value from its two struct slots (``high`` signed when the signal is)."""
    return high << 16 | low


def seq16(k: int) -> int:
    """The ``Seq`` carried on the bus for tick index ``k`` (its low 16 bits)."""
    return k & SEQ_MASK


def seq_unwrap(last_k: int, seq: int) -> int:
    """Extend a 16-bit sequence number to the tick index nearest ``last_k``.

    Returns the ``k`` with ``k & 0xFFFF == seq`` closest to ``last_k`` (ties go forward), i.e.
    valid while the true ``k`` lies within [last_k − 32768, last_k + 32767].
    """
    delta = ((seq - last_k + 0x8000) & SEQ_MASK) - 0x8000
    return last_k + delta


def _message(frame: int | str) -> Any:
    if isinstance(frame, str):
        return DATABASE.get_message_by_name(frame)
    return DATABASE.get_message_by_frame_id(frame)


def decode_message(frame_id: int, data: bytes | bytearray | memoryview, *, scaling: bool = True) -> dict:
    """Decode a payload with cantools against the DBC.

    Returns ``{signal: value}`` in SI units (rad/s, rad, A) with ``scaling=True`` (default),
    raw integers with ``scaling=False``; enumerations stay numbers.  Raises ``KeyError`` for an
    ID not in the DBC and cantools' ``DecodeError`` for a short payload.
    """
    return DATABASE.decode_message(frame_id, bytes(data), decode_choices=False, scaling=scaling)


def encode_message(frame: int | str, values: dict, *, scaling: bool = True) -> bytes:
    """Encode ``values`` (SI with ``scaling=True``, raw otherwise) with cantools; range-checked."""
    return bytes(_message(frame).encode(values, scaling=scaling, strict=True))
