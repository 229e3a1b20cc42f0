"""The pose tracker's drift corrections between global updates (`PoseConfig.track_every`): how often it scan
matches, and that it pulls a drifting belief back to the matched pose while refusing a correction too large to
be drift."""

from __future__ import annotations

import math

import pytest

from mgnav import frames
from mgnav.agent.config import AgentConfig, PoseConfig
from mgnav.agent.pose import PoseTracker
from mgnav.agent.state import Episode
from mgnav.errors import ConfigError
from mgnav.scan_match import odometry_origin


class _Matcher:
    """Scan matching that finds `truth` (a map pose) for every view, with a perfect score."""

    def __init__(self, truth):
        self.truth, self.calls = truth, 0

    def track(self, depth, belief):
        self.calls += 1
        return self.truth, 1.0


def _tracker(config: PoseConfig, truth) -> tuple[PoseTracker, _Matcher]:
    matcher = _Matcher(truth)
    episode = Episode()
    episode.state.map_from_odom = (0.0, 0.0, 0.0)
    tracker = PoseTracker(config, episode, None, matcher)
    tracker.measured = True
    return tracker, matcher


def test_no_corrections_between_global_updates_by_default():
    tracker, matcher = _tracker(PoseConfig(), (0.1, 0.0, 0.0))
    for _ in range(20):
        tracker.between(None, (0.0, 0.0, 0.0))
    assert matcher.calls == 0 and tracker.episode.state.map_from_odom == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("every, calls", [(1, 12), (3, 4), (5, 2)])
def test_corrections_come_every_track_every_steps(every, calls):
    tracker, matcher = _tracker(PoseConfig(track_every=every), (0.0, 0.0, 0.0))
    for _ in range(12):
        tracker.between(None, (0.0, 0.0, 0.0))
    assert matcher.calls == calls


def test_a_drifted_belief_is_pulled_back_and_a_jump_is_refused():
    odom = (2.0, 1.0, 0.0)
    x, z, yaw = frames.compose((0.0, 0.0, 0.0), odom)
    truth = (x + 0.1, z, yaw + math.radians(3.0))  # 0.1 m and 3 degrees from where odometry puts the robot
    tracker, _ = _tracker(PoseConfig(track_every=1), truth)
    errors = []
    for _ in range(6):
        tracker.between(None, odom)
        belief = frames.compose(tracker.episode.state.map_from_odom, odom)
        errors.append(math.dist(belief[:2], truth[:2]))
    assert 0.03 < errors[0] < 0.07  # about half way (pose_blend 0.5)
    assert errors[-1] < 0.005 and all(b < a for a, b in zip(errors, errors[1:]))

    far, _ = _tracker(PoseConfig(track_every=1, detect_drift=False), (x + 0.6, z, yaw))  # more than max_correction
    far.between(None, odom)
    assert far.episode.state.map_from_odom == (0.0, 0.0, 0.0)


def test_track_every_is_a_flat_setting_and_checked():
    assert AgentConfig.from_flat(track_every=2).pose.track_every == 2
    with pytest.raises(ConfigError, match="track_every -1"):
        PoseConfig(track_every=-1)


def test_the_gates_widen_with_the_drift_since_the_last_correction():
    odom = (2.0, 1.0, 0.0)
    x, z, yaw = frames.compose((0.0, 0.0, 0.0), odom)
    # 0.5 m and 15 degrees off: too far for exact odometry's gates (0.3 m, 10 degrees) at any time
    truth = (x + 0.5, z, yaw + math.radians(15.0))
    exact, _ = _tracker(PoseConfig(track_every=1, detect_drift=False), truth)
    drifting, _ = _tracker(PoseConfig(track_every=1, drift_m=0.05, drift_deg=2.0, detect_drift=False), truth)
    moved = []
    for step in range(4):
        for tracker in (exact, drifting):
            tracker.between(None, odom)
        moved.append(drifting.episode.state.map_from_odom != (0.0, 0.0, 0.0))
    assert exact.episode.state.map_from_odom == (0.0, 0.0, 0.0)
    # one step since the last correction allows 0.3 + 0.15 m: refused; two, 0.3 + 0.15 * sqrt(2) m and 18.5 degrees
    assert moved == [False, True, True, True]


