"""One embodiment from the environment to the agent: the world renders and moves with it, the agent resizes its
frames to the models' input and reads depth in metres, refuses depth in the wrong units, and takes its goal from
habitat-lab's goal sensors after a reset() without one. `mgnav eval --embodiment` keeps runs apart."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgnav.agent import AgentConfig, LoopConfig, MGNavAgent
from mgnav.agent.frames import UNITS_FRAMES, FramePrep
from mgnav.embodiment import DEFAULT, Embodiment
from mgnav.errors import ConfigError, InvalidInputError
from mgnav.eval.config import EvalConfig
from mgnav.policy import PolicyStep
from mgnav.policy.critic import depth_to_points
from mgnav.scan_match import ScanConfig, ScanLocalizer
from mgnav.sim import NavEnv, World, generate_scene

HM3D = Embodiment.preset("habitat-hm3d-iin")


class _Card:
    obs_size = (64, 64)


class RecordingPolicy:
    """Drives forward and keeps what it was given; its card says it takes 64 x 64 frames."""

    config = _Card()

    def __init__(self):
        self.seen = []
        self.embodiment = None

    def set_embodiment(self, e):
        self.embodiment = e

    def reset(self):
        pass

    def imagegoal(self, rgb, depth, goal_rgb):
        self.seen.append((rgb, depth, goal_rgb))
        w = np.linspace(0, 1, 8)[1:, None] * np.array([[1.0, 0.0]])
        return PolicyStep(w, w[None], np.zeros(1), False)

    pointgoal = None


def _obs(e: Embodiment, depth_m: float | np.ndarray = 3.0, goal_key: str | None = "instance_imagegoal") -> dict:
    rng = np.random.default_rng(0)
    d = np.broadcast_to(np.asarray(depth_m, np.float32), (e.depth_height, e.depth_width)).copy()
    if e.normalized_depth:
        d = (d - e.min_depth) / (e.max_depth - e.min_depth)
    obs = {"rgb": rng.integers(0, 255, (e.rgb_height, e.rgb_width, 3), dtype=np.uint8), "depth": d[..., None],
           "gps": np.zeros(2, np.float32), "compass": np.zeros(1, np.float32)}
    if goal_key:
        obs[goal_key] = rng.integers(0, 255, (e.rgb_height, e.rgb_width, 3), dtype=np.uint8)
    return obs


def _agent(e: Embodiment | str | None = None) -> tuple[MGNavAgent, RecordingPolicy]:
    policy = RecordingPolicy()
    agent = MGNavAgent(None, None, policy, config=AgentConfig(loop=LoopConfig(variant="policy-only")), embodiment=e)
    return agent, policy


def test_habitat_style_reset_reads_the_goal_from_the_first_observation():
    agent, policy = _agent("habitat-hm3d-iin")
    assert agent.embodiment == HM3D and policy.embodiment == agent.view  # the frames it is given: model-sized
    agent.reset()
    obs = _obs(HM3D)
    agent.act(obs)
    rgb, depth, goal = policy.seen[-1]
    # every frame reaches the model at its card's input size; depth in metres (nearest: readings stay real)
    assert rgb.shape == (64, 64, 3) and goal.shape == (64, 64, 3) and depth.shape == (64, 64, 1)
    np.testing.assert_allclose(depth, 3.0, atol=1e-5)
    np.testing.assert_array_equal(agent.episode.goal_rgb, goal)
    agent.act(_obs(HM3D, goal_key=None))  # later observations need no goal
    # the goal sensor of ImageNav works too, and reset(goal_image) is unchanged
    agent.reset()
    agent.act(_obs(HM3D, goal_key="imagegoal"))
    agent.reset(_obs(HM3D)["rgb"])
    agent.act(_obs(HM3D, goal_key=None))


def test_act_without_any_goal_names_the_goal_sensors():
    agent, _ = _agent()
    agent.reset()
    with pytest.raises(InvalidInputError, match="instance_imagegoal or imagegoal"):
        agent.act(_obs(DEFAULT, goal_key=None))


def test_normalised_depth_with_a_metric_embodiment_is_refused_naming_the_fix():
    agent, _ = _agent()  # the built-in robot: metric depth
    agent.reset()
    obs = _obs(DEFAULT, depth_m=np.linspace(0.1, 0.9, DEFAULT.depth_width))  # looks like [0, 1]
    with pytest.raises(InvalidInputError, match="normalized_depth=true"):
        for _ in range(UNITS_FRAMES):
            agent.act(obs)
    # a metric robot facing a wall for a few views, then seeing the room, is fine
    agent.reset(obs["rgb"])
    for n in range(UNITS_FRAMES + 2):
        agent.act(obs if n < 4 else _obs(DEFAULT, depth_m=np.linspace(0.1, 4.0, DEFAULT.depth_width)))
    # and readings above 1 from a robot that says its depth is normalised are refused at once
    prep = FramePrep(HM3D, (64, 64))
    bad = _obs(HM3D)
    bad["depth"] = np.full((HM3D.depth_height, HM3D.depth_width, 1), 3.0, np.float32)
    with pytest.raises(InvalidInputError, match="normalised to \\[0, 1\\]"):
        prep.observation(bad)


def test_geometry_reads_the_embodiments_camera():
    tall = DEFAULT.replace(name="tall", sensor_height=1.31, depth_hfov=80.0)  # narrower than the models': not cropped
    scan = ScanConfig().for_embodiment(tall)
    assert (scan.hfov_deg, scan.camera_height) == (80.0, 1.31)
    loc = ScanLocalizer(np.random.default_rng(0).uniform(-2, 2, (200, 2)), np.zeros((1, 2)))
    assert loc.for_embodiment(DEFAULT) is loc and loc.for_embodiment(tall).config == scan
    agent, _ = _agent(tall)
    assert agent.scan_config == scan
    # a wall 2 m ahead: the same pixel row is another height above the floor for a taller camera
    depth = np.full((16, 16, 1), 2.0, np.float32)
    low = depth_to_points(depth, stride=1)
    high = depth_to_points(depth, hfov_deg=120.0, camera_height=1.31, max_height=3.0, stride=1)
    assert high[:, 1].max() > low[:, 1].max() + 0.3


def test_nav_env_renders_and_moves_with_the_embodiment():
    e = Embodiment.preset("habitat-imagenav").replace(rgb_width=48, rgb_height=32, depth_width=48, depth_height=32,
                                                      depth_hfov=120.0, rgb_hfov=120.0)
    env = NavEnv(task="imagenav", scene_seeds=(1000,), embodiment=e)
    try:
        obs, _ = env.reset(seed=0)
        assert obs["rgb"].shape == (32, 48, 3) and obs["depth"].shape == (32, 48, 1)
        assert 0.0 <= obs["depth"].min() and obs["depth"].max() <= 1.0  # habitat-lab's normalised depth
        assert env.world.camera.hfov == 120.0 and env.world.agent.camera_height == e.sensor_height
        yaw = env.state.yaw
        env.step(2)  # turn left: the embodiment's 10 degrees
        assert math.isclose(math.degrees(env.state.yaw - yaw), e.turn_angle, abs_tol=1e-6)
    finally:
        env.close()
    with World(generate_scene(1000)) as world:  # the default is the built-in robot
        assert (world.camera.width, world.camera.hfov, world.agent.radius) == (DEFAULT.depth_width, DEFAULT.depth_hfov,
                                                                               DEFAULT.radius)


def test_eval_config_keeps_embodiments_apart(tmp_path):
    base = EvalConfig()
    assert "embodiment" not in base.to_json()  # folders of the built-in robot stay as they were
    hm3d = EvalConfig(embodiment="habitat-hm3d-iin")
    assert hm3d.to_json()["embodiment"] == "habitat-hm3d-iin" and hm3d.robot == HM3D
    path = tmp_path / "robot.json"
    DEFAULT.replace(name="mine", sensor_height=1.0).save(path)
    mine = EvalConfig(embodiment=str(path))
    assert mine.to_json()["embodiment"]["sensor_height"] == 1.0  # the file's numbers, not its name
    assert EvalConfig.from_json(mine.to_json()).robot == mine.robot
    with pytest.raises(ConfigError, match="resolution"):
        EvalConfig(embodiment="habitat-hm3d-iin", resolution=64)
    with pytest.raises(ConfigError, match="unknown embodiment"):
        EvalConfig(embodiment="no-such-robot")


def test_a_body_that_does_not_slide_turns_out_of_a_blocked_step():
    from mgnav.policy.tracking import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT

    near_left = np.full((HM3D.depth_height, HM3D.depth_width), 4.0, np.float32)
    near_left[:, : HM3D.depth_width // 2] = 0.6  # something close on the left: room on the right
    moved = [_obs(HM3D, near_left, goal_key=None) for _ in range(2)]
    for k, o in enumerate(moved):
        o["gps"] = np.array([0.25 * (k + 1), 0.0], np.float32)
    # the plan: forward, then turn left from then on; the first forward step goes nowhere (the same GPS after it)
    for e, expected in ((HM3D, [MOVE_FORWARD, TURN_RIGHT, MOVE_FORWARD, TURN_LEFT]),  # out: turn, one step
                        (HM3D.replace(sliding=True), [MOVE_FORWARD] + [TURN_LEFT] * 3)):  # slid: the plan
        agent, _ = _agent(e)
        agent.reset(_obs(HM3D)["rgb"])
        plan = iter([MOVE_FORWARD] + [TURN_LEFT] * 3)
        agent._local_step = lambda *a, plan=plan: next(plan)
        got = [agent.act(o) for o in [_obs(HM3D, near_left, goal_key=None)] * 2 + moved]
        assert got == expected, e.sliding


def test_a_body_blocked_again_keeps_turning_the_same_way():
    from mgnav.policy.tracking import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT

    near_left = np.full((HM3D.depth_height, HM3D.depth_width), 4.0, np.float32)
    near_left[:, : HM3D.depth_width // 2] = 0.6
    near_right = near_left[:, ::-1].copy()
    agent, _ = _agent(HM3D)
    agent.reset(_obs(HM3D)["rgb"])
    agent._local_step = lambda *a: MOVE_FORWARD
    # facing a corner: nothing moves, and the open side seems to flip; the turns do not
    views = [near_left, near_left, near_right, near_right, near_left]
    got = [agent.act(_obs(HM3D, d, goal_key=None)) for d in views]
    assert got == [MOVE_FORWARD, TURN_RIGHT, MOVE_FORWARD, TURN_RIGHT, MOVE_FORWARD]
    free = _obs(HM3D, near_right, goal_key=None)
    free["gps"] = np.array([0.25, 0.0], np.float32)
    assert agent.act(free) == MOVE_FORWARD and agent.episode.escape_turn is None  # it moved: the next run picks anew
    assert agent.act(free) == TURN_LEFT  # blocked again, now with room on the left



def test_a_robot_with_finer_turns_takes_a_decided_turn_whole():
    from mgnav.policy.tracking import MOVE_FORWARD, TURN_LEFT

    fine = DEFAULT.replace(name="turn-10", turn_angle=10.0)
    agent, _ = _agent(fine)
    assert agent.turn_repeat == 3 and agent.tracking.turn_threshold_deg == 15.0  # decided as the built-in robot
    agent.reset(_obs(fine)["rgb"])
    decisions = iter([TURN_LEFT, MOVE_FORWARD, TURN_LEFT])
    asked = []
    agent._local_step = lambda *a: asked.append(agent.episode.steps) or next(decisions)
    got = [agent.act(_obs(fine, goal_key=None)) for _ in range(7)]
    # each decided turn is three of the robot's, undecided in between; the windows count the decisions
    assert got == [TURN_LEFT] * 3 + [MOVE_FORWARD] + [TURN_LEFT] * 3
    assert asked == [1, 2, 3] and agent.episode.steps == 3
    # its own turn angle as the decision turns that off; a robot turning farther than a decision turns once
    for e, setting, repeat in ((fine, 10.0, 1), (DEFAULT, 0.0, 1), (DEFAULT.replace(turn_angle=45.0), 0.0, 1),
                               (DEFAULT.replace(turn_angle=20.0), 0.0, 1), (DEFAULT.replace(turn_angle=15.0), 0.0, 2)):
        cfg = AgentConfig(loop=LoopConfig(variant="policy-only", decision_turn=setting))
        assert MGNavAgent(None, None, RecordingPolicy(), config=cfg, embodiment=e).turn_repeat == repeat, (e, setting)
    with pytest.raises(ConfigError, match="decision_turn"):
        LoopConfig(decision_turn=-5.0)
