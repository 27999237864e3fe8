"""The executors shared by the dataset builder and the benchmark, and connecting to Ray without hanging.

Both commands take ``executor="process"`` (work on this machine) or ``"ray"`` (Ray tasks, on a cluster
when an address is given). ``ray.init`` waits a long time for a cluster that does not answer (minutes
with an address nothing listens on), so :func:`init_ray` first opens a TCP connection to the address
the user gave (``RAY_ADDRESS`` included) and gives up after :data:`CONNECT_TIMEOUT_S` seconds, then
runs ``ray.init`` with a deadline of :data:`INIT_TIMEOUT_S` seconds; either failure is a
``ConnectionError`` naming the address. No other address is ever contacted. A job that fails on any executor
is a :class:`JobFailed` naming it (the command line prints its traceback and that line).
"""

from __future__ import annotations

import logging
import os
import socket
import sys
import threading
import warnings
from typing import Any

#: the executors every command accepts
EXECUTORS = ("process", "ray")
#: seconds a TCP connection to the Ray address may take before the address counts as dead
CONNECT_TIMEOUT_S = 5.0
#: seconds ``ray.init`` may take to connect once the address answers (with the probe, under a minute in all)
INIT_TIMEOUT_S = 45.0
#: addresses that name no host: Ray resolves them itself (a running local cluster, or a new one)
_NO_HOST = ("auto", "local")


def resolve_executor(executor: str, address: str | None = None, legacy_local: bool = False) -> str:
    """Check an executor name and its address.

    :param executor: ``"process"`` or ``"ray"``.
    :param address: a Ray address; only with ``"ray"``.
    :param legacy_local: accept ``"local"`` (the benchmark's old name) as a deprecated alias of ``"process"``.
    :return: the executor's name.
    :raises ValueError: an unknown executor, or an address without ``"ray"``.
    """
    if executor == "local" and legacy_local:
        warnings.warn("executor 'local' is deprecated; use 'process' (the same: work on this machine)",
                      DeprecationWarning, stacklevel=3)
        executor = "process"
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; expected one of {EXECUTORS}")
    if address is not None and executor != "ray":
        raise ValueError(f"address {address!r} is a Ray cluster address; pass executor 'ray' with it")
    if address is not None and not str(address).strip():
        raise ValueError("the Ray address is empty; expected HOST:PORT (the address `ray start --head` prints)")
    return executor


def parse_address(address: str) -> tuple[str, int] | None:
    """The ``(host, port)`` a Ray address points at, or None for ``"auto"`` / ``"local"``.

    :param address: ``HOST:PORT`` (the cluster's GCS), ``ray://HOST[:PORT]`` (Ray Client, port 10001 by
        default), ``[IPv6]:PORT``, ``auto`` or ``local``.
    :return: the host and port to probe.
    :raises ValueError: the address has no host or no valid port.
    """
    text = str(address).strip()
    if text in _NO_HOST:
        return None
    client = text.startswith("ray://")
    rest = text[len("ray://"):] if client else text
    rest = rest.split("/", 1)[0]
    if rest.startswith("["):  # [IPv6]:port
        host, _, tail = rest[1:].partition("]")
        port_text = tail[1:] if tail.startswith(":") else ""
    elif rest.count(":") == 1:
        host, port_text = rest.split(":")
    else:
        host, port_text = rest, ""
    if not port_text and client:
        port_text = "10001"
    if not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ValueError(f"Ray address {address!r} is not HOST:PORT or ray://HOST[:PORT] (the address "
                         "`ray start --head` prints), 'auto' or 'local'")
    return host, int(port_text)


