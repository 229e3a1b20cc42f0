"""`mgnav serve`: the agent as an HTTP service for a robot, with a live web view."""

from __future__ import annotations

import argparse
import os
import sys

HELP = "serve the agent over HTTP for a robot (sessions, steps, live view at /)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--memory", action="append", required=True, metavar="DIR",
                   help="memory folder from `mgnav build --out DIR` (repeat for several; sessions name one)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default loopback only)")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--token", default=os.environ.get("MGNAV_SERVE_TOKEN"),
                   help="require 'Authorization: Bearer TOKEN' on every request (default $MGNAV_SERVE_TOKEN)")
    p.add_argument("--encoder", default="compact", help="encoder spec; must be the one the memory was built with")
    p.add_argument("--policy", default="shipped", help="policy checkpoint (default: the shipped one)")
    p.add_argument("--variant", default="full", help="agent variant (full, no-adapter, keyframe-only, ...)")
    p.add_argument("--segmenter", default="auto",
                   help="auto (ground truth for built-in memories, else none) | none | gt | gt-perfect | owlv2:DIR,sam:DIR")
    p.add_argument("--goal-check", default="auto", metavar="auto|none|shipped|PATH",
                   help="the learned goal-view check of arrivals and stops: auto (shipped for ImageNav sessions that "
                        "place the goal, else none; as mgnav eval), none, shipped, or a `mgnav train goal-check` run")
    p.add_argument("--embodiment", default="mgnav", metavar="NAME|FILE",
                   help="the robot's camera: a preset of mgnav.embodiment (mgnav, habitat-imagenav, ...) or a JSON "
                        "file; sets the frame sizes, fields of view, depth range and units expected, and the agent "
                        "fits frames to its models as mgnav eval --embodiment does (default mgnav)")
    p.add_argument("--max-sessions", type=int, default=8)
    p.add_argument("--idle-timeout", type=float, default=300.0, help="seconds before an idle session is dropped")
    p.add_argument("--max-body-bytes", type=int, default=8 << 20)
    p.add_argument("--max-steps", type=int, default=5000, help="steps per session at most")
    p.add_argument("--workers", type=int, default=2, help="threads running agent steps")
    p.add_argument("--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"])


def run(args: argparse.Namespace) -> int:
    from mgnav.serve.agents import ModelConfig
    from mgnav.serve.app import create_app
    from mgnav.serve.config import ServeConfig
    from mgnav.serve.server import serve_forever

    config = ServeConfig(memories=tuple(args.memory), host=args.host, port=args.port, token=args.token,
                         max_sessions=args.max_sessions, idle_timeout=args.idle_timeout,
                         max_body_bytes=args.max_body_bytes, max_steps=args.max_steps, workers=args.workers,
                         models=ModelConfig(encoder=args.encoder, policy=args.policy, variant=args.variant,
                                            segmenter=args.segmenter, goal_check=args.goal_check),
                         embodiment=args.embodiment)
    if not config.loopback and config.token is None:
        print(f"mgnav serve: warning: binding {config.host} without --token: anyone who reaches it can drive "
              "the agent", file=sys.stderr)
    app = create_app(config)
    print(f"mgnav serve: http://{config.host}:{config.port}/ (live view), /openapi.json (API)", flush=True)
    serve_forever(app, config.host, config.port, args.log_level)
    return 0
