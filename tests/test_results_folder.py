"""The results folder under damage and concurrency: a bad line loses no record, one writer at a time, readers
of a folder being written skip its torn last line, ids of episode files resume."""

import json
import os
import subprocess
import sys
import textwrap

import pytest

from mgnav.errors import ResultsError
from mgnav.eval.results import QUARANTINE, ResultsFolder, ResultsWarning, read_records, unlock
from mgnav.eval.tables import discover

CFG = {"task": "imagenav", "variant": "full"}


def record(ep):
    return {"scene_id": "mgnav_01000", "episode_id": str(ep), "success": 1.0, "spl": 0.5, "soft_spl": 0.5}


def _lines(path):
    return path.read_bytes().decode(errors="replace").splitlines()


def test_a_garbage_line_in_the_middle_keeps_the_records_after_it(tmp_path):
    folder = ResultsFolder.open(tmp_path, CFG)
    for ep in range(2):
        folder.append(record(ep))
    with open(tmp_path / "episodes.jsonl", "ab") as fh:
        fh.write(b"\x00\xffnot json at all\n[1, 2]\n")
    folder.append(record(2))
    folder.append(record(3))
    unlock(tmp_path)
    with pytest.warns(ResultsWarning, match="2 line\\(s\\) are not records"):
        again = ResultsFolder.open(tmp_path, CFG)
    assert again.done == {("mgnav_01000", str(e)) for e in range(4)}
    assert [json.loads(l)["episode_id"] for l in _lines(tmp_path / "episodes.jsonl")] == ["0", "1", "2", "3"]
    aside = (tmp_path / QUARANTINE).read_bytes()
    assert b"not json at all" in aside and b"[1, 2]" in aside
    unlock(tmp_path)
    assert len(ResultsFolder.open(tmp_path, CFG).records) == 4  # repaired once: no warning the second time
    unlock(tmp_path)


def test_a_torn_last_line_is_cut_and_kept_aside(tmp_path):
    folder = ResultsFolder.open(tmp_path, CFG)
    folder.append(record(0))
    with open(tmp_path / "episodes.jsonl", "ab") as fh:
        fh.write(b'{"scene_id": "mgnav_01000", "episode_id": "1", "succ')
    unlock(tmp_path)
    again = ResultsFolder.open(tmp_path, CFG)
    assert again.done == {("mgnav_01000", "0")}
    assert (tmp_path / "episodes.jsonl").read_bytes().endswith(b"}\n")
    assert b'"succ' in (tmp_path / QUARANTINE).read_bytes()
    unlock(tmp_path)


def test_readers_skip_the_torn_line_of_a_folder_being_written(tmp_path):
    folder = ResultsFolder.open(tmp_path, {**CFG, "scene_seeds": [1000]})
    folder.append(record(0))
    with open(tmp_path / "episodes.jsonl", "ab") as fh:
        fh.write(b'{"scene_id": "mgnav_01000", "episo')
    before = (tmp_path / "episodes.jsonl").read_bytes()
    assert [r["episode_id"] for r in read_records(tmp_path)] == ["0"]
    (run,) = discover([tmp_path])
    assert run.summary["episodes"] == 1
    assert (tmp_path / "episodes.jsonl").read_bytes() == before, "a reader never changes the folder"
    unlock(tmp_path)


def test_a_second_writer_fails_at_once_naming_the_holder(tmp_path):
    ResultsFolder.open(tmp_path, CFG)
    code = textwrap.dedent(f"""
        import sys
        from mgnav.errors import ResultsError
        from mgnav.eval.results import ResultsFolder
        try:
            ResultsFolder.open({str(tmp_path)!r}, {CFG!r})
        except ResultsError as exc:
            print(exc); sys.exit(3)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 3, out.stderr
    assert f"pid {os.getpid()}" in out.stdout and "another --out" in out.stdout
    unlock(tmp_path)
    # a killed holder's lock is released by the OS
    with subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys, time
        from mgnav.eval.results import ResultsFolder
        ResultsFolder.open({str(tmp_path)!r}, {CFG!r}); print("locked", flush=True); time.sleep(60)
    """)], stdout=subprocess.PIPE, text=True) as holder:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(ResultsError, match=f"pid {holder.pid}"):
            ResultsFolder.open(tmp_path, CFG)
        holder.kill()
        holder.wait(timeout=30)
    assert ResultsFolder.open(tmp_path, CFG).records == []
    unlock(tmp_path)


def test_outputs_that_cannot_be_results_folders_are_named(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(ResultsError, match="is a file"):
        ResultsFolder.open(tmp_path / "file", CFG)
    with pytest.raises(ResultsError, match="cannot create results folder"):
        ResultsFolder.open("/proc/mgnav-no/such", CFG)


def test_episodes_file_ids_resume(tmp_path, monkeypatch):
    """Records of an episodes file carry the file's ids: a rerun must see them as finished."""
    from types import SimpleNamespace

    import mgnav.habitat.datasets
    from mgnav.eval import runner
    from mgnav.eval.config import EvalConfig

    config = EvalConfig(task="imagenav", episodes=3, scene_seeds=(1000,), episodes_file="eps.json")
    episodes = [SimpleNamespace(scene_id=s, episode_id=e) for s, e in
                [("mgnav_01000", "ep-a"), ("mgnav_01001", "other"), ("mgnav_01000", "ep-b"), ("mgnav_01000", "ep-c")]]
    monkeypatch.setattr(mgnav.habitat.datasets, "load_episode_file", lambda path, scene_map=None: episodes)
    keys = [t.key for t in runner.plan_tasks(config)]
    assert keys == [("mgnav_01000", "ep-a"), ("mgnav_01000", "ep-b"), ("mgnav_01000", "ep-c")]
    assert [t.key for t in runner.plan_tasks(EvalConfig(task="imagenav", episodes=2, scene_seeds=(1000,)))] == \
        [("mgnav_01000", "0"), ("mgnav_01000", "1")]
