"""The local backend of `mgnav eval`: worker processes on this machine (or this process alone for one worker)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

from mgnav.eval import worker


@contextmanager
def local_pool(workers: int, init_args: tuple) -> Iterator[Callable[[Callable, list], Iterator]]:
    """A `map(fn, items)` over `workers` processes that keep their models and scenes between items."""
    if workers <= 1:
        worker.init(*init_args)
        yield lambda fn, items: map(fn, items)
        return
    import multiprocessing as mp

    ctx = mp.get_context("spawn")  # torch and pybullet are not fork-safe
    with ctx.Pool(workers, initializer=worker.init, initargs=init_args) as pool:
        yield lambda fn, items: pool.imap_unordered(fn, items, chunksize=1)
