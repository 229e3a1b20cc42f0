"""The Ray backend of `mgnav eval`: the same workers as the local pool, as Ray actors, so one results folder
is fed the same way whether the episodes run on this machine or on a cluster (`--ray-address HOST:PORT`).

Each actor keeps its models and scenes between episodes, like a local worker process; on a cluster, each node
gets as many actors as `--workers` asks in all, and throughput scales with them because episodes are
independent and the only shared state (the cache of tours and graphs) is written atomically."""

from __future__ import annotations

import socket
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from mgnav.errors import ConfigError


def check_address(address: str, timeout: float = 3.0) -> None:
    """Fails fast with a clear message when a Ray head does not answer (ray.init would hang for long)."""
    if address in ("auto", "local"):
        return
    host_port = address.split("://", 1)[-1]
    host, _, port = host_port.rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(f"Ray address {address!r} is not HOST:PORT (e.g. 127.0.0.1:6379)")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise ConfigError(f"Ray address {address!r} does not answer ({exc.strerror or exc})") from None


@contextmanager
def ray_pool(workers: int, init_args: tuple, address: str | None = None) -> Iterator[Callable]:
    try:
        import ray
        from ray.util import ActorPool
    except ImportError:
        raise ConfigError("--backend ray needs Ray: pip install 'mgnav[ray]'") from None
    if address:
        check_address(address)
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False)

    @ray.remote(num_cpus=1)
    class EpisodeActor:
        def __init__(self, *args):
            from mgnav.eval import runner

            runner._worker_init(*args)

        def call(self, fn, item):
            return fn(item)

    actors = [EpisodeActor.remote(*init_args) for _ in range(max(1, workers))]
    pool = ActorPool(actors)
    try:
        yield lambda fn, items: pool.map_unordered(lambda a, item: a.call.remote(fn, item), items)
    finally:
        for actor in actors:
            ray.kill(actor)
        if started:
            ray.shutdown()
