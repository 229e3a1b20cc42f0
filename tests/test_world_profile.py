"""World profiles (`--world default|hard|FILE`): the default changes nothing, each element of the hard world does
what docs/hard_world.md says at its documented numbers, episodes repeat from their seed, and bad profile files
are refused with an error naming the field."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest

from mgnav.cli import main
from mgnav.errors import InvalidInputError
from mgnav.perception.segment import GroundTruthSegmenter, RealismProfile
from mgnav.perception.segment_noise import SIMILAR
from mgnav.sim import AgentState, NavEnv, SceneConfig, World, generate_scene
from mgnav.sim.actuation import ActuationNoise, expected_moments
from mgnav.sim.categories import CATEGORIES, category_id
from mgnav.sim.photometric import LightingChange
from mgnav.sim.profile import DEFAULT, HARD, WorldProfile
from mgnav.sim.sensor_noise import REDWOOD_BASELINE_FOCAL, REDWOOD_DISPARITY_STD, DepthNoise
from mgnav.sim.world import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT
from mgnav.sim.world_effects import NO_EFFECTS, EpisodeEffects

SMALL = SceneConfig(min_rooms=3, max_rooms=4)


@pytest.fixture(scope="module")
def world():
    w = World(generate_scene(11, SMALL), resolution=48)
    yield w
    w.close()


def _digest(obs: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(obs):
        h.update(k.encode() + np.ascontiguousarray(obs[k]).tobytes())
    return h.hexdigest()


def _run(profile, seed: int = 5, steps: int = 12) -> list[str]:
    env = NavEnv("instance-imagenav", scene_seeds=(11,), resolution=48, world_profile=profile)
    try:
        obs, _ = env.reset(seed=seed)
        out = [_digest(obs)]
        for i in range(steps):
            obs, *_ = env.step((MOVE_FORWARD, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT)[i % 4])
            out.append(_digest(obs) + repr(env.state.position.tolist()) + repr(env.state.yaw))
        out.append(repr(env.np_random.bit_generator.state))
        return out
    finally:
        env.close()


def test_default_profile_changes_nothing():
    plain = _run(None)
    assert _run("default") == plain and _run(DEFAULT) == plain
    env = NavEnv("imagenav", scene_seeds=(11,), resolution=48, world_profile="default")
    env.reset(seed=1)
    assert env._effects is NO_EFFECTS
    env.close()
    assert RealismProfile().key() == "gt-miss_rate0.15-confusion_rate0.05-erode_px1-min_area_px24-score_floor0.3"
    assert not DEFAULT.changes_episodes and HARD.changes_episodes


def test_hard_episodes_repeat_from_their_seed_and_differ_from_the_clean_world():
    hard = _run("hard")
    assert _run("hard") == hard
    assert _run("hard", seed=6) != hard
    assert hard[0] != _run(None)[0]


def _open_state(world: World) -> AgentState:
    clearance = np.asarray(world.grid.clearance())
    clearance = np.where(world.navigable & np.isfinite(clearance), clearance, -1)
    cell = np.unravel_index(int(np.argmax(clearance)), clearance.shape)
    assert clearance[cell] > 0.8  # room for a 0.25 m step and its noise in every direction
    xz = world.grid.to_world(np.array([cell], dtype=np.int64))[0]
    return AgentState(np.array([xz[0], 0.0, xz[1]]), 0.3)


def _effects(world, start, seed=0, **changes):
    profile = WorldProfile(actuation=ActuationNoise("LoCoBot", "Proportional", 0.5), **changes)
    return EpisodeEffects(profile, world, seed, start)


def _frame_motion(start: AgentState, new: AgentState) -> tuple[float, float, float]:
    d = new.position - start.position
    along = -d[0] * math.sin(start.yaw) - d[2] * math.cos(start.yaw)
    right = d[0] * math.cos(start.yaw) - d[2] * math.sin(start.yaw)
    return along, right, math.remainder(new.yaw - start.yaw, 2 * math.pi)


@pytest.mark.parametrize("action", [MOVE_FORWARD, TURN_RIGHT])
def test_noisy_motion_matches_the_locobot_model(world, action):
    start = _open_state(world)
    fx = _effects(world, start)
    samples = []
    for _ in range(1500):
        new, collided = fx.step(world, start, action)
        assert not collided
        samples.append(_frame_motion(start, new))
    s = np.asarray(samples)
    k = 0.5
    (m_a, m_r), (v_a, v_r), m_t, v_t = ActuationNoise().model("linear" if action == MOVE_FORWARD else "rotational")
    step, turn = world.agent.forward_step, world.agent.turn_angle
    sign = -1.0 if action == TURN_RIGHT else 1.0
    nominal = (step, 0.0, 0.0) if action == MOVE_FORWARD else (0.0, 0.0, -turn)
    for col, (mean, var) in enumerate(((m_a, v_a), (m_r, v_r), (m_t, v_t))):
        mu, sd = expected_moments(mean, math.sqrt(var))
        want_mean = nominal[col] + (sign if col == 2 else 1.0) * k * mu
        assert abs(s[:, col].mean() - want_mean) < 4 * k * sd / math.sqrt(len(s)) + 1e-4, (col, s[:, col].mean(), want_mean)
        assert abs(s[:, col].std() - k * sd) < 0.08 * k * sd, (col, s[:, col].std(), k * sd)


def test_collisions_apply_after_noise_and_odometry_reads_the_commanded_motion(world):
    start = _open_state(world)
    fx = _effects(world, start, seed=3, odometry="commanded")
    state = start
    hit = False
    for _ in range(60):  # drive on: the room ends in a wall, the noisy motion must not pass it
        state, collided = fx.step(world, state, MOVE_FORWARD)
        hit |= collided
        assert not world.collides(state.position)
    assert hit
    fx = _effects(world, start, seed=3, odometry="commanded")
    state = start
    for a in (MOVE_FORWARD, TURN_LEFT, MOVE_FORWARD):
        state, collided = fx.step(world, state, a)
        assert not collided
    b = fx.belief  # exactly the commands: forward, 30 degrees left, forward
    expect = start.position + start.forward * 0.25 + AgentState(start.position, start.yaw + world.agent.turn_angle).forward * 0.25
    assert np.allclose(b.position, expect) and math.isclose(b.yaw, start.yaw + world.agent.turn_angle)
    assert np.linalg.norm(state.position - expect) > 1e-3  # the true pose is elsewhere


def test_redwood_depth_noise_follows_disparity():
    d = np.full((64, 64, 1), 3.0, np.float32)
    noisy = DepthNoise(redwood_multiplier=1.0).apply(d, np.random.default_rng(0))
    assert noisy.shape == d.shape and (noisy > 0).all()
    steps = REDWOOD_BASELINE_FOCAL * 8 / noisy
    assert np.allclose(steps, np.rint(steps), atol=1e-3)  # quantised to 1/8 disparity
    model_std = 9.0 / REDWOOD_BASELINE_FOCAL * REDWOOD_DISPARITY_STD  # d^2 / (b f) * disparity std
    assert abs(float(noisy.mean()) - 3.0) < 0.02
    assert model_std < float(noisy.std()) < model_std + 0.035  # plus quantisation (3 cm steps at 3 m)


def test_depth_holes_dropouts_range_and_edges():
    rng = np.random.default_rng(1)
    d = np.full((96, 96), 2.0, np.float32)
    lost = [(DepthNoise(dropout=0.1).apply(d, rng) == 0).mean() for _ in range(20)]
    assert abs(np.mean(lost) - 0.1) < 0.01
    d[:, 48:] = 9.5
    out = DepthNoise(max_range=8.0).apply(d, rng)
    assert (out[:, 48:] == 0).all() and (out[:, :48] == 2.0).all()
    out = DepthNoise(edge_jump=0.3, edge_dropout=1.0).apply(d, rng)
    assert (out[:, 47:49] == 0).all() and (out[:, :46] == 2.0).all()
    assert (DepthNoise().apply(np.full((8, 8), 10.0), rng, clip=10.0) == 0).all()  # the renderer's no-hit value
    holes = np.mean([(DepthNoise(holes_per_frame=1.0).apply(np.ones((64, 64)), rng) == 0).mean() for _ in range(200)])
    assert 0.005 < holes < 0.04  # about one ellipse of 2-8 % of the width per frame
    assert HARD.depth.dropout == 0.01 and HARD.depth.holes_per_frame == 1.0


def test_lighting_changes_episodes_not_the_tour(world):
    start = _open_state(world)
    before = world.observe(start)
    profile = WorldProfile(lighting=HARD.lighting)
    changed = [EpisodeEffects(profile, world, s, start).observe(world.observe(start))["rgb"] for s in range(4)]
    assert all(np.array_equal(v, before[k]) for k, v in world.observe(start).items())  # the world is untouched
    diffs = [float(np.abs(c.astype(int) - before["rgb"]).mean()) for c in changed]
    assert min(diffs) > 2.0 and len({round(d, 3) for d in diffs}) == 4  # every episode its own light
    fx = EpisodeEffects(profile, world, 0, start)
    assert np.array_equal(fx.observe(before)["rgb"], fx.goal(before)["rgb"])  # the goal view shares the light
    # repaint: with every object repainted and no light change, only object pixels change
    light = LightingChange(object_tint_rate=1.0, object_tint=0.3).draw(np.random.default_rng(0), 4)
    rgb = np.full((4, 4, 3), 128, np.uint8)
    ids = np.full((4, 4), -1)
    ids[:2] = 2
    out = light.apply(rgb, ids)
    assert (out[2:] == 128).all() and (out[:2] != 128).any()


def _seg(profile: RealismProfile, ids: np.ndarray, cats, seed: int):
    return GroundTruthSegmenter(np.asarray(cats), profile, seed=seed, num_categories=len(CATEGORIES)).segment(
        np.zeros((*ids.shape, 3), np.uint8), ids)


def _two_touching() -> np.ndarray:
    ids = np.full((48, 48), -1, np.int32)
    ids[10:30, 5:20] = 0
    ids[10:30, 20:35] = 1
    return ids


CLEAN = dict(miss_rate=0.0, confusion_rate=0.0, erode_px=0, min_area_px=4)
CATS = [category_id("chair"), category_id("table")]


def test_segmenter_merges_splits_and_invents_at_its_rates():
    ids = _two_touching()
    n = 800  # seeds 0..n-1: deterministic draws, tolerances about 3 standard errors
    merged = sum(len(_seg(RealismProfile(**CLEAN, merge_rate=0.3), ids, CATS, s)) == 1 for s in range(n)) / n
    assert abs(merged - 0.3) < 0.05
    eroded = RealismProfile(**{**CLEAN, "erode_px": 1}, merge_rate=1.0)  # touching before the masks were eroded
    assert all(len(_seg(eroded, ids, CATS, s)) == 1 for s in range(20))
    split = sum(len(_seg(RealismProfile(**CLEAN, split_rate=0.2), ids, CATS, s)) - 2 for s in range(n)) / (2 * n)
    assert abs(split - 0.2) < 0.03
    invented = sum(len(_seg(RealismProfile(**CLEAN, invent_rate=0.5), ids, CATS, s)) - 2 for s in range(n)) / n
    assert 0.43 < invented <= 0.57  # Poisson 0.5 (a blob cut to a few pixels by the objects is dropped)
    found = [i for s in range(150) for i in _seg(RealismProfile(**CLEAN, invent_rate=1.0), ids, CATS, s)]
    assert all(not (i.mask & (ids >= 0)).any() for i in found if i.score < 0.65)  # inventions avoid objects


def test_segmenter_confuses_similar_categories():
    ids = _two_touching()
    n = 600
    got = [i.category for s in range(n) for i in _seg(RealismProfile(**CLEAN, similar_rate=0.25), ids, CATS, s)]
    wrong = [c for c, true in zip(got, CATS * n) if c != true]
    assert abs(len(wrong) / len(got) - 0.25) < 0.04
    allowed = {category_id(x) for x in SIMILAR["chair"] + SIMILAR["table"]}
    assert set(wrong) <= allowed
    for cat, row in SIMILAR.items():  # the table is symmetric
        assert all(cat in SIMILAR[o] for o in row)
    h = RealismProfile.hard()
    assert (h.similar_rate, h.merge_rate, h.split_rate, h.invent_rate) == (0.1, 0.15, 0.08, 0.15)


def test_profile_files_roundtrip_and_bad_ones_name_the_field(tmp_path):
    assert WorldProfile.from_dict(HARD.to_dict()) == HARD
    p = tmp_path / "w.json"
    p.write_text(json.dumps({"base": "hard", "depth": {"dropout": 0.05}}))
    w = WorldProfile.resolve(str(p))
    assert w.depth.dropout == 0.05 and w.actuation == HARD.actuation and w.name == "hard+custom"
    bad = {
        '{"depth": {"holes": 1}}': "depth.holes",
        '{"actuation": {"multiplier": "lots"}}': "actuation.multiplier",
        '{"actuation": {"controller": "PID"}}': "actuation.controller",
        '{"lighting": {"gain": [2, 1]}}': "lighting.gain",
        '{"odometry": "gps"}': "odometry",
        '{"noise": 1}': "noise",
        '{"base": "harder"}': "base",
        '[1, 2]': "JSON object",
        '{"depth": ': "not readable JSON",
    }
    for text, field in bad.items():
        p.write_text(text)
        with pytest.raises(InvalidInputError, match=field.replace(".", r"\.")):
            WorldProfile.resolve(str(p))
    with pytest.raises(InvalidInputError, match="neither a preset"):
        WorldProfile.resolve(str(tmp_path / "none.json"))


def test_eval_cli_refuses_a_bad_world_in_one_line(tmp_path, capsys):
    (tmp_path / "w.json").write_text('{"depth": {"dropout": 2}}')
    assert main(["eval", "--world", str(tmp_path / "w.json"), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "depth.dropout" in err[0], err
    from mgnav.eval.config import EvalConfig

    assert "world" not in EvalConfig().to_json() and EvalConfig(world="hard").to_json()["world"] == "hard"
    (tmp_path / "w.json").write_text('{"base": "hard", "rgb": {"std": 1}}')
    stored = EvalConfig(world=str(tmp_path / "w.json")).to_json()["world"]
    assert stored["rgb"]["std"] == 1 and WorldProfile.from_dict(stored).name == "hard+custom"