def test_a_tracker_that_matches_nothing_for_respin_after_steps_spins_again():
    class Lost(_Matcher):
        def track(self, depth, belief):
            self.calls += 1
            return None  # no view matches

    tracker = PoseTracker(PoseConfig(track_every=1, respin_after=5), Episode(), None, Lost(None))
    tracker.episode.state.map_from_odom, tracker.measured = (0.0, 0.0, 0.0), True
    for step in range(4):
        tracker.between(None, (0.0, 0.0, 0.0))
    assert tracker.spin is None
    tracker.between(None, (0.0, 0.0, 0.0))
    assert tracker.spin == []  # the next steps turn in place and match a new panorama
    never = PoseTracker(PoseConfig(track_every=1), Episode(), None, Lost(None))
    never.episode.state.map_from_odom, never.measured = (0.0, 0.0, 0.0), True
    for step in range(50):
        never.between(None, (0.0, 0.0, 0.0))
    assert never.spin is None


def test_a_confident_match_far_from_exact_odometry_switches_drift_tracking_on():
    odom = (2.0, 1.0, 0.0)
    x, z, yaw = frames.compose((0.0, 0.0, 0.0), odom)
    near, _ = _tracker(PoseConfig(), (x + 0.05, z, yaw))  # 5 cm: what exact odometry's matches show
    near.update(None, 0, odom, None)
    assert near.config == PoseConfig()
    far, _ = _tracker(PoseConfig(), (x + 0.4, z, yaw))
    far.update(None, 0, odom, None)
    assert (far.config.track_every, far.config.drift_m, far.config.drift_deg, far.config.respin_after) == (1, 0.08, 4.5, 30)
    own, _ = _tracker(PoseConfig(respin_after=50), (x, z, yaw + math.radians(8)))  # a user's value stays
    own.update(None, 0, odom, None)
    assert own.config.respin_after == 50 and own.config.track_every == 1
    off, _ = _tracker(PoseConfig(detect_drift=False), (x + 0.4, z, yaw))
    off.update(None, 0, odom, None)
    assert off.config == PoseConfig(detect_drift=False)


@pytest.fixture(scope="module")
def room():
    import numpy as np

    from mgnav.scan_match import ScanLocalizer, build_scan_map
    from mgnav.sim import World, generate_scene

    world = World(generate_scene(1002), resolution=96)
    rng = np.random.default_rng(3)
    poses = [(world.sample_navigable(rng), rng.uniform(-math.pi, math.pi)) for _ in range(60)]
    scan_map = build_scan_map([world.render(p, y)["depth"] for p, y in poses], [(p[0], p[2], y) for p, y in poses])
    yield world, ScanLocalizer(scan_map, np.array([[p[0], p[2]] for p, _ in poses]))
    world.close()


@pytest.mark.parametrize("drifting", [False, True])
def test_a_spin_far_from_the_odometrys_origin_finds_the_pose(room, drifting):
    # A respin: the odometry's origin (the episode start) lies metres away, and the belief is 1.5 m off.
    import numpy as np

    world, localizer = room
    rng = np.random.default_rng(4)
    config = PoseConfig(track_every=1, drift_m=0.08, drift_deg=4.5) if drifting else PoseConfig()
    found = 0
    for _ in range(3):
        pos, yaw = world.sample_navigable(rng), rng.uniform(-math.pi, math.pi)
        odom0 = (4.0, -3.0, 1.0)  # the odometry pose where the spin starts
        truth_origin = odometry_origin((pos[0], pos[2], yaw), odom0)
        episode = Episode()
        episode.state.map_from_odom = (truth_origin[0] + 1.5, truth_origin[1], truth_origin[2])
        tracker = PoseTracker(config, episode, None, localizer)
        tracker.measured, tracker.spin = True, []
        for k in range(12):
            odom = (odom0[0], odom0[1], frames.wrap_angle(odom0[2] + k * math.pi / 6))
            spinning = tracker.spinning(None, world.render(pos, yaw + k * math.pi / 6)["depth"], odom)
        assert not spinning
        here = frames.compose(episode.state.map_from_odom, odom)
        found += math.dist(here[:2], (pos[0], pos[2])) < 0.15
    assert found >= 2
