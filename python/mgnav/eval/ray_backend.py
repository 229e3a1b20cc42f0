"""The Ray backend of `mgnav eval`: the same workers as the local pool, as Ray actors, so one results folder
is fed the same way whether the episodes run on this machine or on a cluster (`--ray-address HOST:PORT`).

Each actor keeps its models and scenes between episodes, like a local worker process; on a cluster, each node
gets as many actors as `--workers` asks in all, and throughput scales with them because episodes are
independent and the only shared state (the cache of tours and graphs) is written atomically.

Without `--ray-address` (or with `local`) a Ray is started on this machine for the run, listening on loopback
only: nothing outside the machine can reach its servers."""

from __future__ import annotations

import ipaddress
import socket
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from mgnav.errors import ConfigError

LOOPBACK = "127.0.0.1"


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


def start_local_ray(workers: int) -> None:
    """Starts a Ray on this machine whose servers (GCS, raylet, object manager, workers) listen on loopback only.

    Ray binds them to loopback when the node's IP is a loopback address, but `ray.init` replaces a loopback
    `_node_ip_address` by the machine's outward address unless Ray clusters are switched off on this machine
    (`RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`, read once when Ray is imported). The switch is turned off for the
    start only, so it also holds when Ray was imported before; the node's IP is checked afterwards."""
    import ray
    from ray._private import ray_constants

    saved = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        ray.init(num_cpus=max(1, workers), include_dashboard=False, dashboard_host=LOOPBACK,
                 _node_ip_address=LOOPBACK, log_to_driver=False)
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = saved
    node_ip = ray.util.get_node_ip_address()
    if not ipaddress.ip_address(node_ip).is_loopback:
        ray.shutdown()
        raise ConfigError(f"the local Ray came up on {node_ip}, not on loopback {LOOPBACK}; refusing to run it "
                          "reachable from the network (start one with `ray start --head` and pass --ray-address)")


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
        if address and address != "local":
            ray.init(address=address, log_to_driver=False)
        else:
            start_local_ray(workers)

    @ray.remote(num_cpus=1)
    class EpisodeActor:
        def __init__(self, *args):
            from mgnav.eval import worker

            worker.init(*args)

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
