"""Run chunks of work in local processes or on a Ray cluster, with one interface.

Both take ``init(*args)`` (builds per-worker state once, e.g. a scanner over a mesh) and
``work(item)``, and yield ``(key, result)`` as chunks finish; the results are the same
whichever runs them, because the work is a pure function of its chunk. Ray is optional:
it is used only when it is installed and an address is given (``auto``: the cluster that
``RAY_ADDRESS`` or a running ``ray start`` names, else a new local one; ``host:port``: join
that cluster).
"""
from __future__ import annotations

import functools
import signal
import socket
from typing import Any, Callable, Iterable, Iterator

#: Seconds a Ray address has to accept a connection before a build is refused.
RAY_CONNECT_S = 5.0


def ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which stops them cleanly (no worker tracebacks)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool_init(init: Callable, args: tuple) -> None:
    ignore_sigint()
    init(*args)


def pool_map(init: Callable, work: Callable, args: tuple, items: Iterable[tuple[Any, Any]],
             workers: int) -> Iterator[tuple[Any, Any]]:
    """``(key, work(item))`` for ``(key, item)`` pairs on ``workers`` local processes."""
    import multiprocessing as mp

    context = mp.get_context("forkserver")
    with context.Pool(workers, initializer=_pool_init, initargs=(init, args)) as pool:
        yield from pool.imap_unordered(functools.partial(_keyed, work), list(items))


def _keyed(work: Callable, pair: tuple[Any, Any]) -> tuple[Any, Any]:
    key, item = pair
    return key, work(item)


def ray_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("ray") is not None


def parse_ray_address(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``host:port`` (or ``ray://host:port``) address, None for
    ``auto``; anything else is refused naming the forms."""
    if address == "auto":
        return None
    host, sep, port = address.split("://", 1)[-1].rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--ray {address!r}: expected 'auto' or HOST:PORT (a Ray head's "
                         f"address, e.g. 10.0.0.5:6379)")
    return host.strip("[]"), int(port)


def check_ray_address(address: str, timeout: float = RAY_CONNECT_S) -> None:
    """ray.init waits on its own retries (minutes) for an address nobody answers and takes
    no connect timeout, so a TCP connect first says so within ``timeout`` seconds."""
    where = parse_ray_address(address)
    if where is None:
        return
    try:
        with socket.create_connection(where, timeout=timeout):
            pass
    except OSError as exc:
        raise RuntimeError(f"--ray {address}: nothing answers there within {timeout:g} s "
                           f"({exc}); start the cluster's head first (ray start --head), or "
                           f"leave --ray out to build on local processes") from None


def ray_map(init: Callable, work: Callable, args: tuple, items: Iterable[tuple[Any, Any]],
            address: str) -> Iterator[tuple[Any, Any]]:
    """The same as :func:`pool_map` on a Ray cluster: one actor per available CPU, each
    initialised once, chunks handed out as actors free up."""
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError("--ray needs the 'ray' package (pip install ray); without "
                           "--ray the build runs on local processes") from exc
    if not ray.is_initialized():
        check_ray_address(address)
        ray.init(address=None if address == "auto" else address, log_to_driver=False,
                 include_dashboard=False)

    @ray.remote
    class Worker:
        def __init__(self) -> None:
            init(*args)

        def run(self, item):
            return work(item)

    items = list(items)
    count = max(1, min(len(items), int(ray.available_resources().get("CPU", 1))))
    actors = [Worker.remote() for _ in range(count)]
    queue = list(items)
    running = {}
    for actor in actors:
        if queue:
            key, item = queue.pop(0)
            running[actor.run.remote(item)] = (key, actor)
    while running:
        ready, _ = ray.wait(list(running), num_returns=1)
        key, actor = running.pop(ready[0])
        yield key, ray.get(ready[0])
        if queue:
            next_key, item = queue.pop(0)
            running[actor.run.remote(item)] = (next_key, actor)
    for actor in actors:
        ray.kill(actor)
