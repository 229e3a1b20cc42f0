"""Evaluation with another body: starts it does not fit on are moved a little or the episode is recorded as
skipped (the run goes on), metrics are its own body's, the agent turns and spins by its turn angle, and the
embodiment's step limit applies unless --max-steps is given."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mgnav.agent import AgentConfig, LoopConfig, MGNavAgent
from mgnav.agent.config import PoseConfig
from mgnav.agent.frames import FramePrep
from mgnav.agent.pose import PoseTracker
from mgnav.agent.progress import Progress
from mgnav.agent.state import Episode as AgentEpisode
from mgnav.embodiment import DEFAULT, Embodiment
from mgnav.eval.config import EvalConfig
from mgnav.eval.episode import START_SNAP_M, fit_start, nearest_start, run_episode
from mgnav.eval.results import summarize
from mgnav.policy.tracking import MOVE_FORWARD, TURN_LEFT, waypoints_to_action
from mgnav.sim import NavEnv, World

IMAGENAV = Embodiment.preset("habitat-imagenav")


def _off_point(world: World) -> np.ndarray:
    """A floor point just off the navigable space (a blocked cell beside a navigable one)."""
    nav = world.navigable
    blocked_next_to_free = ~nav[1:-1, 1:-1] & (nav[:-2, 1:-1] | nav[2:, 1:-1])
    r, c = np.argwhere(blocked_next_to_free)[0] + 1
    x, z = np.asarray(world.grid.to_world(np.array([[r, c]], dtype=np.int64)), dtype=np.float64)[0]
    p = np.array([x, 0.0, z])
    assert not world.is_navigable(p)
    return p


def test_a_start_off_the_bodys_space_moves_to_the_nearest_point_same_yaw(scene_world, scene_episodes):
    episode = scene_episodes[0]
    assert fit_start(scene_world, episode) == (episode, 0.0)  # a fitting start is left alone
    off = _off_point(scene_world)
    moved_episode = dataclasses.replace(episode, start_position=off.tolist())
    fitted, moved = fit_start(scene_world, moved_episode)
    q = np.asarray(fitted.start_position)
    assert 0 < moved <= START_SNAP_M and math.isclose(moved, math.hypot(*(q - off)[[0, 2]]), abs_tol=1e-9)
    assert scene_world.is_navigable(q) and not scene_world.collides(q)
    assert fitted.start_rotation == episode.start_rotation and q[1] == off[1]
    assert fit_start(scene_world, moved_episode)[0].start_position == fitted.start_position  # deterministic
    far = np.array([1e3, 0.0, 1e3])
    assert nearest_start(scene_world, far) is None
    reason = fit_start(scene_world, dataclasses.replace(episode, start_position=far.tolist()))
    assert isinstance(reason, str) and "off the navigable space" in reason and "'mgnav'" in reason


def test_an_episode_the_body_cannot_start_is_a_skipped_failure(prepared_scene, scene_episodes):
    bad = dataclasses.replace(scene_episodes[0], start_position=[1e3, 0.0, 1e3])
    scene = dataclasses.replace(prepared_scene, episodes=[bad], _robot_worlds={})
    config = EvalConfig(task="imagenav", episodes=1, scene_seeds=(1000,), encoder="classical")
    record = run_episode(config, scene, 0, models=None)  # no agent is made for it
    assert record["skipped"].startswith("start [1000.0, 0.0, 1000.0] is off the navigable space")
    assert (record["success"], record["spl"], record["steps"]) == (0.0, 0.0, 0)
    assert (record["scene_id"], record["episode_id"]) == (bad.scene_id, bad.episode_id)
    summary = summarize([record])  # tables and summaries read it as any failed episode
    assert (summary["sr"], summary["distance_to_goal"]) == (0.0, pytest.approx(bad.geodesic_distance))


def test_spl_is_measured_on_the_evaluated_bodys_space(scene_world, scene_episodes):
    wide = DEFAULT.replace(name="wide-body", radius=0.3)
    episode = scene_episodes[0]
    with World(scene_world.scene, embodiment=wide) as world:
        fitted, _ = fit_start(world, episode)
        env = NavEnv(task="imagenav", scene_seeds=(1000,), embodiment=wide)
        _, info = env.reset(seed=0, options={"episode": fitted, "world": world})
        goals = fitted.success_points()
        assert info["start_distance"] == pytest.approx(world.distance_to_goals(fitted.start_position, goals))
        assert env.tracker.d0 != pytest.approx(scene_world.distance_to_goals(episode.start_position, goals), abs=1e-6)
        env.close()


class _Card:
    obs_size = (32, 32)


class _Policy:
    config = _Card()

    def reset(self):
        pass


def _agent(e: Embodiment, decision_turn: float = 0.0) -> MGNavAgent:
    config = AgentConfig(loop=LoopConfig(variant="policy-only", decision_turn=decision_turn))
    return MGNavAgent(None, None, _Policy(), config=config, embodiment=e)


def test_actions_follow_the_embodiments_turn_angle_and_step():
    waypoints = np.array([[0.5 * math.cos(math.radians(10)), 0.5 * math.sin(math.radians(10))]])  # 10 deg left
    # deciding in its own 10-degree turns (by default it decides in the built-in robot's 30, as `coarse`)
    fine, coarse = _agent(IMAGENAV, decision_turn=IMAGENAV.turn_angle), _agent(DEFAULT)
    assert waypoints_to_action(waypoints, fine.tracking) == TURN_LEFT  # a 10-degree turn gets closer
    assert waypoints_to_action(waypoints, coarse.tracking) == MOVE_FORWARD  # a 30-degree one would overshoot
    assert waypoints_to_action(waypoints, _agent(IMAGENAV).tracking) == MOVE_FORWARD
    assert coarse.tracking.turn_threshold_deg == 15.0 and coarse.tracking.lookahead_m == DEFAULT.forward_step
    long_step = _agent(DEFAULT.replace(name="long", forward_step=0.5))
    assert waypoints_to_action(np.array([[0.3, 0.0], [0.6, 0.2]]), long_step.tracking) == TURN_LEFT  # aims 0.5 m on
    # finer decided turns: a full turn takes more decisions, so stalls wait for turning round
    assert Progress(fine.config.progress, AgentEpisode(), fine).turn_slack == 18 - 6
    assert Progress(coarse.config.progress, AgentEpisode(), coarse).turn_slack == 0
    whole = _agent(IMAGENAV)  # three 10-degree turns a decision: turning round takes the built-in robot's six
    assert Progress(whole.config.progress, AgentEpisode(), whole).turn_slack == 0


class _Localizer:
    def __init__(self):
        self.views = None

    def global_pose(self, views):
        self.views = views
        return None


@pytest.mark.parametrize("e, spin, matched", [(DEFAULT, 12, 12), (IMAGENAV, 34, 12),
                                              (DEFAULT.replace(name="t45", turn_angle=45.0), 9, 9)])
def test_the_start_spin_turns_all_the_way_round_at_any_turn_angle(e, spin, matched):
    loc = _Localizer()
    tracker = PoseTracker(PoseConfig(), AgentEpisode(), None, loc, embodiment=e)
    tracker.start_spin()
    steps = 0
    while tracker.spinning(None, np.zeros((4, 4, 1)), (0.0, 0.0, math.radians(e.turn_angle) * steps)):
        steps += 1
    assert steps + 1 == spin and len(loc.views) == matched
    yaws = [o[2] for _, o in loc.views]
    assert math.degrees(yaws[-1] - yaws[0]) >= 360 - 2 * DEFAULT.turn_angle  # the matched views still go round
    # a finer robot ends facing where the built-in robot's spin ends (its 11 turns), its matched views the same
    assert e.turn_angle != IMAGENAV.turn_angle or [round(math.degrees(y)) for y in yaws] == list(range(0, 331, 30))
    assert FramePrep(e, None).units_frames * e.turn_angle >= 360  # the depth-units check spans a full turn


def test_the_embodiments_step_limit_applies_unless_max_steps_is_given():
    assert EvalConfig().max_steps == DEFAULT.max_steps
    hm3d = EvalConfig(embodiment="habitat-hm3d-iin")
    assert hm3d.max_steps == 1000 and EvalConfig.from_json(hm3d.to_json()).max_steps == 1000
    assert EvalConfig(embodiment="habitat-hm3d-iin", max_steps=300).max_steps == 300
    from mgnav.cli import build_parser

    args = build_parser().parse_args(["eval", "--out", "x", "--embodiment", "habitat-imagenav"])
    assert args.max_steps is None


def test_the_evaluated_robot_records_the_tour_unless_told_otherwise():
    from mgnav.errors import ConfigError
    from mgnav.eval.worker import EpisodeWorker

    assert EvalConfig().tour_robot == "builtin" and "tour_robot" not in EvalConfig().to_json()  # one tour for mgnav
    hm3d = EvalConfig(embodiment="habitat-hm3d-iin")
    assert hm3d.tour_robot == "evaluated" and hm3d.tour_embodiment == hm3d.robot
    assert EvalConfig.from_json(hm3d.to_json()) == hm3d
    # results folders written before the option hold runs over the built-in robot's tour, and resume as such
    old = {k: v for k, v in hm3d.to_json().items() if k != "tour_robot"}
    assert EvalConfig.from_json(old).tour_embodiment == DEFAULT
    with pytest.raises(ConfigError, match="tour robot 'mine'"):
        EvalConfig(embodiment="habitat-hm3d-iin", tour_robot="mine")
    # the tour is taken as the agent hands frames to its models: cropped to their view, at their input size
    view = EpisodeWorker(hm3d, "/nonexistent").tour_camera()
    robot = hm3d.robot
    assert (view.rgb_width, view.rgb_height, view.depth_width, view.depth_height) == (128,) * 4
    assert view.rgb_hfov == robot.rgb_hfov and view.depth_hfov == robot.depth_hfov  # narrower than the models'
    assert view.sensor_height == robot.sensor_height and view.radius == robot.radius
    assert EpisodeWorker(EvalConfig(), "/nonexistent").tour_camera() is None
