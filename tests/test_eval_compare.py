"""`mgnav compare`: paired differences over the common episodes of two results folders."""

import pytest

from mgnav.cli import main
from mgnav.errors import ResultsError
from mgnav.eval.compare import compare
from mgnav.eval.results import ResultsFolder
from mgnav.eval.tables import discover


def _run(path, config, outcomes):
    folder = ResultsFolder.open(path, config)
    for i, (success, collisions) in enumerate(outcomes):
        folder.append({"scene_id": "mgnav_01000", "episode_id": str(i), "success": success, "spl": 0.5 * success,
                       "soft_spl": 0.5, "steps": 100, "collisions": collisions, "distance_to_goal": 1.0})
    return discover([path])[0]


BASE = {"task": "instance-imagenav", "variant": "full", "obstacles": 0, "episodes": 4}


def test_paired_differences_over_common_episodes(tmp_path):
    a = _run(tmp_path / "a", BASE, [(1, 0), (1, 2), (0, 4), (1, 0)])
    b = _run(tmp_path / "b", {**BASE, "obstacles": 10, "episodes": 3}, [(1, 5), (0, 6), (1, 4)])
    c = compare(a, b)
    assert c.episodes == 3  # episode 3 is A's only
    assert c.differs == {"obstacles": (0, 10)}, "the episode count is not a setting that makes runs differ"
    sr = c.rows[0]
    assert (sr.label, sr.a, sr.b) == ("SR", pytest.approx(200 / 3), pytest.approx(200 / 3))
    assert sr.mean == pytest.approx(0.0) and sr.stderr == pytest.approx(100 / 3 ** 0.5)
    coll = next(d for d in c.rows if d.label == "collisions")
    assert coll.mean == pytest.approx(3.0) and coll.stderr == pytest.approx((7 / 3) ** 0.5)
    assert (c.only_a, c.only_b) == (1, 1)


def test_runs_of_different_tasks_or_without_common_episodes_are_refused(tmp_path):
    a = _run(tmp_path / "a", BASE, [(1, 0)])
    with pytest.raises(ResultsError, match="only runs of one task"):
        compare(a, _run(tmp_path / "b", {**BASE, "task": "imagenav"}, [(1, 0)]))
    empty = _run(tmp_path / "c", {**BASE, "variant": "no-adapter"}, [])
    with pytest.raises(ResultsError, match="no finished episode in common"):
        compare(a, empty)


def test_the_command_prints_the_table_and_names_bad_folders(tmp_path, capsys):
    _run(tmp_path / "a", BASE, [(1, 0), (0, 0)])
    _run(tmp_path / "b", {**BASE, "variant": "no-adapter"}, [(1, 0), (1, 0)])
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "c.md")]) == 0
    out = capsys.readouterr().out
    assert "| SR | 50.0 | 100.0 | +50.0 +- 50.0 |" in out and "variant: 'full' -> 'no-adapter'" in out
    assert (tmp_path / "c.md").read_text().strip() == out.strip()
    assert main(["compare", str(tmp_path), str(tmp_path / "a")]) == 2
    assert "holds 2 results folders" in capsys.readouterr().err
