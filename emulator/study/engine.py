"""The engine that runs a batch of jobs: Dask distributed.

By default a LocalCluster on this machine (``workers`` processes of one thread: a lockstep run is
one CPU's work, and the GIL would serialise threads); with ``scheduler`` an existing cluster at
that address (``dask scheduler`` and ``dask worker`` on any machines that have this package). A
batch's results come back in the order of its jobs, whichever worker ran them, so what is built
from them does not depend on the number of workers or machines.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from distributed import WorkerPlugin

CONNECT_TIMEOUT_S = 5.0


class EngineError(Exception):
    """An engine that cannot be started or reached; ``str()`` is one line for the user."""


class Engine:
    """A connected Dask client, and how to run a batch on it."""

    def __init__(self, client: Any, where: str) -> None:
        self.client = client
        self.where = where  # "local cluster, 2 workers" or the scheduler's address

    @property
    def workers(self) -> int:
        return max(1, len(self.client.scheduler_info(n_workers=-1).get("workers", {})))

    def run(self, fn: Callable[..., Any], jobs: Sequence[Any], bar: Any = None) -> list[Any]:
        """``[fn(job) for job in jobs]``, each job a task on the cluster, results in job order.
        ``bar`` (a tqdm) is advanced as jobs finish. A job that raises re-raises here."""
        from distributed import as_completed

        futures = self.client.map(_OSErrorsAsValues(fn), list(jobs), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[Any] = [None] * len(futures)
        try:
            for fut in as_completed(futures, loop=self.client.loop):
                res = fut.result()
                if isinstance(res, _RaisedOSError):
                    raise OSError(res.errno, res.strerror, res.filename)
                out[index[fut.key]] = res
                if bar is not None:
                    bar.update()
        except BaseException:
            self.client.cancel(futures)
            raise
        return out


@dataclass(frozen=True)
class _RaisedOSError:
    """An OSError a job raised (a full disk under a worker's figure), carried back as a value: the
    host raises it again, for the verb's output contract, and no worker logs a traceback of it."""

    errno: int | None
    strerror: str | None
    filename: str | None


@dataclass(frozen=True)
class _OSErrorsAsValues:
    """``fn``, with an OSError it raises returned as :class:`_RaisedOSError` (picklable for Dask)."""

    fn: Callable[..., Any]

    def __call__(self, job: Any) -> Any:
        try:
            return self.fn(job)
        except OSError as exc:
            return _RaisedOSError(exc.errno, exc.strerror, None if exc.filename is None else str(exc.filename))


class DieWithDriver(WorkerPlugin):
    """A Dask worker plugin for the local cluster: its worker processes (children of this one)
    get SIGTERM when this process dies, SIGKILL included, so a killed tune leaves no workers."""

    name = "pmsm-hil-die-with-driver"

    def __init__(self) -> None:
        self.driver = os.getpid()

    def setup(self, worker: Any) -> None:
        from emulator.runtime.lifeline import stop_when_parent_dies

        stop_when_parent_dies(self.driver)


def check_scheduler_address(address: str) -> str:
    """``tcp://host:port`` (or ``tls://``, ``inproc://``, ``ucx://``) as given; refuses anything else."""
    if "://" not in address or not address.split("://", 1)[1]:
        raise EngineError(f"--scheduler {address}: expected an address such as tcp://127.0.0.1:8786")
    return address


def probe_scheduler(address: str, timeout: float = CONNECT_TIMEOUT_S) -> dict[str, Any]:
    """Ask the server at ``address`` who it is, the way Dask's own comms do, within ``timeout``
    seconds in all: a server that accepts but does not answer (or answers as something else than
    a Dask scheduler) is refused instead of hanging the command. Returns its identity. Raises
    EngineError."""
    import asyncio
    import socket

    from distributed.comm import connect
    from distributed.comm.addressing import parse_address, parse_host_port

    scheme, where = parse_address(address)
    if scheme == "tcp":  # a refused or unresolvable address is told apart from a silent server
        try:
            socket.create_connection(parse_host_port(where), timeout=timeout).close()
        except OSError as exc:
            raise EngineError(f"--scheduler {address}: cannot reach the Dask scheduler "
                              f"({type(exc).__name__}: {exc.strerror or exc})") from None  # fmt: skip

    async def ask() -> Any:
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    try:
        ident = asyncio.run(asyncio.wait_for(ask(), timeout))
    except TimeoutError:
        raise EngineError(f"--scheduler {address}: no answer as a Dask scheduler within {timeout:g} s") from None
    except (OSError, ValueError, TypeError, RuntimeError) as exc:  # refused, unresolvable, not Dask's wire format
        raise EngineError(f"--scheduler {address}: cannot reach the Dask scheduler "
                          f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'no answer'})") from None  # fmt: skip
    if not isinstance(ident, dict) or ident.get("type") != "Scheduler":
        what = ident.get("type") if isinstance(ident, dict) else type(ident).__name__
        raise EngineError(f"--scheduler {address}: answers as {what!r}, not as a Dask scheduler")
    return ident


@contextmanager
def open_engine(workers: int = 0, scheduler: str | None = None) -> Iterator[Engine]:
    """The engine for one command: a LocalCluster of ``workers`` processes (0 = the CPUs), or
    the cluster at ``scheduler``. Raises EngineError when it cannot be started or reached."""
    from distributed import Client, LocalCluster

    if scheduler:
        check_scheduler_address(scheduler)
        probe_scheduler(scheduler)
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise EngineError(f"--scheduler {scheduler}: cannot reach the Dask scheduler "
                              f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'no answer'})") from None  # fmt: skip
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except (TimeoutError, OSError):
            client.close()
            raise EngineError(f"--scheduler {scheduler}: the scheduler has no workers "
                              f"(none joined within {CONNECT_TIMEOUT_S:g} s)") from None  # fmt: skip
        try:
            yield Engine(client, f"the Dask cluster at {scheduler}")
        finally:
            client.close()
        return
    n = workers or (os.cpu_count() or 1)
    # A stop signal while the cluster starts is held until it has started: interrupted half-way,
    # LocalCluster can neither be used nor closed (its atexit close raises), and its workers
    # would outlive the command.
    with _held_stop_signals() as held:
        # no dashboard; the scheduler's own HTTP routes (health, metrics) on a free port, not 8787
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               scheduler_kwargs={"dashboard_address": ":0"}, silence_logs=logging.ERROR)  # fmt: skip
        client = Client(cluster, set_as_default=False)
    try:
        if held:
            raise KeyboardInterrupt
        client.register_plugin(DieWithDriver())
        yield Engine(client, f"a local Dask cluster of {n} worker process{'es' if n > 1 else ''}")
    finally:
        client.close()
        cluster.close()


@contextmanager
def _held_stop_signals() -> Iterator[list[int]]:
    """SIGINT, SIGTERM and SIGHUP noted, not acted on, inside the block; yields the list of those
    that came (the caller acts on them once it can clean up)."""
    import signal
    import threading

    from emulator.runtime.lifeline import STOP_SIGNALS

    came: list[int] = []
    if threading.current_thread() is not threading.main_thread():  # handlers live in the main thread
        yield came
        return
    old = {s: signal.signal(s, lambda signum, _frame: came.append(signum)) for s in STOP_SIGNALS}
    try:
        yield came
    finally:
        for s, h in old.items():
            signal.signal(s, h)

