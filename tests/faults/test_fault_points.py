"""Each named fault point killed (SIGKILL) in a subprocess: the folder holds the old state or the new one,
never neither, and the next run goes on from it."""

import pytest
from fault_kit import Lost, run_in_process, run_scenario, scenarios

from mgnav import faults


@pytest.mark.parametrize("scenario", scenarios(), ids=lambda s: s.name)
def test_a_kill_at_the_point_leaves_old_or_new(scenario, tmp_path):
    killed, state = run_scenario(scenario, tmp_path)
    assert killed, f"the step never reached {scenario.name}"
    assert state in ("old", "new")
    # and the step completes when run again without the fault
    run_in_process(tmp_path, scenario.step)
    assert scenario.check(tmp_path) == "new"


def test_the_hook_is_a_no_op_without_the_variable(monkeypatch):
    monkeypatch.delenv(faults.ENV, raising=False)
    faults.point("results.append")  # returns: nothing armed
    monkeypatch.setenv(faults.ENV, "other.point")
    assert not faults.armed("results.append")
    monkeypatch.setenv(faults.ENV, "atomic_write:checkpoint.pt@2")
    assert not faults.armed("atomic_write", "summary.json")
    assert not faults.armed("atomic_write", "checkpoint.pt")
    assert faults.armed("atomic_write", "checkpoint.pt")


def test_a_check_tells_a_lost_folder(tmp_path):
    scenario = next(s for s in scenarios(torch_points=False) if s.name.startswith("memory"))
    scenario.setup(tmp_path)
    (tmp_path / "mem" / "keyframes.npz").unlink()
    with pytest.raises(Lost):
        scenario.check(tmp_path)
