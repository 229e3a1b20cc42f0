"""The agent drives the same trajectories it always did: a fixed set of short episodes on a small built-in scene,
each run with the agent's settings as the eval CLI builds them (both tasks; the default last leg `auto` and
others; policy-only; obstacles), must give exactly the recorded action sequence and believed map poses.

The policy is a scripted stand-in that reacts to what it sees (depth ahead, the goal image), and the goal-depth
model is the goal camera's rendered depth, so the episodes exercise the agent's whole loop (panorama
localization, tracking, re-planning, progress, detours, every way of ending the last leg) without trained weights
and without floating-point noise from a network.

Each case runs in a world rendered by pybullet's TinyRenderer (the original recording, tests/data/
agent_trajectories.json) and by the Rust rasterizer (tests/data/agent_trajectories_rust.json), so a change of
either renderer that moves an action shows here.

A deliberate change of the agent's behaviour re-records the fixtures: `python tests/test_agent_trajectories.py
--renderer pybullet` and `... --renderer rust` (say why in the commit).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from mgnav.agent import STOP, AgentConfig, MGNavAgent
from mgnav.frames import yaw_from_quaternion
from mgnav.memory import build_memory
from mgnav.perception import ObjectEmbedder, load_encoder, make_segmenter
from mgnav.policy import PolicyStep
from mgnav.sim import NavEnv, World, generate_episodes, generate_scene, record_tour
from mgnav.smg import SmgConfig

FIXTURES = {"pybullet": Path(__file__).parent / "data" / "agent_trajectories.json",
            "rust": Path(__file__).parent / "data" / "agent_trajectories_rust.json"}
SCENE_SEED = 1000
RESOLUTION = 64
MAX_STEPS = 70

# (name, task, episode index, variant, last leg as the eval CLI names it, obstacles)
CASES = (
    ("imagenav-auto", "imagenav", 0, "full", "auto", 0),
    ("instance-auto", "instance-imagenav", 0, "full", "auto", 0),
    ("imagenav-depth-obstacles", "imagenav", 1, "full", "depth", 2),
    ("instance-local", "instance-imagenav", 1, "full", "local", 0),
    ("imagenav-none-keyframe", "imagenav", 2, "keyframe-only", "none", 0),
    ("instance-policy-only", "instance-imagenav", 2, "policy-only", "none", 0),
)
AUTO = {"imagenav": "view", "instance-imagenav": "object"}  # eval.config.AUTO_GOAL_PLACEMENT


def flat_settings(variant: str, last_leg: str) -> dict:
    """The agent's settings by their flat names, as the eval CLI derives them from --goal-placement."""
    return {"variant": variant, "map_goal_placement": last_leg in ("depth", "view"),
            "goal_object": last_leg == "object", "goal_view": last_leg == "view"}