def probe_address(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Open (and close) a TCP connection to a Ray address.

    :param address: the address (see :func:`parse_address`); ``"auto"`` and ``"local"`` are not probed.
    :param timeout: seconds before giving up.
    :raises ConnectionError: nothing answers at the address within ``timeout``.
    """
    target = parse_address(address)
    if target is None:
        return
    try:
        with socket.create_connection(target, timeout=timeout):
            pass
    except OSError as err:
        reason = "timed out" if isinstance(err, socket.timeout) else (err.strerror or str(err))
        raise ConnectionError(f"no Ray cluster answers at {address!r} ({target[0]}:{target[1]}: {reason}, "
                              f"{timeout:g} s limit); start one with `ray start --head` or check the address") from None


def check_ray_address(address: str | None = None, timeout: float = CONNECT_TIMEOUT_S) -> str | None:
    """The address Ray would connect to (``address``, else ``RAY_ADDRESS``), probed unless Ray is initialised.

    Lets a command refuse a dead address before any work, long before it needs the cluster.

    :param address: the address given, or None.
    :param timeout: seconds the TCP probe may take.
    :return: the address (None: a local Ray will be started, or the initialised one used).
    :raises ConnectionError: nothing answers at the address.
    :raises ValueError: the address is malformed.
    """
    ray = sys.modules.get("ray")
    if ray is not None and getattr(ray, "is_initialized", lambda: False)():
        return None  # the initialised Ray is used; no address is contacted
    address = address if address is not None else (os.environ.get("RAY_ADDRESS") or None)
    if address is not None:
        probe_address(address, timeout)
    return address


class JobFailed(RuntimeError):
    """A job raised (or its worker died): names its row, seed and results folder.

    :param job: the job (its ``row``, ``seed`` and ``where``: :class:`gan_transfer.benchmark.executor.Job`).
    :param error: what it raised.
    :param details: the worker's traceback, as text.
    :param saved: how many results of this call were saved before (they are kept: a rerun resumes).
    """

    def __init__(self, job: Any, error: BaseException, details: str = "", saved: int = 0) -> None:
        self.row, self.seed, self.where, self.details, self.saved = job.row, job.seed, job.where, details, saved
        self.error_type = type(error).__name__
        super().__init__(f"row {job.row!r} seed {job.seed} ({job.where}) failed: {self.error_type}: {error} "
                         f"({saved} finished results of this call are saved; a rerun computes only what is missing)")


class _DropSigtermNotice(logging.Filter):
    """ray.init in a helper thread logs that it set no SIGTERM handler; that is intended here."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "SIGTERM handler is not set" not in record.getMessage()


def init_ray(address: str | None = None, num_cpus: int | None = None, connect_timeout: float = CONNECT_TIMEOUT_S,
             init_timeout: float = INIT_TIMEOUT_S) -> bool:
    """Initialise Ray unless it already is: connect to ``address`` (or ``RAY_ADDRESS``), else start a local Ray.

    :param address: a cluster address (see :func:`parse_address`); ``None``: ``RAY_ADDRESS`` if set, else a
        new local Ray with ``num_cpus`` CPUs.
    :param num_cpus: CPUs of a new local Ray (``None``: every CPU); not used when connecting.
    :param connect_timeout: seconds the TCP probe of the address may take.
    :param init_timeout: seconds ``ray.init`` may take when connecting to an address.
    :return: whether this call initialised Ray (then the caller shuts it down when done).
    :raises ImportError: Ray is not installed.
    :raises ConnectionError: the address does not answer, or Ray does not connect within the deadline.
    """
    address = check_ray_address(address, connect_timeout)  # first: a dead address is named even without Ray
    try:
        import ray
    except ImportError:
        raise ImportError("the Ray executor needs Ray: pip install 'gan-transfer[distributed]'") from None
    if ray.is_initialized():
        return False
    if address is None:
        ray.init(num_cpus=num_cpus, include_dashboard=False)
        return True
    outcome: dict[str, Any] = {}

    def connect() -> None:
        try:
            ray.init(address=address, include_dashboard=False)
            outcome["ok"] = True
        except BaseException as err:  # noqa: BLE001 (handed to the caller's thread below)
            outcome["error"] = err

    worker_logger = logging.getLogger("ray._private.worker")
    notice = _DropSigtermNotice()
    worker_logger.addFilter(notice)
    # a daemon thread: if Ray never answers, the process can still exit
    thread = threading.Thread(target=connect, name="gan-transfer-ray-init", daemon=True)
    thread.start()
    thread.join(init_timeout)
    worker_logger.removeFilter(notice)
    if thread.is_alive():
        raise ConnectionError(f"Ray did not connect to {address!r} within {init_timeout:g} s (the port answers, but "
                              "no Ray cluster replied); check the address and that the cluster runs this Ray version")
    if "error" in outcome:
        err = outcome["error"]
        raise ConnectionError(f"Ray could not connect to {address!r}: {err}") from err
    return True
