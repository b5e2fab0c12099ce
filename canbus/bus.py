"""Open the run's CAN bus: which python-can interface/channel, chosen how, and why it failed.

Precedence, highest first (each level may give an interface, a channel or both):

1. ``cli``       — ``open_bus(interface=..., channel=...)`` (the ``pmsm-hil`` command line);
2. ``scenario``  — ``scenario_bus={"interface": ..., "channel": ...}`` from the scenario file;
3. ``python-can`` — python-can's own configuration, read with its own functions and in its own
   order: ``can.rc``, then the environment (``CAN_INTERFACE``, ``CAN_CHANNEL``, ``CAN_CONFIG``),
   then the config files (``~/can.conf``, ``/etc/can.conf``, ``~/.can``, ``~/.canrc``);
4. ``default``   — ``socketcan``/``vcan0`` when ``/sys/class/net/vcan0`` exists and is up, else
   ``unixcan``/``pmsm0`` (this project's cross-process bus, see canbus/unixcan.py).

The interface is the first one given.  The channel is the first one given by a level that names
no interface or the same interface (a channel of another interface never leaks in); else the
chosen interface's default channel.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import can.util

__all__ = ["BusChoice", "BusOpenError", "default_choice", "describe_choice", "open_bus", "resolve_bus"]

VCAN_HELP = "create it with `ip link add dev vcan0 type vcan && ip link set up vcan0` (as root)"
DEFAULT_CHANNELS = {"socketcan": "vcan0", "unixcan": "pmsm0", "virtual": "pmsm0", "udp_multicast": None}
_SYS_NET = Path("/sys/class/net")


class BusOpenError(RuntimeError):
    """The bus could not be opened; the message is one line saying what failed and what to do."""


@dataclass(frozen=True)
class BusChoice:
    """The resolved interface/channel and where each came from."""

    interface: str
    channel: str | None
    interface_source: str
    channel_source: str

    def describe(self) -> str:
        """One line for run summaries, e.g. ``unixcan/pmsm0 (interface: default, channel: default)``."""
        return (
            f"{self.interface}/{self.channel} "
            f"(interface: {self.interface_source}, channel: {self.channel_source})"
        )


_last_choice: BusChoice | None = None


def refresh_peers(bus: can.BusABC) -> None:
    """Rescan the bus's peers now if it has any to scan (unixcan), so that a later send does not
    (the first unixcan send after 50 ms rescans the peer folder: ~170-230 µs); no-op otherwise."""
    refresh = getattr(bus, "refresh_peers", None)
    if refresh is not None:
        refresh()


def vcan_up(name: str = "vcan0") -> bool:
    """True when the network interface exists and has IFF_UP set."""
    try:
        flags = int((_SYS_NET / name / "flags").read_text().strip(), 16)
    except (OSError, ValueError):
        return False
    return bool(flags & 0x1)


def default_choice() -> tuple[str, str]:
    """(interface, channel) of the last-resort default."""
    if vcan_up("vcan0"):
        return "socketcan", "vcan0"
    return "unixcan", "pmsm0"


def _python_can_levels() -> list[tuple[str, dict[str, Any]]]:
    """python-can's configuration sources in python-can's own order, each labelled."""
    levels: list[tuple[str, dict[str, Any]]] = []
    rc = dict(getattr(can, "rc", {}) or {})
    levels.append(("python-can can.rc", rc))
    env = can.util.load_environment_config()
    env_label = "python-can environment (" + ", ".join(
        v for v in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG") if os.environ.get(v)
    ) + ")"
    levels.append((env_label, env))
    try:
        files = can.util.load_file_config()
    except Exception as exc:  # a broken can.conf is worth one clear line
        raise BusOpenError(f"python-can config file unreadable ({exc}); fix or remove it") from exc
    levels.append(("python-can config file (" + ", ".join(can.util.CONFIG_FILES) + ")", files))
    out = []
    for label, cfg in levels:
        cfg = {k: v for k, v in cfg.items() if v not in (None, "")}
        if "interface" not in cfg and "bustype" in cfg:  # python-can's legacy key
            cfg["interface"] = cfg["bustype"]
        out.append((label, cfg))
    return out


def resolve_bus(
    interface: str | None = None,
    channel: str | None = None,
    *,
    scenario_bus: dict | None = None,
) -> BusChoice:
    """Resolve interface/channel with the precedence CLI > scenario > python-can config > default."""
    sb = scenario_bus or {}
    if not isinstance(sb, dict):
        raise BusOpenError(f"scenario bus section must be a mapping with interface/channel, got {sb!r}")
    levels: list[tuple[str, dict[str, Any]]] = [
        ("CLI", {"interface": interface, "channel": channel}),
        ("scenario", {"interface": sb.get("interface"), "channel": sb.get("channel")}),
    ]
    levels += _python_can_levels()
    levels = [(lab, {k: v for k, v in cfg.items() if v not in (None, "")}) for lab, cfg in levels]

    iface, iface_src = None, "default"
    for label, cfg in levels:
        if cfg.get("interface"):
            iface, iface_src = str(cfg["interface"]), label
            break
    if iface is None:
        iface, def_chan = default_choice()
        why = "vcan0 is up" if iface == "socketcan" else "no vcan0 up"
        iface_src = f"default ({why})"
        chan_src = iface_src
        chan: str | None = def_chan
        # a channel given without an interface still applies to the default interface
        for label, cfg in levels:
            if cfg.get("channel") and not cfg.get("interface"):
                chan, chan_src = str(cfg["channel"]), label
                break
        return BusChoice(iface, chan, iface_src, chan_src)

    chan, chan_src = None, ""
    for label, cfg in levels:
        if cfg.get("channel") and cfg.get("interface", iface) == iface:
            chan, chan_src = str(cfg["channel"]), label
            break
    if chan is None:
        chan = DEFAULT_CHANNELS.get(iface)
        chan_src = f"default for {iface}"
    return BusChoice(iface, chan, iface_src, chan_src)


def _advice(choice: BusChoice, exc: BaseException) -> str:
    allowed = ", ".join(sorted(can.VALID_INTERFACES))
    if choice.interface not in can.VALID_INTERFACES:
        return f"unknown interface; python-can knows: {allowed}"
    if choice.interface == "socketcan":
        name = choice.channel or "vcan0"
        if not (_SYS_NET / name).exists():
            extra = VCAN_HELP if name.startswith("vcan") else f"check `ip link show {name}`"
            return (
                f"no network interface {name} here: {extra}; or choose interface unixcan "
                "(a kernel without CAN support has no vcan0; unixcan needs none)"
            )
        if not vcan_up(name):
            return f"{name} is down: `ip link set up {name}`"
        return "check that the kernel has CAN (can, can-raw) and that you may open raw CAN sockets"
    if choice.interface == "unixcan":
        from canbus.unixcan.bus import default_root as unixcan_root

        return (
            "check that the channel name is [A-Za-z0-9_.-] and that the socket folder "
            f"({unixcan_root()}, or $PMSM_HIL_CAN_DIR) is yours, 0700 and writable"
        )
    return f"check the {choice.interface} settings; python-can interfaces: {allowed}"


def realtime_options(interface: str) -> dict[str, Any]:
    """can.Bus options of a real-time node's bus on ``interface``: its sends never wait for a slow
    peer (unixcan waits up to its ``send_wait`` otherwise; the others never wait without a timeout)."""
    return {"send_wait": 0.0} if interface == "unixcan" else {}


def open_bus(
    interface: str | None = None,
    channel: str | None = None,
    *,
    scenario_bus: dict | None = None,
    receive_own_messages: bool = False,
    realtime: bool = False,
    **kwargs: Any,
) -> can.BusABC:
    """Open the bus chosen by :func:`resolve_bus`; raise :class:`BusOpenError` (one line) on failure.

    ``realtime``: the bus of a node of the pair, whose sends must never wait for a slow peer
    (:func:`realtime_options`).

    Extra keyword arguments go to ``can.Bus`` (e.g. ``fd=True``).  Scenario keys other than
    interface/channel are passed too when the interface came from the CLI or the scenario.
    """
    global _last_choice
    choice = resolve_bus(interface, channel, scenario_bus=scenario_bus)
    _last_choice = choice
    extra = {**(realtime_options(choice.interface) if realtime else {}), **kwargs}
    if scenario_bus and choice.interface_source in ("CLI", "scenario"):
        for k, v in scenario_bus.items():
            if k not in ("interface", "channel") and k not in extra:
                extra[k] = v
    try:
        return can.Bus(
            interface=choice.interface,
            channel=choice.channel,
            receive_own_messages=receive_own_messages,
            **extra,
        )
    except Exception as exc:  # python-can raises many types (OSError, CanError, ImportError, ...)
        what = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise BusOpenError(
            f"cannot open CAN bus {choice.interface}/{choice.channel} "
            f"(interface from {choice.interface_source}, channel from {choice.channel_source}): "
            f"{what} — {_advice(choice, exc)}"
        ) from exc


def describe_choice(
    interface: str | None = None,
    channel: str | None = None,
    *,
    scenario_bus: dict | None = None,
) -> str:
    """Where the bus choice comes from, for run summaries.

    Without arguments after :func:`open_bus`: the choice that call made; otherwise resolves the
    given arguments afresh (without opening anything).
    """
    if interface is None and channel is None and scenario_bus is None and _last_choice is not None:
        return _last_choice.describe()
    return resolve_bus(interface, channel, scenario_bus=scenario_bus).describe()
