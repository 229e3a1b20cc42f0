"""The dual-scale loop on a real built-in scene, with the classical encoder and a scripted local policy, so the
assertions are about the loop (localization, planning, switching, blocking), not about trained weights."""

import math

import numpy as np
import pytest

from mgnav.agent import (
    LAST_LEGS,
    STOP,
    AgentConfig,
    LastLegConfig,
    LoopConfig,
    MGNavAgent,
    odometry_pose,
    register_last_leg,
)
from mgnav.errors import ConfigError, InvalidInputError
from mgnav.frames import compose, relative, yaw_from_quaternion
from mgnav.memory import SceneMemory, build_memory
from mgnav.perception import ObjectEmbedder, load_encoder, make_segmenter
from mgnav.policy import PolicyStep
from mgnav.sim import NavEnv, World, generate_episodes, generate_scene, record_tour
from mgnav.smg import SmgConfig


class StraightPolicy:
    """Point-goal: a straight line to the goal. Image-goal: stop. `stuck` makes it never go anywhere."""

    def __init__(self, stuck=False):
        self.stuck = stuck
        self.calls = {"pointgoal": 0, "imagegoal": 0}

    def reset(self):
        pass

    def pointgoal(self, rgb, depth, goal_fl):
        self.calls["pointgoal"] += 1
        goal = np.zeros(2) if self.stuck else np.asarray(goal_fl, float)
        w = np.linspace(0, 1, 8)[1:, None] * goal[None]
        return PolicyStep(w, w[None], np.zeros(1), False)

    def imagegoal(self, rgb, depth, goal_rgb):
        self.calls["imagegoal"] += 1
        w = np.zeros((7, 2))
        return PolicyStep(w, w[None], np.zeros(1), True)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("agent")
    world = World(generate_scene(1000), resolution=64)
    tour = record_tour(world, root / "tour", progress=False)
    encoder = load_encoder("classical")
    segmenter = make_segmenter("gt-perfect", categories=world.instance_categories)
    memory = build_memory(tour, encoder, segmenter, SmgConfig(spacing=1.0, radius=0.5), cache_dir=root / "cache")
    episodes = generate_episodes("imagenav", [world], 3, seed=0, progress=False)
    yield world, memory, encoder, segmenter, episodes, root
    world.close()


def _agent(scene, policy, **cfg):
    world, memory, encoder, segmenter, _, _ = scene
    return MGNavAgent(memory, encoder, policy, segmenter=segmenter, object_embedder=ObjectEmbedder(encoder),
                      config=AgentConfig.from_flat(**cfg))


def _drive(agent, env, obs, steps):
    """Steps the agent until it stops, the episode ends or `steps` run out: (last action, steps taken)."""
    for n in range(steps):
        action = agent.act(obs)
        if action == STOP:
            return action, n
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            return action, n + 1
    return action, steps


def _start_pose(episode):
    return (episode.start_position[0], episode.start_position[2], episode.start_yaw)


