"""Every example runs, on its tiny settings, as a new user would start it (with the session's cache of tours
and graphs, conftest.py, as its MGNAV_CACHE)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).parent.parent / "examples").glob("*.py"))


@pytest.mark.slow
@pytest.mark.parametrize("script", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs(script, scene_cache):
    env = {**os.environ, "MGNAV_CACHE": str(scene_cache)}
    out = subprocess.run([sys.executable, str(script), "--tiny"], capture_output=True, text=True, timeout=600, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip(), "an example says what it did"
