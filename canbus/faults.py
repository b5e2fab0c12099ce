"""Bus fault injection (sender side) and frame validation (receiver side).

:class:`FaultInjector` sits between a node and ``bus.send``: ``for m in inj.on_send(msg, k):
bus.send(m)``.  It drops, delays (by whole ticks), corrupts (bad counter / wrong DLC / unknown ID)
frames and silences the controller during a stall window.  Every decision is a pure function of
``(seed, frame_id, k, decision)`` (a SplitMix64 hash), so a run and its lockstep replay see the
same faults whatever order the frames are offered in.

:class:`FrameValidator` classifies each received frame (ok / unknown_id / wrong_dlc /
counter_jump / counter_repeat), counts each class and never raises.

Schema of the scenario's ``faults`` section: :data:`FAULT_KEYS` (types, ranges, defaults) and
:func:`validate_faults` (fills defaults; one clear ``ValueError`` per bad key).
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections import Counter
from typing import Any

import can

from .frames import FRAMES, FRAMES_BY_ID, FrameSpec

__all__ = [
    "CORRUPT_KINDS",
    "FAULT_KEYS",
    "VALIDATOR_CLASSES",
    "FaultInjector",
    "FrameValidator",
    "validate_faults",
]

CORRUPT_KINDS = ("bad_counter", "wrong_dlc", "unknown_id")

#: Schema of ``faults_cfg``: type, inclusive range, default and meaning of every key.
FAULT_KEYS: dict[str, dict[str, Any]] = {
    "drop_probability": {
        "type": "float", "min": 0.0, "max": 1.0, "default": 0.0,
        "help": "probability that a frame is not sent at all",
    },
    "extra_delay_ticks": {
        "type": "int", "min": 0, "max": 100_000, "default": 0,
        "help": "a delayed frame is sent this many ticks (Ts) later",
    },
    "delay_probability": {
        "type": "float", "min": 0.0, "max": 1.0, "default": 1.0,
        "help": "probability that a frame is delayed by extra_delay_ticks (1.0: every frame)",
    },
    "corrupt_probability": {
        "type": "float", "min": 0.0, "max": 1.0, "default": 0.0,
        "help": "probability that a frame is corrupted (one kind drawn from corrupt_kinds)",
    },
    "corrupt_kinds": {
        "type": "list", "choices": CORRUPT_KINDS, "default": list(CORRUPT_KINDS),
        "help": "bad_counter: Seq/Counter repeated or jumped; wrong_dlc: payload cut short; "
                "unknown_id: ID not in the DBC",
    },
    "controller_stall": {
        "type": "dict", "default": None,
        "fields": {
            "at_s": {"type": "float", "min": 0.0, "max": None, "help": "stall start, s after T0"},
            "duration_ms": {"type": "float", "min": 0.0, "max": None, "help": "stall length, ms"},
        },
        "help": "the controller sends nothing during [at_s, at_s + duration_ms)",
    },
    "frames": {
        "type": "list", "choices": tuple(FRAMES), "default": None,
        "help": "frame names subject to drop/delay/corrupt (default: every frame offered)",
    },
}

VALIDATOR_CLASSES = ("ok", "unknown_id", "wrong_dlc", "counter_jump", "counter_repeat")

_M64 = (1 << 64) - 1
_INV64 = 1.0 / 18446744073709551616.0
_STREAMS = {"drop": 1, "corrupt": 2, "kind": 3, "param": 4, "delay": 5}


def _mix(x: int) -> int:
    """SplitMix64 finaliser: a well-mixed 64-bit hash of x."""
    x = (x + 0x9E3779B97F4A7C15) & _M64
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _M64
    return x ^ (x >> 31)


def _check_number(path: str, value: Any, spec: dict[str, Any]) -> float | int:
    kind = spec["type"]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{path}: must be a number ({kind}), got {value!r}")
    if kind == "int":
        if float(value) != int(value):
            raise ValueError(f"{path}: must be an integer, got {value!r}")
        value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{path}: must be finite, got {value!r}")
    lo, hi = spec.get("min"), spec.get("max")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        rng = f"[{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise ValueError(f"{path}: must be {rng}, got {value!r}")
    return value


def validate_faults(cfg: dict | None, prefix: str = "faults") -> dict[str, Any]:
    """Check ``cfg`` against :data:`FAULT_KEYS`; return a full copy with defaults filled in."""
    cfg = {} if cfg is None else cfg
    if not isinstance(cfg, dict):
        raise ValueError(f"{prefix}: must be a mapping, got {type(cfg).__name__}")
    unknown = sorted(set(cfg) - set(FAULT_KEYS))
    if unknown:
        raise ValueError(f"{prefix}.{unknown[0]}: unknown key; allowed: {', '.join(FAULT_KEYS)}")
    out: dict[str, Any] = {}
    for key, spec in FAULT_KEYS.items():
        path = f"{prefix}.{key}"
        value = cfg.get(key, spec["default"])
        if spec["type"] in ("float", "int"):
            out[key] = _check_number(path, value, spec)
        elif spec["type"] == "list":
            if value is None:
                out[key] = None
                continue
            if isinstance(value, str) or not isinstance(value, list | tuple):
                raise ValueError(f"{path}: must be a list, got {value!r}")
            bad = [v for v in value if v not in spec["choices"]]
            if bad:
                raise ValueError(f"{path}: {bad[0]!r} not one of {', '.join(spec['choices'])}")
            out[key] = list(value)
        else:  # dict
            if value is None:
                out[key] = None
                continue
            if not isinstance(value, dict):
                raise ValueError(f"{path}: must be a mapping with {', '.join(spec['fields'])}")
            extra = sorted(set(value) - set(spec["fields"]))
            if extra:
                raise ValueError(f"{path}.{extra[0]}: unknown key; allowed: {', '.join(spec['fields'])}")
            sub = {}
            for fk, fs in spec["fields"].items():
                if fk not in value:
                    raise ValueError(f"{path}.{fk}: required")
                sub[fk] = _check_number(f"{path}.{fk}", value[fk], fs)
            out[key] = sub
    if out["corrupt_probability"] > 0 and not out["corrupt_kinds"]:
        raise ValueError(f"{prefix}.corrupt_kinds: must not be empty when corrupt_probability > 0")
    return out


def _snapshot(msg: can.Message) -> can.Message:
    """A frame of its own: the same header, a copy of the payload."""
    return can.Message(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                       is_fd=msg.is_fd, channel=msg.channel, data=bytes(msg.data[: msg.dlc]), dlc=msg.dlc,
                       check=False)  # fmt: skip


def _unknown_id(frame_id: int) -> int:
    """The first 11-bit ID after ``frame_id`` that the DBC does not define."""
    for d in range(1, 0x800):
        cand = (frame_id + d) & 0x7FF
        if cand not in FRAMES_BY_ID:
            return cand
    raise RuntimeError("every 11-bit ID is in the DBC")  # pragma: no cover


PASSED_COUNTERS = ("offered", "sent")  # frames that went through the injector, not faults


def injected_count(counters: dict[str, int]) -> int:
    """Faults an injector's ``counters`` record: drops, delays, stalls and corruptions, each once
    (``offered`` and ``sent`` count frames, not faults)."""
    return sum(v for key, v in counters.items() if key not in PASSED_COUNTERS)


class FaultInjector:
    """Apply the scenario's bus faults to the frames a node sends.

    :param faults_cfg: the ``faults`` section (see :data:`FAULT_KEYS`); validated here.
    :param seed: the run's seed; same seed and config → same faults on the same (frame, k).
    :param Ts: tick period in s (converts ``controller_stall`` times to ticks).

    ``counters``: ``offered``, ``sent``, ``dropped``, ``delayed``, ``stalled``,
    ``corrupt_bad_counter``, ``corrupt_wrong_dlc``, ``corrupt_unknown_id``.
    """

    def __init__(self, faults_cfg: dict | None, seed: int, *, Ts: float = 100e-6) -> None:
        self.cfg = validate_faults(faults_cfg)
        self.seed = int(seed)
        self.Ts = float(Ts)
        c = self.cfg
        self._p_drop = c["drop_probability"]
        self._p_corrupt = c["corrupt_probability"]
        self._delay = c["extra_delay_ticks"]
        self._p_delay = c["delay_probability"] if self._delay > 0 else 0.0
        self._kinds = tuple(c["corrupt_kinds"] or ())
        names = c["frames"]
        self._ids = None if names is None else frozenset(FRAMES[n].frame_id for n in names)
        stall = c["controller_stall"]
        if stall:
            k0 = round(stall["at_s"] / self.Ts)
            self.stall_ticks: tuple[int, int] | None = (k0, k0 + round(stall["duration_ms"] * 1e-3 / self.Ts))
        else:
            self.stall_ticks = None
        self._controller_ids = frozenset(s.frame_id for s in FRAMES.values() if s.sender == "CONTROLLER")
        self.active = bool(self._p_drop or self._p_corrupt or self._p_delay or self.stall_ticks)
        self.counters: dict[str, int] = dict.fromkeys(
            ("offered", "sent", "dropped", "delayed", "stalled", *(f"corrupt_{k}" for k in CORRUPT_KINDS)), 0
        )
        self._held: list[tuple[int, int, can.Message]] = []  # (due tick, order, msg)
        self._order = itertools.count()
        self._base: dict[tuple[int, int], int] = {}
        self._seed_h = _mix(self.seed & _M64)

    # deterministic uniforms ------------------------------------------------
    def _h(self, frame_id: int, k: int, stream: str) -> int:
        key = (frame_id, _STREAMS[stream])
        base = self._base.get(key)
        if base is None:
            base = self._base[key] = _mix(_mix(self._seed_h ^ frame_id) ^ key[1])
        return _mix(base ^ (k & _M64))

    def _u(self, frame_id: int, k: int, stream: str) -> float:
        """Uniform in [0, 1) for (seed, frame_id, k, stream)."""
        return self._h(frame_id, k, stream) * _INV64

    # public API ------------------------------------------------------------
    def is_stalled(self, k: int) -> bool:
        """True while tick ``k`` lies in the controller-stall window."""
        st = self.stall_ticks
        return st is not None and st[0] <= k < st[1]

    def release(self, k: int) -> list[can.Message]:
        """Delayed frames due at tick ≤ ``k``, oldest first (call each tick if nothing is sent)."""
        held = self._held
        out: list[can.Message] = []
        while held and held[0][0] <= k:
            out.append(heapq.heappop(held)[2])
        self.counters["sent"] += len(out)
        return out

    @property
    def pending(self) -> int:
        """Frames held back by a delay, not yet released."""
        return len(self._held)

    def on_send(self, msg: can.Message, k: int) -> list[can.Message]:
        """The frames to put on the bus now, at tick ``k``, instead of ``msg``.

        Returns released delayed frames first, then ``msg`` (possibly a corrupted copy) unless it
        was dropped, delayed or silenced by a stall.  ``msg`` itself is never modified.
        """
        out = self.release(k) if self._held else []
        cnt = self.counters
        cnt["offered"] += 1
        if not self.active:
            cnt["sent"] += 1
            out.append(msg)
            return out
        fid = msg.arbitration_id
        if self.stall_ticks is not None and fid in self._controller_ids and self.is_stalled(k):
            cnt["stalled"] += 1
            return out
        if self._ids is not None and fid not in self._ids:
            cnt["sent"] += 1
            out.append(msg)
            return out
        if self._p_drop and self._u(fid, k, "drop") < self._p_drop:
            cnt["dropped"] += 1
            return out
        if self._p_corrupt and self._u(fid, k, "corrupt") < self._p_corrupt:
            kind = self._kinds[self._h(fid, k, "kind") % len(self._kinds)]
            msg = self._corrupt(msg, kind, self._h(fid, k, "param"))
            cnt[f"corrupt_{kind}"] += 1
        if self._p_delay and self._u(fid, k, "delay") < self._p_delay:
            # held as a copy: its sender packs the next sample into the same object
            heapq.heappush(self._held, (k + self._delay, next(self._order), _snapshot(msg)))
            cnt["delayed"] += 1
            return out
        cnt["sent"] += 1
        out.append(msg)
        return out

    def flush(self) -> list[can.Message]:
        """All frames still held back (e.g. at the end of a run), oldest first."""
        return self.release(1 << 62)

    # corruption --------------------------------------------------------------
    @staticmethod
    def _corrupt(msg: can.Message, kind: str, h: int) -> can.Message:
        data = bytearray(msg.data)
        fid = msg.arbitration_id
        spec: FrameSpec | None = FRAMES_BY_ID.get(fid)
        if kind == "bad_counter" and spec is not None and spec.counter_signal and len(data) >= spec.dlc:
            i = spec.index(spec.counter_signal)
            off, size = spec.byte_offsets[i], spec.sizes[i]
            mod = 1 << (8 * size)
            value = int.from_bytes(data[off:off + size], "little")
            # half the time a repeat of the previous frame's counter, else a jump of 2..9
            delta = -1 if h & 1 else 2 + (h >> 1) % 8
            data[off:off + size] = ((value + delta) % mod).to_bytes(size, "little")
        elif kind == "wrong_dlc" or kind == "bad_counter":  # bad_counter on a frame without one
            data = data[: h % max(1, len(data))]  # 0 .. len-1 bytes
        elif kind == "unknown_id":
            fid = _unknown_id(fid)
        return can.Message(
            timestamp=msg.timestamp,
            arbitration_id=fid,
            is_extended_id=msg.is_extended_id,
            is_fd=msg.is_fd,
            channel=msg.channel,
            data=data,
            dlc=len(data),
            is_rx=msg.is_rx,
        )


class FrameValidator:
    """Classify received frames against the DBC and count each class; never raises.

    Classes (:data:`VALIDATOR_CLASSES`): ``ok``; ``unknown_id`` (extended, remote or error
    frame, or an ID outside ``frames``); ``wrong_dlc`` (payload length ≠ the DBC's); for frames
    with a ``Seq``/``Counter`` signal, ``counter_jump`` (frames missing in between: ``lost``
    counts them) and ``counter_repeat`` (same or older counter).  The first frame of an ID is
    ``ok``; the counter state always follows the last valid frame.
    """

    def __init__(self, frames: dict[int, FrameSpec] | None = None) -> None:
        self.frames = FRAMES_BY_ID if frames is None else frames
        self.counts: dict[str, int] = dict.fromkeys(VALIDATOR_CLASSES, 0)
        self.by_id: dict[int, Counter[str]] = {}
        self.lost = 0  #: frames missing according to counter jumps
        self._last: dict[int, int] = {}
        self._counter_at: dict[int, tuple[int, int] | None] = {}
        for fid, spec in self.frames.items():
            if spec.counter_signal:
                i = spec.index(spec.counter_signal)
                self._counter_at[fid] = (spec.byte_offsets[i], spec.sizes[i])
            else:
                self._counter_at[fid] = None

    def classify(
        self, frame_id: int, data: bytes | bytearray | memoryview, *, is_extended: bool = False
    ) -> str:
        """Classify one frame, count it and return its class."""
        try:
            cls = self._classify(frame_id, data, is_extended)
        except Exception:  # never raise on hostile input
            cls = "wrong_dlc"
        return self._count(frame_id, cls)

    def check(self, msg: can.Message) -> str:
        """Classify a python-can message."""
        if msg.is_remote_frame or msg.is_error_frame:
            return self._count(msg.arbitration_id, "unknown_id")
        return self.classify(msg.arbitration_id, msg.data, is_extended=msg.is_extended_id)

    def _count(self, frame_id: int, cls: str) -> str:
        self.counts[cls] += 1
        c = self.by_id.get(frame_id)
        if c is None:
            c = self.by_id[frame_id] = Counter()
        c[cls] += 1
        return cls

    def _classify(self, frame_id: int, data: Any, is_extended: bool) -> str:
        spec = None if is_extended else self.frames.get(frame_id)
        if spec is None:
            return "unknown_id"
        if len(data) != spec.dlc:
            return "wrong_dlc"
        at = self._counter_at.get(frame_id)
        if at is None:
            return "ok"
        off, size = at
        value = int.from_bytes(bytes(data[off:off + size]), "little")
        last = self._last.get(frame_id)
        self._last[frame_id] = value
        if last is None:
            return "ok"
        mod = 1 << (8 * size)
        delta = (value - last) % mod
        if delta == 1:
            return "ok"
        if delta == 0 or delta >= mod // 2:
            return "counter_repeat"
        self.lost += delta - 1
        return "counter_jump"