def test_reaches_goal_node_then_switches_to_image_goal_and_stops(scene):
    world, memory, *_, episodes, _ = scene
    env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=64)
    policy = StraightPolicy()
    agent = _agent(scene, policy)
    ep = max(episodes, key=lambda e: e.geodesic_distance)  # the longest: several hops before the last leg
    obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
    agent.reset(obs["imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
    assert agent.state.goal_node is not None
    modes, action = [], None
    for _ in range(300):
        action = agent.act(obs)
        modes.append(agent.state.mode)
        if action == STOP:
            break
        obs, _, term, trunc, info = env.step(action)
        if term or trunc:
            break
    assert action == STOP, "the scripted image-goal mode stops as soon as it is reached"
    assert modes[-1] == "image-goal"
    assert agent.state.relocalizations >= 1 and agent.state.replans >= 1
    # the agent ends in the region of the node it believed was the goal's
    goal_p = memory.graph.positions[agent.state.goal_node][[0, 2]]
    assert np.linalg.norm(env.state.position[[0, 2]] - goal_p) < 1.0
    assert set(agent.timings) >= {"encoder", "retrieval", "policy"}


def test_a_policy_called_every_other_step_tracks_its_last_plan_in_between(scene):
    """t_local = 2: half the policy calls, the same goal reached; in between, the last trajectory is followed
    as seen from where the robot stands (a turn made since is accounted for, not repeated forever)."""
    world, memory, *_, episodes, _ = scene
    ep = max(episodes, key=lambda e: e.geodesic_distance)
    reached = []
    for t_local in (1, 2):
        env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=64)
        policy = StraightPolicy()
        agent = _agent(scene, policy, t_local=t_local)
        obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
        agent.reset(obs["imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
        action, steps = _drive(agent, env, obs, 300)
        reached.append((action, steps, policy.calls["pointgoal"]))
        goal_p = memory.graph.positions[agent.state.goal_node][[0, 2]]
        assert action == STOP and np.linalg.norm(env.state.position[[0, 2]] - goal_p) < 1.0
    (_, steps_1, calls_1), (_, steps_2, calls_2) = reached
    assert calls_2 < 0.7 * calls_1 and steps_2 <= 1.3 * steps_1


def test_robot_frame_points_through_the_odometry_frame():
    from mgnav.frames import odometry_to_robot, robot_to_odometry

    w = np.array([[1.0, 0.0], [2.0, 0.5]])
    # planned at the start, then the robot turned 90 degrees left: what lay ahead is now on its right
    np.testing.assert_allclose(odometry_to_robot(robot_to_odometry(w, (0.0, 0.0, 0.0)), (0.0, 0.0, np.pi / 2)),
                               [[0.0, -1.0], [0.5, -2.0]], atol=1e-12)
    # planned, then one step forward: everything is a step nearer
    np.testing.assert_allclose(odometry_to_robot(robot_to_odometry(w, (0.3, 1.0, 0.4)), (0.3 + 0.25 * np.cos(0.4), 1.0 + 0.25 * np.sin(0.4), 0.4)),
                               w - [0.25, 0.0], atol=1e-12)


def test_a_stalled_edge_is_detoured_then_blocked_and_replanned(scene):
    world, memory, *_, episodes, _ = scene
    env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=64)
    agent = _agent(scene, StraightPolicy(stuck=True), stall_steps=5, detour_steps=3)
    for ep in episodes:
        obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
        agent.reset(obs["imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
        if agent.state.goal_node is None:
            continue
        for _ in range(40):
            obs, *_ = env.step(agent.act(obs))
        if agent.state.path or agent.state.blocked:
            break
    assert agent.state.blocked, "no progress toward the next node must block that edge"
    assert agent.state.replans >= 2
    assert agent.state.detours, "a stall first tries a detour on the local grid"
    assert agent.state.detours[0][2] == agent.state.blocked[0][1], "the edge blocked is the one the detour tried"
    for a, b in agent.state.blocked:
        memory.graph.unblock_edge(a, b)


def test_a_node_no_way_reaches_is_skipped_for_the_node_after_it(scene, monkeypatch):
    world, memory, *_, episodes, _ = scene
    env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=64)
    agent = _agent(scene, StraightPolicy(stuck=True), detour_steps=3)
    for ep in episodes:
        obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
        agent.reset(obs["imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
        obs, *_ = env.step(agent.act(obs))
        if len(agent.state.path) >= 2:
            break
    covered, after = agent.state.path[:2]

    def plan_detour(nxt):  # an obstacle stands on `covered`: no way reaches it, one passes it
        if nxt == covered:
            return None
        progress.detour = (nxt, np.zeros((2, 2)), agent.episode.steps)
        return progress.detour[1]

    progress = agent.episode.progress
    monkeypatch.setattr(progress, "plan_detour", plan_detour)
    for _ in range(6):
        obs, *_ = env.step(agent.act(obs))
    assert not agent.state.blocked, "a way past the node is no reason to block the edge"
    assert agent.state.detours and agent.state.detours[0][2] == after
    assert agent.state.path[0] == after and agent.state.current_node == covered


def test_policy_only_goes_straight_to_image_goal_mode(scene):
    world, _, encoder, segmenter, episodes, _ = scene
    policy = StraightPolicy()
    agent = MGNavAgent(None, encoder, policy, config=AgentConfig(loop=LoopConfig(variant="policy-only")))
    env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=64)
    obs, _ = env.reset(seed=0, options={"episode": episodes[0], "world": world})
    agent.reset(obs["imagegoal"])
    assert agent.act(obs) == STOP and policy.calls == {"pointgoal": 0, "imagegoal": 1}
    assert agent.state.stopped_by == "policy"  # the image-goal policy's stop head


def test_memory_round_trip(scene, tmp_path):
    memory = scene[1]
    memory.save(tmp_path / "m")
    again = SceneMemory.load(tmp_path / "m")
    np.testing.assert_array_equal(again.keyframe_images, memory.keyframe_images)
    np.testing.assert_allclose(again.graph.positions, memory.graph.positions)


def test_bad_input(scene):
    with pytest.raises(ConfigError, match="unknown variant"):
        AgentConfig.from_flat(variant="magic")
    with pytest.raises(ConfigError, match="unknown last leg 'magic'"):
        LastLegConfig(name="magic")
    with pytest.raises(ConfigError, match=r"unknown agent settings \['spin_candidates'\]"):
        AgentConfig.from_flat(spin_candidates=5)
    with pytest.raises(ConfigError, match="choose one"):
        AgentConfig.from_flat(goal_object=True, goal_view=True)
    with pytest.raises(ConfigError, match="must be an AgentConfig"):
        MGNavAgent(scene[1], scene[2], StraightPolicy(), config={"variant": "full"})
    with pytest.raises(InvalidInputError, match=r"act\(\) before reset"):
        _agent(scene, StraightPolicy()).act({})
    with pytest.raises(ConfigError, match="needs a scene memory"):
        MGNavAgent(None, scene[2], StraightPolicy())
    agent = _agent(scene, StraightPolicy())
    with pytest.raises(InvalidInputError, match="goal_image must be a uint8"):
        agent.reset(np.zeros((8, 8), np.uint8))
    with pytest.raises(InvalidInputError, match="must be finite"):
        odometry_pose({"gps": [np.nan, 0.0], "compass": [0.0]})


def test_odometry_and_pose_composition():
    # Habitat GPS is (forward, right); our robot frame is (forward, left).
    assert odometry_pose({"gps": np.array([1.0, 2.0]), "compass": np.array([0.5])}) == (1.0, -2.0, 0.5)
    base, rel = (1.0, -2.0, 0.3), (0.7, 0.2, -1.1)
    back = relative(base, compose(base, rel))
    np.testing.assert_allclose(back, rel, atol=1e-9)


class TrueGoalDepth:
    """Stands in for the depth network: the rendered depth of the goal camera (so the test is about placement
    and the last hop, not about trained weights)."""

    def __init__(self, world, episode):
        goal = episode.image_goal
        self.depth = world.renderer.render(np.asarray(goal.position), yaw_from_quaternion(goal.rotation))["depth"]

    def predict(self, rgb):
        return self.depth[..., 0]


def test_a_placed_goal_ends_with_a_point_goal_hop_and_a_stop_there(scene):
    world, memory, encoder, segmenter, episodes, _ = scene
    env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=64)
    policy = StraightPolicy()
    ep = episodes[0]
    agent = MGNavAgent(memory, encoder, policy, segmenter=segmenter, object_embedder=ObjectEmbedder(encoder),
                       depth_model=TrueGoalDepth(world, ep))
    obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
    agent.reset(obs["imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
    goal_xz = np.asarray(ep.image_goal.position)[[0, 2]]
    assert agent.state.goal_pose is not None and agent.state.goal_inliers >= agent.config.last_leg.map.min_inliers
    assert np.linalg.norm(np.asarray(agent.state.goal_pose[:2]) - goal_xz) < 0.3
    assert agent.state.mode == "point-goal"
    action, _ = _drive(agent, env, obs, 300)
    assert action == STOP and agent.state.mode == "point-goal" and policy.calls["imagegoal"] == 0
    assert agent.state.stopped_by == "arrived"
    assert np.linalg.norm(env.state.position[[0, 2]] - goal_xz) < 0.5
    assert "goal placement" in agent.timings


def test_a_policy_stop_short_of_the_goal_becomes_a_hop_to_the_locally_matched_goal(scene):
    import dataclasses

    from mgnav.frames import forward_vector, quaternion_from_yaw

    world, memory, encoder, segmenter, episodes, _ = scene
    env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=64)
    for ep in episodes:  # start 1.2 m behind the goal camera, looking the same way
        yaw = yaw_from_quaternion(ep.image_goal.rotation)
        goal_xz = np.asarray(ep.image_goal.position)[[0, 2]]
        start_xz = goal_xz - 1.2 * forward_vector(yaw)
        start = np.array([start_xz[0], ep.start_position[1], start_xz[1]])
        if world.is_navigable(start) and not world.collides(start):
            break
    else:
        pytest.fail("no episode of this scene leaves room behind its goal camera")
    ep = dataclasses.replace(ep, start_position=start.tolist(), start_rotation=list(quaternion_from_yaw(yaw)))
    # goal_min_score above any score: the goal is not placed on the graph, so the image-goal policy (which
    # stops at once) drives from the start, and only the local match can move the agent.
    for depth_model, moves in ((TrueGoalDepth(world, ep), True), (None, False)):
        policy = StraightPolicy()
        agent = MGNavAgent(memory, encoder, policy, segmenter=segmenter, object_embedder=ObjectEmbedder(encoder),
                           config=AgentConfig.from_flat(goal_min_score=2.0), depth_model=depth_model)
        obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
        agent.reset(obs["imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
        assert agent.state.mode == "image-goal"
        action, steps = _drive(agent, env, obs, 60)
        assert action == STOP
        if moves:
            inliers, accepted = agent.state.local_goals[0][3], agent.state.local_goals[0][5]
            assert inliers >= agent.config.last_leg.local.min_inliers and accepted == 1.0, agent.state.local_goals
            assert policy.calls["pointgoal"] > 0 and steps > 0
            assert np.linalg.norm(env.state.position[[0, 2]] - goal_xz) < 0.5
        else:
            assert steps == 0 and not agent.state.local_goals  # without a depth model the stop stands


class StillPolicy(StraightPolicy):
    """Point-goal: a straight line. Image-goal: stands still and never stops (a policy that never fires)."""

    def imagegoal(self, rgb, depth, goal_rgb):
        self.calls["imagegoal"] += 1
        w = np.zeros((7, 2))
        return PolicyStep(w, w[None], np.zeros(1), False)


def test_a_sighted_goal_object_is_walked_up_to_and_stops_the_agent(scene):
    import dataclasses

    from mgnav.frames import forward_vector, quaternion_from_yaw

    world, memory, encoder, segmenter, _, _ = scene
    env = NavEnv(task="instance-imagenav", scene_seeds=(1000,), resolution=64)
    def start_behind(ep):
        """1.5 m behind one of the goal object's view points, facing the object and seeing it."""
        goal = ep.goals[0]
        for vp in goal.view_points:
            yaw = yaw_from_quaternion(vp.rotation)
            xz = np.asarray(vp.position)[[0, 2]] - 1.5 * forward_vector(yaw)
            start = np.array([xz[0], vp.position[1], xz[1]])
            if world.is_navigable(start) and not world.collides(start) \
                    and (world.render(start, yaw)["instance"] == goal.object_id).mean() > 0.02:
                return start, yaw
        return None

    for ep in generate_episodes("instance-imagenav", [world], 6, seed=0, progress=False):
        found = start_behind(ep)
        if found is not None:
            start, yaw = found
            break
    else:
        pytest.fail("no goal object of this scene is seen from 1.5 m behind a view point")
    ep = dataclasses.replace(ep, start_position=start.tolist(), start_rotation=list(quaternion_from_yaw(yaw)))
    goals = ep.success_points()[:, [0, 2]]
    # goal_min_score above any score: the image-goal policy (which never moves) drives from the start, so only
    # the goal-object watch can take the agent anywhere. Low cosines: the test is about the loop, not the
    # classical encoder's embeddings. Cosines above any the encoder gives: only a patient watch gets there, by
    # walking up to its best sighting.
    low = dict(object_min_similarity=0.3, object_approach_similarity=0.3)
    high = dict(object_min_similarity=1.01, object_approach_similarity=1.01)
    for watch, settings, arrives in [(True, low, True), (False, low, False), (True, high, False),
                                     (True, {**high, "object_patience": 5, "object_patience_similarity": 0.3}, True)]:
        policy = StillPolicy()
        agent = _agent(scene, policy, goal_min_score=2.0, goal_object=watch, **settings)
        obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
        agent.reset(obs["instance_imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
        assert agent.state.goal_object is watch and agent.state.mode == "image-goal"
        action, steps = _drive(agent, env, obs, 60)
        if arrives:
            assert action == STOP and agent.state.approaches and policy.calls["pointgoal"] > 0
            assert agent.state.stopped_by in ("watch", "arrived")  # the object near, or at the hop's end
            assert np.min(np.linalg.norm(goals - env.state.position[[0, 2]], axis=1)) < 1.0
        else:
            assert action != STOP and not agent.state.approaches, settings


def test_an_aligned_goal_view_is_walked_to_and_stops_the_agent(scene):
    import dataclasses

    from mgnav.frames import forward_vector, quaternion_from_yaw

    world, memory, encoder, segmenter, episodes, _ = scene
    env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=64)
    for ep in episodes:  # start 1.5 m behind the goal camera, looking the same way, with nothing in between
        yaw = yaw_from_quaternion(ep.image_goal.rotation)
        goal_xz = np.asarray(ep.image_goal.position)[[0, 2]]
        start_xz = goal_xz - 1.5 * forward_vector(yaw)
        start = np.array([start_xz[0], ep.start_position[1], start_xz[1]])
        if world.is_navigable(start) and not world.collides(start) \
                and world.render(start, yaw)["depth"][32, 32, 0] > 2.0:
            break
    else:
        pytest.fail("no episode of this scene leaves a clear view behind its goal camera")
    ep = dataclasses.replace(ep, start_position=start.tolist(), start_rotation=list(quaternion_from_yaw(yaw)))
    # goal_min_score above any score: the image-goal policy (which never moves nor stops) drives from the start,
    # so only the goal-view watch can take the agent anywhere.
    for watch in (True, False):
        policy = StillPolicy()
        agent = MGNavAgent(memory, encoder, policy, segmenter=segmenter, object_embedder=ObjectEmbedder(encoder),
                           config=AgentConfig.from_flat(goal_min_score=2.0, goal_view=watch),
                           depth_model=TrueGoalDepth(world, ep))
        obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
        agent.reset(obs["imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
        assert agent.state.mode == "image-goal"
        action, _ = _drive(agent, env, obs, 60)
        if watch:
            assert action == STOP and agent.state.approaches and policy.calls["pointgoal"] > 0
            assert np.linalg.norm(env.state.position[[0, 2]] - goal_xz) < 0.5
        else:
            assert action != STOP and not agent.state.approaches


def test_flat_settings_land_in_their_parts():
    c = AgentConfig.from_flat(variant="keyframe-only", stall_steps=5, spin_min_inliers=0.4, local_goal_views=7,
                              object_standoff=0.8, goal_object=True)
    assert c.variant == "keyframe-only" and c.progress.stall_steps == 5 and c.loop.recent_views == 7
    assert c.pose.panorama_min_inliers == c.pose.first_fix_min_inliers == 0.4  # the old name set both
    assert c.last_leg.name == "object" and c.last_leg.object.standoff == 0.8
    assert AgentConfig.from_flat() == AgentConfig()
    assert AgentConfig.from_flat(map_goal_placement=False).last_leg.name == "local"
    assert AgentConfig.from_flat(last_leg="none").last_leg.name == "none"


class CountingLeg:
    """A user's way of ending the last leg: counts the calls, and turns the first policy stop into a hop to the
    agent's own position (so the agent stops by arrival instead)."""

    def __init__(self, agent, episode):
        self.agent, self.episode, self.calls = agent, episode, {"start": 0, "place": 0, "watch": 0, "at_stop": 0}

    def start(self, goal_rgb, goal_instances):
        self.calls["start"] += 1

    def place(self, loc):
        self.calls["place"] += 1

    def watch(self, rgb, depth, instance_ids):
        self.calls["watch"] += 1
        return False

    def at_stop(self, rgb, depth):
        self.calls["at_stop"] += 1
        s = self.episode.state
        if self.calls["at_stop"] > 1 or s.map_pose is None:
            return False
        s.goal_pose, s.mode = s.map_pose, "point-goal"
        return True


def test_a_registered_last_leg_is_chosen_by_name_and_state_lives_in_the_episode(scene, monkeypatch):
    world, memory, *_, episodes, _ = scene
    monkeypatch.setitem(LAST_LEGS, "counting", LAST_LEGS["none"])  # (removed again after the test)
    register_last_leg("counting", CountingLeg)
    with pytest.raises(ConfigError, match="must be callable"):
        register_last_leg("broken", 3)
    env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=64)
    policy = StraightPolicy()
    agent = MGNavAgent(memory, scene[2], policy, segmenter=scene[3], object_embedder=ObjectEmbedder(scene[2]),
                       config=AgentConfig(last_leg=LastLegConfig(name="counting")))
    before = set(vars(agent))
    ep = episodes[0]
    obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
    agent.reset(obs["imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
    first = agent.episode
    leg = first.leg
    assert isinstance(leg, CountingLeg) and leg.calls["start"] == 1 and leg.calls["place"] == 1
    action, steps = _drive(agent, env, obs, 300)
    assert action == STOP and leg.calls["at_stop"] >= 1 and leg.calls["watch"] == steps + 1
    assert set(vars(agent)) == before, "reset and act create no attributes on the agent"
    agent.reset(obs["imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
    assert agent.episode is not first and agent.state.relocalizations == 0 and agent.episode.steps == 0


def test_a_view_asked_for_one_category_embeds_only_that_category_and_skips_the_encoder_without_one(scene):
    world, memory, encoder, segmenter, episodes, _ = scene

    class Counting:
        """The scene's encoder, counting the images it is handed."""
        name, dim = encoder.name, encoder.dim
        input_size = getattr(encoder, "input_size", (112, 112))

        def __init__(self):
            self.images = 0

        def encode(self, images):
            self.images += len(images)
            return encoder.encode(images)

    counting = Counting()
    agent = MGNavAgent(memory, encoder, StraightPolicy(), segmenter=segmenter, object_embedder=ObjectEmbedder(counting))
    env = NavEnv(task="instance-imagenav", scene_seeds=(1000,), resolution=64)
    ep = generate_episodes("instance-imagenav", [world], 1, seed=0, progress=False)[0]
    obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
    agent.reset(obs["instance_imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
    rgb, ids = obs["rgb"], obs["instance"]
    agent.episode.steps += 1  # a step of its own: nothing cached from reset
    counting.images = 0
    instances, cats, embs = agent.view_objects(rgb, ids)
    assert len(instances) >= 2 and len(set(cats.tolist())) >= 2, "the start view should show two categories"
    assert counting.images == len(instances) + 1  # the crops and the whole image
    category = int(cats[0])
    kept = np.flatnonzero(cats == category)
    agent.episode.steps += 1
    counting.images = 0
    instances_c, cats_c, embs_c = agent.view_objects(rgb, ids, category=category)
    assert counting.images == len(kept) + 1 and (cats_c == category).all()
    np.testing.assert_array_equal(embs_c, embs[kept])
    assert all((a.mask == instances[k].mask).all() for a, k in zip(instances_c, kept))
    agent.episode.steps += 1
    counting.images = 0
    absent = int(np.max(world.instance_categories)) + 1
    instances_a, cats_a, _ = agent.view_objects(rgb, ids, category=absent)
    assert counting.images == 0 and instances_a == [] and cats_a.size == 0
    # the step's full answer serves a question for one category; a one-category answer does not serve all
    assert agent.view_objects(rgb, ids)[1].size == len(instances) and counting.images == len(instances) + 1
    assert agent.view_objects(rgb, ids, category=absent)[1].size == len(instances)


class NeverStops(StraightPolicy):
    """Image-goal: turns on the spot, never calls stop."""

    def imagegoal(self, rgb, depth, goal_rgb):
        self.calls["imagegoal"] += 1
        w = np.linspace(0, 1, 8)[1:, None] * np.array([[0.0, 1.0]])
        return PolicyStep(w, w[None], np.zeros(1), False)


class ScriptedCheck:
    """A goal-view check answering fixed probabilities in turn (the last one from then on)."""

    from mgnav.perception.goal_check import GoalCheckConfig as _Config

    config = _Config(threshold=0.5)

    def __init__(self, probs):
        self.probs, self.asked = list(probs), 0

    def check(self, rgb, goal_rgb):
        from mgnav.perception.goal_check import GoalCheckResult

        p = self.probs[min(self.asked, len(self.probs) - 1)]
        self.asked += 1
        return GoalCheckResult(p, (0.0, 0.0), 0.0)


def test_the_goal_check_stops_the_agent_in_image_goal_mode_and_vetoes_the_policys_stops(scene):
    world, memory, encoder, segmenter, episodes, _ = scene
    env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=64)
    ep = episodes[0]

    def run(probs, policy, **cfg):
        check = ScriptedCheck(probs)
        agent = MGNavAgent(memory, encoder, policy, segmenter=segmenter, object_embedder=ObjectEmbedder(encoder),
                           config=AgentConfig.from_flat(variant="full", last_leg="none", image_goal_hops=99, **cfg),
                           goal_check=check)
        obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
        agent.reset(obs["imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
        out = _drive(agent, env, obs, 12)
        assert check.asked > 0  # (every hop is image-goal mode here, so the check looks from the start)
        return agent, check, out

    # near twice in a row (a dip in between starts over): the check stops an agent whose policy never does, by
    # a hop to the goal camera it estimates (here where the agent stands: it arrives at once)
    agent, check, (action, steps) = run([0.9, 0.1, 0.9, 0.9], NeverStops(), check_stops=True, check_arrival_below=0.0)
    assert action == STOP and agent.state.stopped_by == "arrived" and check.asked == 4
    assert len(agent.state.approaches) == 1 and agent.state.approaches[0][2] == 0.9
    # told not to stop by itself, it never does, and a policy stop it puts below the veto is not taken
    agent, check, (action, steps) = run([0.05], StraightPolicy(), check_stops=False, check_veto_below=0.2)
    assert action != STOP and steps == 12 and agent.policy.calls["imagegoal"] == 12
    # above the veto the policy's stop stands
    agent, _, (action, _) = run([0.3], StraightPolicy(), check_stops=False, check_veto_below=0.2)
    assert action == STOP and agent.state.stopped_by == "policy"


def test_the_goal_check_stops_an_object_watch_whose_goal_image_shows_no_object_and_stays_out_of_the_others(scene):
    world, memory, encoder, segmenter, _, _ = scene
    env = NavEnv(task="instance-imagenav", scene_seeds=(1000,), resolution=64)
    ep = generate_episodes("instance-imagenav", [world], 1, seed=0, progress=False)[0]

    def run(goal_instances):
        check = ScriptedCheck([0.9])
        agent = MGNavAgent(memory, encoder, NeverStops(), segmenter=segmenter, object_embedder=ObjectEmbedder(encoder),
                           config=AgentConfig.from_flat(variant="full", last_leg="object", image_goal_hops=99,
                                                        check_arrival_below=0.0), goal_check=check)
        obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
        agent.reset(obs["instance_imagegoal"], goal_instances=goal_instances(obs["goal_instance"]), start_pose=_start_pose(ep))
        return agent, check, _drive(agent, env, obs, 12)

    # the segmenter finds nothing in the goal image: the check (near at once) stops the agent, by a hop
    agent, check, (action, _) = run(lambda ids: np.full_like(ids, -1))
    assert not agent.state.goal_object and check.asked >= 2
    assert action == STOP and agent.state.stopped_by == "arrived" and len(agent.state.approaches) == 1
    # a goal object found: the watch ends the leg, and the check is never asked (nor are its arrivals checked)
    agent, check, _ = run(lambda ids: ids)
    assert agent.state.goal_object and check.asked == 0 and not agent.checks_arrivals


@pytest.mark.parametrize("last_call, minimum, called", [(15, 0.5, True), (0, 0.5, False), (15, 0.95, False)])
def test_near_its_step_limit_the_agent_stops_at_the_goal_checks_best_sighting(scene, last_call, minimum, called):
    from mgnav.embodiment import DEFAULT

    world, memory, encoder, segmenter, episodes, _ = scene
    env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=64)
    ep = episodes[0]
    # the first view scores 0.9, every later one 0.1; the policy turns on the spot and never stops
    agent = MGNavAgent(memory, encoder, NeverStops(), segmenter=segmenter, object_embedder=ObjectEmbedder(encoder),
                       config=AgentConfig.from_flat(variant="full", last_leg="none", image_goal_hops=99,
                                                    check_last_call=last_call, check_last_call_min=minimum),
                       goal_check=ScriptedCheck([0.9, 0.1]), embodiment=DEFAULT.replace(max_steps=20))
    obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
    agent.reset(obs["imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
    action, steps = _drive(agent, env, obs, 20)
    e = agent.episode
    assert e.best_sighting is not None and e.best_sighting[0] == 0.9
    if not called:  # never asked, or its best view not good enough: it turns on to the limit
        assert action != STOP and steps == 20 and not e.last_called
        return
    # 15 steps before the limit it drives to where the goal camera was estimated (here: where it stood) and stops
    assert action == STOP and agent.state.stopped_by == "last call" and e.last_called and e.acts == 20 - 15 + 1
    with pytest.raises(ConfigError, match="last_call"):
        AgentConfig.from_flat(check_last_call=-1)


def test_an_arrival_the_goal_check_rejects_places_the_goal_again_away_from_there(scene):
    world, memory, encoder, segmenter, episodes, _ = scene
    env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=64)
    ep = episodes[0]

    def run(arrival_below, **cfg):
        # near twice: a hop to the goal camera estimated where the agent stands; the look on arrival says no
        agent = MGNavAgent(memory, encoder, NeverStops(), segmenter=segmenter, object_embedder=ObjectEmbedder(encoder),
                           config=AgentConfig.from_flat(variant="full", last_leg="none", image_goal_hops=99,
                                                        check_stops=True, check_arrival_below=arrival_below, **cfg),
                           goal_check=ScriptedCheck([0.9, 0.9, 0.05]))
        obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
        agent.reset(obs["imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
        return agent, _drive(agent, env, obs, 12)[0]

    agent, action = run(0.2)
    s = agent.state
    assert action != STOP and len(s.approaches) == 1  # it drove on, and never hopped back to the rejected place
    assert len(s.arrival_checks) == 1 and s.arrival_checks[0][2] == 0.05 and len(s.rejected) == 1
    goal = memory.graph.positions[s.goal_node][[0, 2]]
    assert math.dist(goal, s.rejected[0]) > 2.0 and s.goal_node in agent.episode.goal_loc.candidates
    # unchecked, the same arrival stops at once
    agent, action = run(0.0)
    assert action == STOP and agent.state.stopped_by == "arrived" and not agent.state.arrival_checks
    # a goal image the graph could not place has no other candidates: the rejected arrival stops
    agent, action = run(0.2, goal_min_score=0.999)
    assert agent.episode.goal_loc is None and action == STOP and len(agent.state.rejected) == 1


@pytest.mark.parametrize("radius, near", [(2.0, True), (0.0, False)])
def test_with_a_known_pose_the_node_is_the_retrieved_one_near_it(scene, monkeypatch, radius, near):
    from mgnav.smg import Localization

    world, memory, *_, episodes, _ = scene
    env = NavEnv(task="imagenav", scene_seeds=(1000,), resolution=64)
    ep = episodes[0]
    obs, _ = env.reset(seed=0, options={"episode": ep, "world": world})
    agent = _agent(scene, StraightPolicy(), node_radius=radius)
    agent.reset(obs["imagegoal"], goal_instances=obs["goal_instance"], start_pose=_start_pose(ep))
    goal = agent.state.goal_node
    p = memory.graph.positions[:, [0, 2]]
    d = np.linalg.norm(p - np.asarray(ep.start_position)[[0, 2]], axis=1)
    order = [int(n) for n in np.argsort(d) if n != goal]
    far, close, nearest = order[-1], order[1], int(np.argmin(d))
    assert d[far] > 2.0 and d[close] < 2.0 and nearest != goal

    def update(*nodes):
        c = np.array(nodes, np.int64)
        s = np.linspace(0.9, 0.5, len(c)).astype(np.float32)
        monkeypatch.setattr(agent.graph, "localize", lambda *a, **k: Localization(int(c[0]), float(s[0]), c, s, s, s))
        agent.scheduler.reset()  # a global update at this step, and no current node to keep
        agent.act(obs)
        return agent.state.current_node

    # retrieval's best is across the scene, its second is where the robot stands
    assert update(far, close) == (close if near else far)
    assert update(far) == (nearest if near else far)  # nothing near: the node nearest the pose
    assert d[goal] > 2.0  # (this episode's goal node is away from its start)
    if near:  # a view retrieving the goal's node is believed wherever the pose is
        assert update(goal, close) == goal


def test_node_radius_is_checked():
    with pytest.raises(ConfigError, match="node_radius"):
        LoopConfig(node_radius=-1.0)
