"""Bad input at the Rust boundary (`mgnav._core`): integers out of range, damaged or foreign graph files, files
that never end, edges shorter than their nodes are apart, and allocations that fail. Each is a clear Python
exception, never an abort, a hang, an `OverflowError` or a silently changed graph."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from mgnav import _core
from mgnav.errors import GraphFileError, InvalidInputError
from mgnav.smg import SmgConfig, SparseMemoryGraph

U64, U32 = 2**64, 2**32


def small_graph(metadata=None) -> SparseMemoryGraph:
    t = np.linspace(0, 6, 25)
    positions = np.stack([t, np.zeros_like(t), np.zeros_like(t)], axis=1)
    rotations = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
    embeddings = np.stack([np.cos(t), np.sin(t), np.ones_like(t)], axis=1)
    return SparseMemoryGraph.build(positions, rotations, embeddings, metadata=metadata or {"encoder": "test"})


@pytest.fixture(scope="module")
def graph() -> SparseMemoryGraph:
    return small_graph()


@pytest.mark.parametrize(
    ("change", "name"),
    [({"keyframes": -1}, "keyframes"), ({"keyframe_pool": U64}, "keyframe_pool"), ({"top_k": U64 + 5}, "top_k")],
)
def test_build_integers_out_of_range_name_the_parameter(change, name):
    # SmgConfig checks its integers when it is made, before anything reaches the core.
    with pytest.raises(InvalidInputError, match=rf"SmgConfig.{name} must be an integer within \[0, {1 << 20}\]"):
        SmgConfig(**change)


def test_graph_method_integers_out_of_range(graph):
    core = graph._core
    for call, name in [
        (lambda: core.plan(U64, 0), "start"),
        (lambda: core.dijkstra(0, -1), "goal"),
        (lambda: core.neighbors(-3), "node"),
        (lambda: core.block_edge(0, U64 * U64), "b"),
        (lambda: core.path_length([0, U64]), r"path\[1\]"),
        (lambda: core.localize(np.ones(3, np.float32), top_k=U64), "top_k"),
        (lambda: core.localize_batch(np.ones((1, 3), np.float32), top_k=-1), "top_k"),
        (lambda: core.plan(1.5, 0), "start"),
        (lambda: core.plan(True, 0), "start"),
    ]:
        with pytest.raises(InvalidInputError, match=rf"{name} must be an integer in \[") as info:
            call()
        assert not isinstance(info.value, OverflowError)
    # numpy integers are integers.
    assert core.plan(np.int64(0), np.uint8(0)) == [0]


def test_scheduler_and_collision_integers_out_of_range():
    with pytest.raises(InvalidInputError, match=rf"t_global must be an integer in \[0, {U32 - 1}\], got {U32}"):
        _core.Scheduler(U32, 1, 0.5, 0.0)
    with pytest.raises(InvalidInputError, match="t_local"):
        _core.Scheduler(1, -1, 0.5, 0.0)
    s = _core.Scheduler(1, 1, 0.5, 0.0)
    with pytest.raises(InvalidInputError, match=r"candidates\[0\]"):
        s.select([U64], [0.9])
    with pytest.raises(InvalidInputError, match=r"id must be an integer in \[0, 4294967295\], got -1"):
        _core.CollisionWorld().remove(-1)
    # A huge value is shown shortened, not as thousands of digits (nor as Python's refusal to print them).
    with pytest.raises(InvalidInputError, match=r"got 10000000000000000000\.\.\. \(1001 digits\)") as info:
        _core.Scheduler(10**1000, 1, 0.5, 0.0)
    with pytest.raises(InvalidInputError, match="got an integer of 16610 bits"):
        _core.Scheduler(10**5000, 1, 0.5, 0.0)
    assert len(str(info.value)) < 200


def test_equal_graphs_write_equal_bytes(tmp_path):
    keys = [f"key{i}" for i in range(30)]
    a = small_graph({k: "v" + k for k in keys})
    b = small_graph({k: "v" + k for k in reversed(keys)})
    assert a.to_bytes() == b.to_bytes()
    a.save(tmp_path / "a.smg")
    b.save(tmp_path / "b.smg")
    assert (tmp_path / "a.smg").read_bytes() == (tmp_path / "b.smg").read_bytes()


def test_header_bit_flips_fail_to_load(graph, tmp_path):
    """Every single-bit flip in the header (config, metadata, version, tensor table) fails: before version 2 the
    checksum covered the tensors only, and flips in `top_k` or `spacing` loaded with the changed value."""
    data = graph.to_bytes()
    header_end = 8 + int.from_bytes(data[:8], "little")
    config_at = data.index(b"top_k")
    # The whole header of this small graph is a few hundred bytes: every bit of it, plus a sample of the payload.
    positions = list(range(header_end)) + list(range(header_end, len(data), 7))
    loaded = []
    for i in positions:
        for bit in range(8):
            bad = bytearray(data)
            bad[i] ^= 1 << bit
            try:
                SparseMemoryGraph.from_bytes(bytes(bad))
                loaded.append((i, bit))
            except GraphFileError:
                pass
    assert config_at < header_end
    assert loaded == []


def test_loader_refuses_non_regular_files_without_reading_them(tmp_path):
    """A FIFO or /dev/zero used to be read until the process was killed; each must fail at once."""
    fifo = tmp_path / "fifo.smg"
    os.mkfifo(fifo)
    script = textwrap.dedent(
        f"""
        from mgnav.errors import GraphFileError
        from mgnav.smg import SparseMemoryGraph
        for path in [{str(fifo)!r}, "/dev/zero", {str(tmp_path)!r}]:
            try:
                SparseMemoryGraph.load(path)
            except GraphFileError as e:
                assert "not a regular file" in str(e), e
            else:
                raise SystemExit(path + " loaded")
        print("ok")
        """
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "ok" in done.stdout, done.stderr


def test_big_foreign_file_is_refused_from_its_header(tmp_path):
    path = tmp_path / "big.smg"
    with open(path, "wb") as f:
        f.write((16).to_bytes(8, "little") + b'{"a":1}' + b" " * 9)
        f.truncate(2**31)  # 2 GiB, sparse: reading it whole would take seconds and the memory
    with pytest.raises(GraphFileError, match="format is None"):
        SparseMemoryGraph.load(path)


def test_edge_shorter_than_an_overflowing_distance_is_refused():
    """Centres 2e19 m apart: their f32 squared distance is inf and the old check compared NaN (and passed)."""
    positions = np.array([[0, 0, 0], [2e19, 0, 0]], np.float32)
    with pytest.raises(InvalidInputError, match=r"edge 0 = \(0, 1\) has length 1"):
        SparseMemoryGraph.from_arrays(positions, np.eye(2, dtype=np.float32), np.array([0, 1]),
                                      edges=np.array([[0, 1]]), edge_lengths=np.array([1.0], np.float32))


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_AS is how the allocation is made to fail")
def test_failed_allocation_is_memory_error_not_an_abort():
    """Under an address-space limit, copying a 400 MB input must raise MemoryError (it used to abort)."""
    script = textwrap.dedent(
        """
        import resource
        import numpy as np
        from mgnav import _core
        c = 100_000_000
        keyframes = np.ones((1, c), np.float32)
        with open("/proc/self/status") as f:
            vm = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmSize"))
        resource.setrlimit(resource.RLIMIT_AS, (vm + 200_000_000, resource.RLIM_INFINITY))
        try:
            _core.SmgGraph.from_arrays(
                np.zeros((1, 3), np.float32), keyframes, np.zeros(1, np.uint32), np.zeros(1, np.uint32),
                np.zeros((0, c), np.float32), np.zeros(0, np.uint32), np.zeros(0, np.uint32),
                np.zeros((0, 2), np.uint32), np.zeros(0, np.float32), 1.0, 0.5, 4, 8, 0.75, 5, {})
        except MemoryError as e:
            print("MemoryError:", e)
        """
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f"exit {done.returncode}: {done.stderr[-2000:]}"
    assert "MemoryError: cannot allocate 400000000 bytes for keyframes" in done.stdout, done.stdout + done.stderr
