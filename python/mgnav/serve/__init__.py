"""`mgnav serve`: the MG-Nav agent as an HTTP service (FastAPI on uvicorn) with a live web view.

A robot opens a session with a goal image (`POST /sessions`), then sends RGB-D and odometry each step
(`POST /sessions/{id}/step`) and gets back a discrete action, the policy's waypoints in the robot frame, a stop
flag and the agent's belief. `mgnav.client.NavClient` speaks this API; docs/serve.md describes it.

Names are imported lazily, so `mgnav --help` works where the `serve` extra (fastapi, uvicorn) is absent."""

from __future__ import annotations

import importlib

_NAMES = {"AgentFactory": "agents", "ModelConfig": "agents", "create_app": "app", "ExpectedFrame": "camera",
          "expected_frame": "camera", "ServeConfig": "config", "BackgroundServer": "server"}

__all__ = sorted(_NAMES)


def __getattr__(name: str):
    if name not in _NAMES:
        raise AttributeError(f"module 'mgnav.serve' has no attribute {name!r}")
    return getattr(importlib.import_module(f"mgnav.serve.{_NAMES[name]}"), name)
