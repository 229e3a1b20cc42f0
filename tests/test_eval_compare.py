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


def test_the_goal_node_row_pairs_how_often_retrieval_placed_the_goal_near_it(tmp_path):
    from mgnav.eval.results import summarize

    def run(name, errors):
        folder = ResultsFolder.open(tmp_path / name, BASE)
        for i, error in enumerate(errors):
            folder.append({"scene_id": "mgnav_01000", "episode_id": str(i), "success": 1, "spl": 1.0, "soft_spl": 1.0,
                           "steps": 10, "collisions": 0, "distance_to_goal": 0.5, "goal_node_error": error})
        return discover([tmp_path / name])[0]

    a, b = run("a", [0.5, 3.0, None, 1.9]), run("b", [2.5, 1.0, 1.0, 0.2])
    row = compare(a, b).rows[-1]
    assert row.label == "goal node <= 2 m" and (row.a, row.b) == (50.0, 75.0) and row.mean == pytest.approx(25.0)
    assert summarize(a.records)["goal_node_within_2m"] == 50.0  # no goal node counts as not localized
    assert all(d.label != "goal node <= 2 m" for d in compare(a, _run(tmp_path / "old", BASE, [(1, 0)])).rows)


def test_the_pose_error_pairs_believed_and_true_positions_step_by_step(tmp_path):
    from mgnav.eval.results import pose_error, summarize

    # three steps: the spin's first step had no belief; then the belief is 0.1 m and 0.3 m off
    record = {"trajectory": [[0, 0], [0, 0], [1, 0], [2, 0]], "estimated_trajectory": [[0, 0.1], [1, 0.3]]}
    assert pose_error(record) == pytest.approx(0.2)
    assert pose_error({"trajectory": [[0, 0]], "estimated_trajectory": []}) is None

    def run(name, offsets):
        folder = ResultsFolder.open(tmp_path / name, BASE)
        for i, off in enumerate(offsets):
            folder.append({"scene_id": "mgnav_01000", "episode_id": str(i), "success": 1, "spl": 1.0, "soft_spl": 1.0,
                           "steps": 2, "collisions": 0, "distance_to_goal": 0.5, "trajectory": [[0, 0], [1, 0], [2, 0]],
                           "estimated_trajectory": [] if off is None else [[0, off], [1, off]]})
        return discover([tmp_path / name])[0]

    a, b = run("a", [0.1, 0.2, None]), run("b", [0.5, 0.2, 0.3])
    assert summarize(a.records)["pose_error_m"] == pytest.approx(0.15)  # over the episodes with a belief
    row = compare(a, b).rows[-1]
    assert row.label == "pose error (cm, 2 episodes)" and row.mean == pytest.approx(20.0)
