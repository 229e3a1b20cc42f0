"""`mgnav bench agent` refuses a baseline that is not a checkout's python/ folder, before timing anything."""

from __future__ import annotations

import argparse

import pytest

from mgnav.bench import agent
from mgnav.errors import ConfigError


def test_bench_agent_refuses_a_baseline_without_mgnav(tmp_path):
    parser = argparse.ArgumentParser()
    agent.add_arguments(parser)
    args = parser.parse_args(["--baseline", str(tmp_path)])
    with pytest.raises(ConfigError, match="not a checkout's python/ folder"):
        agent.run(args)