class ScriptedPolicy:
    """Point-goal: straight at the goal, sidestepping left when the depth ahead is short. Image-goal: walks ahead
    while the way is clear, turns where it is not, and stops when the view looks like the goal image."""

    def reset(self):
        self.imagegoal_calls = 0

    @staticmethod
    def _blocked(depth) -> bool:
        d = np.asarray(depth, dtype=np.float64)[..., 0] if np.ndim(depth) == 3 else np.asarray(depth, np.float64)
        h, w = d.shape
        return float(np.median(d[h // 3: 2 * h // 3, w // 3: 2 * w // 3])) < 0.6

    @staticmethod
    def _line(goal) -> PolicyStep:
        w = np.linspace(0, 1, 8)[1:, None] * np.asarray(goal, np.float64)[None]
        return PolicyStep(w, w[None], np.zeros(1), False)

    def pointgoal(self, rgb, depth, goal_fl):
        goal = np.asarray(goal_fl, np.float64)
        if self._blocked(depth):
            goal = np.array([0.2, 1.0])
        return self._line(goal)

    def imagegoal(self, rgb, depth, goal_rgb):
        self.imagegoal_calls += 1
        a = rgb[::8, ::8].astype(np.float64).mean(axis=2)
        b = goal_rgb[::8, ::8].astype(np.float64).mean(axis=2)
        if float(np.abs(a - b).mean()) < 25.0 or self.imagegoal_calls >= 25:
            w = np.zeros((7, 2))
            return PolicyStep(w, w[None], np.zeros(1), True)
        return self._line([0.2, 1.0] if self._blocked(depth) else [1.0, 0.0])


class GoalCameraDepth:
    """Stands in for the goal-depth network: the rendered depth of the episode's goal camera."""

    def __init__(self, world, episode):
        goal = episode.image_goal
        self.depth = world.renderer.render(np.asarray(goal.position), yaw_from_quaternion(goal.rotation))["depth"]

    def predict(self, rgb):
        return self.depth[..., 0]


def build_scene(root: Path, renderer: str):
    world = World(generate_scene(SCENE_SEED), resolution=RESOLUTION, renderer=renderer)
    tour = record_tour(world, root / "tour", progress=False)
    encoder = load_encoder("classical")
    segmenter = make_segmenter("gt-perfect", categories=world.instance_categories)
    memory = build_memory(tour, encoder, segmenter, SmgConfig(spacing=1.0, radius=0.5), cache_dir=root / "cache")
    episodes = {task: generate_episodes(task, [world], 3, seed=0, progress=False)
                for task in ("imagenav", "instance-imagenav")}
    return world, memory, encoder, segmenter, episodes, renderer


def run_case(scene, case) -> dict:
    name, task, index, variant, last_leg, obstacles = case
    world, memory, encoder, segmenter, episodes, renderer = scene
    leg = AUTO[task] if last_leg == "auto" and variant != "policy-only" else ("none" if last_leg == "auto" else last_leg)
    episode = episodes[task][index]
    depth = GoalCameraDepth(world, episode) if leg in ("depth", "local", "view") else None
    agent = MGNavAgent(None if variant == "policy-only" else memory, encoder, ScriptedPolicy(), segmenter=segmenter,
                       object_embedder=ObjectEmbedder(encoder), config=AgentConfig.from_flat(**flat_settings(variant, leg)),
                       depth_model=depth)
    env = NavEnv(task=task, scene_seeds=(SCENE_SEED,), resolution=RESOLUTION, max_steps=MAX_STEPS, obstacles=obstacles,
                 renderer=renderer)
    obs, _ = env.reset(seed=index, options={"episode": episode, "world": world})
    agent.reset(obs[env.goal_key], goal_instances=obs["goal_instance"])
    actions, poses = [], []
    done = False
    while not done:
        action = agent.act(obs)
        actions.append(int(action))
        pose = agent.state.map_pose
        poses.append(None if pose is None else [round(float(v), 3) for v in pose])
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    world.clear_obstacles()
    s = agent.state
    summary = {"goal_node": s.goal_node, "goal_placed": s.goal_placed, "goal_object": s.goal_object,
               "relocalizations": s.relocalizations, "replans": s.replans, "blocked": [list(e) for e in s.blocked],
               "detours": len(s.detours), "approaches": len(s.approaches), "local_goals": len(s.local_goals),
               "view_alignments": len(s.view_alignments), "mode": s.mode}
    return {"actions": actions, "poses": poses, "stopped": actions[-1] == STOP, "state": summary}


@pytest.fixture(scope="module", params=sorted(FIXTURES))
def scene(tmp_path_factory, request):
    built = build_scene(tmp_path_factory.mktemp(f"trajectories-{request.param}"), request.param)
    yield built
    built[0].close()


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_trajectory_is_unchanged(scene, case):
    recorded = json.loads(FIXTURES[scene[-1]].read_text())[case[0]]
    got = run_case(scene, case)
    assert got["actions"] == recorded["actions"], f"{case[0]}: the action sequence changed"
    assert got["state"] == recorded["state"], f"{case[0]}: what the agent believes changed"
    for step, (a, b) in enumerate(zip(got["poses"], recorded["poses"])):
        assert (a is None) == (b is None), f"{case[0]} step {step}: believed pose {a}, recorded {b}"
        if a is not None:
            np.testing.assert_allclose(a, b, atol=2e-3, err_msg=f"{case[0]} step {step}: believed pose")


@pytest.mark.parametrize("renderer", sorted(FIXTURES))
def test_the_cases_cover_what_they_claim(renderer):
    recorded = json.loads(FIXTURES[renderer].read_text())
    assert set(recorded) == {c[0] for c in CASES}
    assert any(r["stopped"] for r in recorded.values()) and not all(r["stopped"] for r in recorded.values())


if __name__ == "__main__":
    import tempfile

    which = sys.argv[sys.argv.index("--renderer") + 1] if "--renderer" in sys.argv else "pybullet"
    with tempfile.TemporaryDirectory() as tmp:
        built = build_scene(Path(tmp), which)
        out = {}
        for case in CASES:
            out[case[0]] = run_case(built, case)
            print(case[0], len(out[case[0]]["actions"]), "steps", out[case[0]]["stopped"], out[case[0]]["state"])
        built[0].close()
    if "--dry" not in sys.argv:
        FIXTURES[which].parent.mkdir(exist_ok=True)
        FIXTURES[which].write_text(json.dumps(out, indent=None, separators=(",", ":")) + "\n")
