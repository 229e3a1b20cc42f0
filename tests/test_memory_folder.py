"""A memory folder is replaced as a whole and read back checked; file permissions suit a shared cache; ids from
results files never name paths outside the output folder; killed writers' temp folders are cleaned."""

import os
import stat
import time

import numpy as np
import pytest

from mgnav.errors import GraphFileError, InvalidInputError, ResultsError
from mgnav.io_utils import atomic_write, atomic_write_text, clean_stale_temps, replace_dir
from mgnav.memory import SceneMemory
from mgnav.smg import SmgConfig, SparseMemoryGraph
from mgnav.viz.results import episode_pictures, inside, safe_name


def small_memory(x=0.0, n=3):
    rng = np.random.default_rng(int(x))
    pos = np.c_[np.arange(n) + x, np.zeros(n), np.zeros(n)].astype(np.float32)
    graph = SparseMemoryGraph.from_arrays(pos, rng.normal(size=(n, 8)).astype(np.float32), np.arange(n),
                                          edges=np.c_[np.arange(n - 1), np.arange(1, n)])
    poses = np.c_[pos[:, 0], pos[:, 2], np.zeros(n)].astype(np.float32)
    return SceneMemory(graph, poses, np.zeros((n, 8, 8, 3), np.uint8), np.zeros((0, 2), np.float32),
                       poses[:, :2].copy())


def test_memory_is_replaced_as_a_whole(tmp_path):
    out = tmp_path / "mem"
    small_memory(0.0).save(out)
    small_memory(10.0, n=4).save(out)
    loaded = SceneMemory.load(out)
    assert loaded.graph.num_nodes == 4 and loaded.keyframe_poses[0, 0] == 10.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mem"], "no temp or old folder is left"


def test_fallback_swap_is_recovered_when_killed_between_the_renames(tmp_path, monkeypatch):
    """Where the system has no one-step swap, the old folder waits aside and `load` puts it back."""
    import mgnav.io_utils as io_utils

    out = tmp_path / "mem"
    small_memory(0.0).save(out)
    monkeypatch.setattr(io_utils, "_exchange", lambda a, b: False)

    def killed(name, detail=""):
        if detail == "between":
            raise KeyboardInterrupt  # stands for the kill: the second rename never happens

    monkeypatch.setattr(io_utils, "point", killed)
    with pytest.raises(KeyboardInterrupt):
        small_memory(10.0, n=4).save(out)
    assert not out.exists()
    assert SceneMemory.load(out).graph.num_nodes == 3, "the old memory is back"


def test_an_output_that_cannot_hold_a_memory_is_refused(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(InvalidInputError, match="is a file"):
        small_memory().save(tmp_path / "file")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(InvalidInputError, match="not a memory .*notes.txt"):
        small_memory().save(tmp_path / "mine")
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


def test_damaged_keyframes_are_a_graph_file_error(tmp_path):
    out = small_memory().save(tmp_path / "mem")
    data = (out / "keyframes.npz").read_bytes()
    (out / "keyframes.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(GraphFileError, match="truncated or corrupted"):
        SceneMemory.load(out)
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0x10
    (out / "keyframes.npz").write_bytes(bytes(flipped))
    with pytest.raises(GraphFileError):
        SceneMemory.load(out)


def test_files_and_folders_get_normal_permissions(tmp_path):
    old = os.umask(0o022)
    def own_file(p):  # a writer that replaces the temporary file with one of its own, as safetensors does
        p.unlink()
        os.close(os.open(p, os.O_CREAT | os.O_WRONLY, 0o600))

    try:
        atomic_write_text(tmp_path / "a.json", "{}")
        atomic_write(tmp_path / "b.safetensors", own_file)
        out = small_memory().save(tmp_path / "mem")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.json").stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "b.safetensors").stat().st_mode) == 0o644
    assert stat.S_IMODE(out.stat().st_mode) == 0o755
    assert stat.S_IMODE((out / "keyframes.npz").stat().st_mode) == 0o644


def test_stale_temps_of_killed_writers_are_cleaned(tmp_path):
    old_tmp, young_tmp, other = tmp_path / ".tour.abc.tmp", tmp_path / ".tour.def.tmp", tmp_path / ".hidden"
    for d in (old_tmp, young_tmp, other):
        d.mkdir()
    (tmp_path / ".x.json.q1.tmp.json").write_text("half")
    hours_ago = time.time() - 7 * 3600
    for p in (old_tmp, other, tmp_path / ".x.json.q1.tmp.json"):
        os.utime(p, (hours_ago, hours_ago))
    removed = clean_stale_temps(tmp_path)
    assert sorted(p.name for p in removed) == [".tour.abc.tmp", ".x.json.q1.tmp.json"]
    assert young_tmp.exists() and other.exists()


def test_ids_never_name_paths_outside(tmp_path):
    assert "/" not in safe_name("mgnav_01000", "../../x")
    assert safe_name("mgnav_01000", "../../x").startswith("mgnav_01000_")
    with pytest.raises(ResultsError, match="points outside"):
        inside(tmp_path, "../../etc", "the record's memory")
    with pytest.raises(ResultsError, match="not a relative path"):
        inside(tmp_path, "/etc", "the record's memory")
    assert inside(tmp_path, "memory/a/b", "m") == (tmp_path / "memory/a/b").resolve()


def test_viz_episodes_writes_inside_the_output_folder(tmp_path):
    import json

    from mgnav.eval.results import ResultsFolder, unlock

    res = tmp_path / "res"
    folder = ResultsFolder.open(res, {"task": "imagenav"})
    rec = {"scene_id": "mgnav_01000", "episode_id": "../../escaped", "success": 0.0, "spl": 0.0,
           "trajectory": [[0, 0], [1, 1]], "memory": None}
    folder.append(rec)
    unlock(res)
    written = episode_pictures(res, tmp_path / "cache", tmp_path / "pics", progress=False)
    assert len(written) == 1 and written[0].parent == tmp_path / "pics"
    assert not (tmp_path / "escaped.png").exists()
    with open(res / "episodes.jsonl", "a") as fh:
        fh.write(json.dumps({**rec, "episode_id": "2", "memory": "../../../etc"}) + "\n")
    with pytest.raises(ResultsError, match="points outside"):
        episode_pictures(res, tmp_path / "cache", tmp_path / "pics", progress=False)


def test_replace_dir_into_an_absent_place(tmp_path):
    new = tmp_path / "new"
    new.mkdir()
    (new / "f").write_text("1")
    replace_dir(new, tmp_path / "out")
    assert (tmp_path / "out" / "f").read_text() == "1"


def test_config_fields_that_would_overflow_the_core_are_refused():
    with pytest.raises(InvalidInputError, match="SmgConfig.keyframes"):
        SmgConfig(keyframes=-1)
    with pytest.raises(InvalidInputError, match="SmgConfig.top_k"):
        SmgConfig(top_k=2**64)
    with pytest.raises(InvalidInputError, match="SmgConfig.spacing"):
        SmgConfig(spacing=float("nan"))
