"""Expert data and training on a tiny analytic world (a walled square room), independent of the simulator."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from mgnav.errors import ConfigError
from mgnav.policy import NavDPNetwork, PolicyConfig
from mgnav.lab.policy_data import (
    IMAGE,
    POINT,
    ExpertDataConfig,
    generate_scene_samples,
    load_shards,
    make_sample,
    resample_polyline,
    robot_to_world_batch,
    shard_path,
    world_to_robot_batch,
    write_shard,
)
from mgnav.lab.train_policy import TrainConfig, displacements, generate_data, parse_range, train

torch.set_num_threads(1)


class SquareRoom:
    """Free space [0, 4] x [0, 4] metres; obstacles are the four walls; straight-line shortest paths."""

    agent_radius = 0.18

    def random_free_point(self, rng):
        return rng.uniform(0.4, 3.6, 2)

    def is_free(self, p):
        return bool(np.all((p > 0.3) & (p < 3.7)))

    def shortest_path(self, a, b):
        return np.stack([a, b])

    def clearance(self, pts):
        pts = np.asarray(pts)
        return np.minimum(pts, 4.0 - pts).min(axis=1)

    def render(self, x, z, yaw):
        rgb = np.zeros((32, 32, 3), np.uint8)
        rgb[..., 0] = int(x * 60)
        rgb[..., 1] = int(z * 60)
        rgb[..., 2] = int((yaw % (2 * math.pi)) * 40)
        return rgb, np.full((32, 32, 1), 2.0, np.float32)


CFG = ExpertDataConfig(horizon=6, image_size=16, samples_per_scene=12, critic_candidates=3)


def test_frames_round_trip_and_resampling():
    pts = np.array([[1.0, 2.0], [0.5, -0.3]])
    fl = world_to_robot_batch(0.3, -0.2, 0.7, pts)
    np.testing.assert_allclose(robot_to_world_batch(0.3, -0.2, 0.7, fl), pts, atol=1e-9)
    # heading 0 looks along -z: a point 1 m along -z is 1 m forward
    np.testing.assert_allclose(world_to_robot_batch(0, 0, 0.0, np.array([0.0, -1.0])), [1.0, 0.0], atol=1e-12)
    r = resample_polyline(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), 0.5, 5)
    np.testing.assert_allclose(r, [[0.5, 0], [1, 0], [1, 0.5], [1, 1], [1, 1]], atol=1e-12)


def test_expert_samples_follow_the_path_from_where_the_agent_is():
    rng = np.random.default_rng(0)
    world = SquareRoom()
    for mode in (POINT, IMAGE):
        for _ in range(10):
            s = make_sample(world, rng, CFG, mode)
            assert s is not None and s.expert.shape == (6, 2) and s.candidates.shape == (3, 6, 2)
            steps = np.linalg.norm(np.diff(np.vstack([[0, 0], s.expert]), axis=0), axis=1)
            assert np.all(steps <= 0.25 + 1e-5)  # one forward step per waypoint at most
            # The expert heads for the goal: its last waypoint is closer to the goal than the agent is.
            d0 = np.linalg.norm(s.goal_fl)
            assert np.linalg.norm(s.expert[-1] - s.goal_fl) <= d0 + 1e-5
            assert s.stop == 0 or (mode == IMAGE and s.goal_distance < 1.0)
            np.testing.assert_array_equal(s.candidates[0], s.expert)
            assert s.labels[0] >= s.labels.min()


def test_critic_labels_penalise_the_wall():
    from mgnav.policy.critic import critic_labels

    clear = np.array([[1.0] * 6, [1.0, 0.8, 0.5, 0.3, 0.2, 0.1], [0.5, 0.6, 0.7, 0.8, 0.9, 1.0]])
    lab = critic_labels(clear)
    assert lab[1] < lab[0] < lab[2]  # into the wall < parallel < away from it
    with pytest.raises(ValueError, match="\\(M, W\\)"):
        critic_labels(np.ones(6))


def test_shards_resume_and_refuse_another_config(tmp_path):
    calls = []

    def make_world(seed):
        calls.append(seed)
        return SquareRoom()

    generate_data(tmp_path, range(0, 2), CFG, make_world)
    generate_data(tmp_path, range(0, 3), CFG, make_world)  # only the missing shard is made
    assert calls == [0, 1, 2]
    data = load_shards(tmp_path, range(0, 3), CFG)
    assert data["rgb"].shape[1:] == (16, 16, 3) and data["depth"].dtype == np.float16
    assert len(data["mode"]) == 36 and set(np.unique(data["mode"])) == {POINT, IMAGE}
    with pytest.raises(ConfigError, match="another expert-data configuration"):
        load_shards(tmp_path, range(0, 1), ExpertDataConfig(horizon=6, image_size=16, samples_per_scene=13))


def test_shards_made_by_several_processes_are_the_shards_one_makes(tmp_path):
    cfg = ExpertDataConfig(samples_per_scene=3)
    generate_data(tmp_path / "one", [5, 6], cfg)
    generate_data(tmp_path / "two", [5, 6], cfg, workers=2)
    one, two = load_shards(tmp_path / "one", [5, 6], cfg), load_shards(tmp_path / "two", [5, 6], cfg)
    assert one.keys() == two.keys() and all(np.array_equal(one[k], two[k]) for k in one)


def test_training_reduces_loss_and_resumes(tmp_path):
    data = generate_scene_samples(SquareRoom(), 0, ExpertDataConfig(horizon=6, image_size=16, samples_per_scene=24, critic_candidates=3))
    cfg = PolicyConfig(image_size=16, obs_size=(32, 32), token_dim=32, heads=2, depth=1, backbone_dim=16,
                       patch_size=4, former_heads=2, former_layers=1, former_ff=32, queries_per_frame=4,
                       horizon=6, adapter=False)
    net, summary = train(data, cfg, TrainConfig(steps=30, batch=8, lr=2e-3, save_every=10), tmp_path, progress=False)
    log = summary["log"]
    assert summary["steps"] == 30 and len(log) == 3
    assert log[-1]["critic"] < log[0]["critic"]
    assert (tmp_path / "train_state.pt").is_file()
    _, again = train(data, cfg, TrainConfig(steps=40, batch=8, lr=2e-3, save_every=10), tmp_path, progress=False)
    assert again["steps"] == 40 and len(again["log"]) == 4  # continued from step 30, not restarted
    with pytest.raises(ConfigError, match="another policy configuration"):
        train(data, PolicyConfig(image_size=16, obs_size=(32, 32), patch_size=4, adapter=False), TrainConfig(steps=1), tmp_path, progress=False)


def test_a_run_started_from_a_checkpoint_starts_at_its_weights_and_refuses_another_configuration(tmp_path):
    from mgnav.policy.navpolicy import save_checkpoint

    data = generate_scene_samples(SquareRoom(), 0, ExpertDataConfig(horizon=6, image_size=16, samples_per_scene=8, critic_candidates=3))
    cfg = PolicyConfig(image_size=16, obs_size=(32, 32), token_dim=32, heads=2, depth=1, backbone_dim=16,
                       patch_size=4, former_heads=2, former_layers=1, former_ff=32, queries_per_frame=4,
                       horizon=6, adapter=False)
    torch.manual_seed(7)
    start = NavDPNetwork(cfg)
    save_checkpoint(start, tmp_path / "start.safetensors")
    net, _ = train(data, cfg, TrainConfig(steps=0, seed=0), tmp_path / "a", progress=False, init=tmp_path / "start.safetensors")
    fresh, _ = train(data, cfg, TrainConfig(steps=0, seed=0), tmp_path / "b", progress=False)
    weights = [k for k, v in start.state_dict().items() if v.dim() == 2 and v.abs().sum() > 0]
    for k in weights:
        assert torch.allclose(net.state_dict()[k], start.state_dict()[k], atol=2e-3), k  # (checkpoints are fp16)
    assert not any(torch.allclose(fresh.state_dict()[k], start.state_dict()[k], atol=2e-3) for k in weights)
    other = PolicyConfig(image_size=16, obs_size=(32, 32), patch_size=4, adapter=False)
    with pytest.raises(ConfigError, match="another configuration"):
        train(data, other, TrainConfig(steps=1), tmp_path / "c", progress=False, init=tmp_path / "start.safetensors")


def test_another_robots_expert_views_are_its_camera_as_the_policy_gets_it_and_are_kept_apart(tmp_path):
    from mgnav.embodiment import DEFAULT, PRESETS
    from mgnav.lab.sim_expert import WorldExpert
    from mgnav.lab.training import delivered_camera

    cfg = PolicyConfig()
    assert delivered_camera(DEFAULT.name, cfg.obs_size) == ""  # the built-in robot's data is what it always was
    camera = delivered_camera("habitat-hm3d-iin", cfg.obs_size)
    view = json.loads(camera)
    hm3d = PRESETS["habitat-hm3d-iin"]
    assert (view["rgb_width"], view["rgb_height"]) == cfg.obs_size[::-1]  # its portrait frame cut square
    assert view["rgb_hfov"] == hm3d.rgb_hfov and view["sensor_height"] == hm3d.sensor_height
    world = WorldExpert.from_seed(3, embodiment=hm3d.replace(rgb_width=64, rgb_height=64, depth_width=64,
                                                             depth_height=64))
    try:
        rgb, depth = world.render(*world.random_free_point(np.random.default_rng(0)), 0.0)
        assert rgb.shape == (64, 64, 3) and depth.min() >= hm3d.min_depth and depth.max() <= hm3d.max_depth
    finally:
        world.close()
    write_shard(shard_path(tmp_path, 0), generate_scene_samples(SquareRoom(), 0, CFG), CFG)
    with pytest.raises(ConfigError, match="another expert-data configuration"):
        load_shards(tmp_path, range(0, 1), ExpertDataConfig(horizon=6, image_size=16, samples_per_scene=12,
                                                            critic_candidates=3, camera=camera))


def test_displacements_invert_cumsum():
    traj = torch.randn(3, 6, 2)
    np.testing.assert_allclose(torch.cumsum(displacements(traj, 0.25) * 0.25, dim=1).numpy(), traj.numpy(), atol=1e-5)


def test_scene_range_rejects_evaluation_seeds():
    assert parse_range("3-5") == [3, 4, 5]
    with pytest.raises(ConfigError, match="0-999"):
        parse_range("990-1004")
    with pytest.raises(ConfigError, match="bad scene seed range"):
        parse_range("x")


class PairGeometry:
    """Stand-in for GeometryModel.pooled_tokens: (B, 4, 8) tokens that depend on both images."""

    def __init__(self) -> None:
        self.pairs = 0

    def pooled_tokens(self, obs, goal):
        self.pairs += obs.shape[0]
        feats = torch.cat([obs.mean((2, 3)), goal.mean((2, 3)), (obs - goal).abs().mean((2, 3))[:, :2]], 1)
        return feats[:, None, :].expand(-1, 4, -1).contiguous()


def test_geometry_tokens_are_cached_and_train_the_adapter(tmp_path):
    from mgnav.lab.train_policy import attach_geometry

    data = generate_scene_samples(SquareRoom(), 0, ExpertDataConfig(horizon=6, image_size=16, samples_per_scene=16, critic_candidates=3))
    geo = PairGeometry()
    attach_geometry(data, geo, tmp_path / "geo.npy", batch=4)
    n_image = int((data["mode"] == IMAGE).sum())
    assert geo.pairs == n_image and data["geometry"].shape == (16, 4, 8)
    assert not data["geometry"][data["mode"] == POINT].any() and data["geometry"][data["mode"] == IMAGE].any()
    again = {k: v for k, v in data.items() if k != "geometry"}
    attach_geometry(again, geo, tmp_path / "geo.npy")
    assert geo.pairs == n_image  # read from the cache, not recomputed
    cfg = PolicyConfig(image_size=16, obs_size=(32, 32), token_dim=32, heads=2, depth=1, backbone_dim=16,
                       patch_size=4, former_heads=2, former_layers=1, former_ff=32, queries_per_frame=4,
                       horizon=6, geometry_tokens=4, geometry_dim=8)
    net0 = NavDPNetwork(cfg)
    before = net0.adapter.mlp[1].weight.detach().clone()
    torch.manual_seed(0)
    net, _ = train(data, cfg, TrainConfig(steps=3, batch=8, lr=1e-2, adapter_dropout=0.0, save_every=3), tmp_path, progress=False)
    assert not torch.allclose(net.adapter.mlp[1].weight, before)  # gradients reached the adapter


def test_stop_threshold_calibration_prefers_precise_stops(tmp_path):
    from mgnav.policy import save_checkpoint
    from mgnav.policy.navpolicy import calibrated_stop_threshold
    from mgnav.lab.train_policy import calibrate_stop_threshold

    rng = np.random.default_rng(0)
    labels = rng.random(400) < 0.3
    probs = np.clip(np.where(labels, 0.75, 0.45) + rng.normal(0, 0.12, 400), 0, 1)  # positives score higher
    t, stats = calibrate_stop_threshold(probs, labels, precision=0.9)
    assert 0.5 < t < 0.95 and stats["precision"] >= 0.9
    assert calibrate_stop_threshold(probs, labels, precision=0.5)[0] <= t
    cfg = PolicyConfig(image_size=16, obs_size=(32, 32), token_dim=32, heads=2, depth=1, backbone_dim=16,
                       patch_size=4, former_heads=2, former_layers=1, former_ff=32, queries_per_frame=4, horizon=6)
    path = save_checkpoint(NavDPNetwork(cfg), tmp_path / "p.safetensors",
                           extra={"stop_calibration": {"no-adapter": stats}})
    assert calibrated_stop_threshold(path, adapter=False) == stats["threshold"]
    assert calibrated_stop_threshold(path, adapter=True) == 0.5  # not calibrated: the default
