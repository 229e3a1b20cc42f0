"""The policy network, its sampler and the run-time wrapper on synthetic inputs (no simulator needed)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from mgnav.errors import CheckpointError, ConfigError, InvalidInputError
from mgnav.policy import NavDPNetwork, NavPolicy, PolicyConfig, load_network, load_policy, save_checkpoint
from mgnav.policy.diffusion import DiffusionSampler

torch.set_num_threads(1)

TINY = PolicyConfig(
    image_size=32, obs_size=(32, 32), token_dim=32, heads=2, depth=1, backbone_dim=16, patch_size=8,
    former_heads=2, former_layers=1, former_ff=32, queries_per_frame=4, horizon=6, geometry_tokens=4,
    geometry_dim=8, memory_size=2,
)


class FakeGeometry:
    """Stand-in for GeometryModel.pooled_tokens with the tiny config's sizes; records its inputs."""

    def __init__(self) -> None:
        self.calls = 0

    def pooled_tokens(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        self.calls += 1
        assert obs.shape == goal.shape and obs.dtype == torch.float32
        return torch.cat([obs.mean((2, 3)), goal.mean((2, 3)), obs.std((2, 3)), goal.std((2, 3))], 1)[:, None, :6].expand(-1, 4, -1).repeat(1, 1, 2)[:, :, :8]


def obs(seed: int = 0):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 255, (32, 32, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 4.0, (32, 32, 1)).astype(np.float32)
    return rgb, depth


def make_policy(**kw) -> NavPolicy:
    torch.manual_seed(0)
    return NavPolicy(NavDPNetwork(TINY), geometry=FakeGeometry(), samples=5, **kw)


def test_pointgoal_step_shapes_and_determinism_after_reset():
    policy = make_policy()
    rgb, depth = obs()
    a = policy.pointgoal(rgb, depth, np.array([2.0, -0.5]))
    assert a.waypoints.shape == (6, 2) and a.samples.shape == (5, 6, 2) and a.scores.shape == (5,)
    assert np.isfinite(a.samples).all() and a.stop is False
    assert any(np.array_equal(a.waypoints, s) for s in a.samples)
    policy.reset()
    b = policy.pointgoal(rgb, depth, np.array([2.0, -0.5]))
    np.testing.assert_array_equal(a.samples, b.samples)
    c = policy.pointgoal(rgb, depth, np.array([2.0, -0.5]))  # queue advanced, noise advanced
    assert not np.array_equal(b.samples, c.samples)


def test_each_mode_draws_its_own_number_of_samples():
    torch.manual_seed(0)
    policy = NavPolicy(NavDPNetwork(TINY), geometry=FakeGeometry(), samples=(3, 5))
    rgb, depth = obs()
    assert policy.pointgoal(rgb, depth, np.array([2.0, -0.5])).samples.shape[0] == 3
    assert policy.imagegoal(rgb, depth, obs(1)[0]).samples.shape[0] == 5
    assert policy.nogoal(rgb, depth).samples.shape[0] == 5
    assert make_policy().samples == (5, 5)  # one count serves every mode
    for bad in (0, (3,), (3, 0), (3, 2.5)):
        with pytest.raises(InvalidInputError, match="samples must be an int >= 1 or"):
            NavPolicy(policy.network, geometry=FakeGeometry(), samples=bad)


def test_imagegoal_runs_geometry_and_reports_stop_probability():
    policy = make_policy()
    rgb, depth = obs()
    step = policy.imagegoal(rgb, depth, obs(1)[0])
    assert policy.geometry.calls == 1
    assert step.stop_prob is not None and 0.0 < step.stop_prob < 1.0
    policy.stop_threshold = -1.0  # any probability crosses it; two consecutive matches are needed
    assert policy.imagegoal(rgb, depth, rgb).stop is False
    assert policy.imagegoal(rgb, depth, rgb).stop is True
    policy.reset()
    assert policy.imagegoal(rgb, depth, rgb).stop is False  # reset forgets the matches
    policy.stop_threshold = 2.0
    assert policy.imagegoal(rgb, depth, rgb).stop is False
    no_adapter = NavPolicy(policy.network, geometry=FakeGeometry(), use_adapter=False, samples=3)
    no_adapter.imagegoal(rgb, depth, rgb)
    assert no_adapter.geometry.calls == 0


def test_adapter_tokens_change_the_condition():
    torch.manual_seed(0)
    net = NavDPNetwork(TINY).eval()
    mem = torch.randn(1, TINY.n_queries, 32)
    goal = torch.randn(1, 32)
    geo = torch.randn(1, 4, 8)
    with_geo = net.condition(mem, goal, geo)
    without = net.condition(mem, goal, None)
    assert with_geo.shape == (1, 3 + TINY.n_queries + 4, 32)
    assert torch.equal(with_geo[:, :-4], without[:, :-4]) and not torch.allclose(with_geo[:, -4:], without[:, -4:])
    masked = net.condition(mem, goal, geo, torch.tensor([False]))
    assert torch.allclose(masked, without)
    no_adapter = NavDPNetwork(dataclasses.replace(TINY, adapter=False))
    assert no_adapter.condition(mem, goal, None).shape[1] == 3 + TINY.n_queries


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda p, r, d: p.pointgoal(r, d, np.array([1.0, 2.0, 3.0])), "goal_fl must be \\(2,\\)"),
        (lambda p, r, d: p.pointgoal(r, d, np.array([np.nan, 0.0])), "finite"),
        (lambda p, r, d: p.pointgoal(r[:16], d, np.array([1.0, 0.0])), "32x32"),
        (lambda p, r, d: p.pointgoal(r.astype(np.float32), d, np.array([1.0, 0.0])), "uint8"),
        (lambda p, r, d: p.pointgoal(r, np.where(d > 1, np.inf, d), np.array([1.0, 0.0])), "NaN or infinite"),
        (lambda p, r, d: p.pointgoal(r, d[..., 0].astype(np.int32), np.array([1.0, 0.0])), "float"),
        (lambda p, r, d: p.imagegoal(r, d, r[:, :8]), "goal_rgb"),
    ],
)
def test_bad_inputs_raise_named_errors(call, match):
    policy = make_policy()
    rgb, depth = obs()
    with pytest.raises(InvalidInputError, match=match):
        call(policy, rgb, depth)


def test_checkpoint_round_trip_and_config_mismatch(tmp_path):
    torch.manual_seed(0)
    net = NavDPNetwork(TINY)
    path = save_checkpoint(net, tmp_path / "p.safetensors", half=False)
    again = load_network(path, expect=TINY)
    for (k, a), (_, b) in zip(net.state_dict().items(), again.state_dict().items()):
        assert torch.equal(a, b), k
    with pytest.raises(CheckpointError, match="horizon"):
        load_network(path, expect=dataclasses.replace(TINY, horizon=7))
    (tmp_path / "bad.safetensors").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="cannot read policy checkpoint"):
        load_network(tmp_path / "bad.safetensors")
    with pytest.raises(CheckpointError, match="without an adapter"):
        no_adapter = save_checkpoint(NavDPNetwork(dataclasses.replace(TINY, adapter=False)), tmp_path / "n.safetensors")
        load_policy(no_adapter, adapter=True)
    with pytest.raises(CheckpointError, match="no policy checkpoint"):
        load_policy(tmp_path / "missing.safetensors")
    # An adapter trained without geometry tokens is refused unless geometry is given or the adapter is off.
    with pytest.raises(CheckpointError, match="trained without geometry"):
        load_policy(path, adapter=True)
    assert load_policy(path, adapter=False).use_adapter is False
    assert load_policy(path, adapter=True, geometry=FakeGeometry()).use_adapter is True


def test_config_validation_names_the_value():
    with pytest.raises(ConfigError, match="backbone"):
        PolicyConfig(backbone="resnet")
    with pytest.raises(ConfigError, match="patch_size"):
        PolicyConfig(image_size=60, patch_size=8)
    with pytest.raises(ConfigError, match="unknown"):
        PolicyConfig.from_dict({"width": 3})


def test_ddpm_step_matches_diffusers_posterior():
    diffusers = pytest.importorskip("diffusers.schedulers.scheduling_ddpm")
    ref = diffusers.DDPMScheduler(
        num_train_timesteps=10, beta_schedule="squaredcos_cap_v2", clip_sample=True, clip_sample_range=2.0,
        prediction_type="epsilon", variance_type="fixed_small",
    )
    ours = DiffusionSampler(steps=10, clip=2.0)
    np.testing.assert_allclose(ours.alphas_cumprod.numpy(), ref.alphas_cumprod.numpy(), rtol=1e-4)
    x = torch.randn(3, 6, 2)
    eps = torch.randn(3, 6, 2)
    ref.set_timesteps(10)
    for t in (9, 4, 0):  # t = 0 is deterministic in both; the others compare means with noise set to zero
        g1 = torch.Generator().manual_seed(1)
        g2 = torch.Generator().manual_seed(1)
        a = ours.ddpm_step(eps, t, x, g1)
        b = ref.step(eps, t, x, generator=g2).prev_sample
        np.testing.assert_allclose(a.numpy(), b.numpy(), atol=1e-4)


def test_sampler_denoises_towards_a_known_clean_sample():
    """With the exact noise oracle for a point mass at x0, DDPM and DDIM both land on x0."""
    target = torch.tensor([[1.0, 0.0], [1.0, 0.5]])
    for method in ("ddpm", "ddim"):
        s = DiffusionSampler(steps=10, method=method)

        def oracle(x, t):
            abar = s.alphas_cumprod[t].float().view(-1, 1, 1)
            return (x - abar.sqrt() * target) / (1 - abar).sqrt()

        out = s.sample(oracle, (4, 2, 2), generator=torch.Generator().manual_seed(0), inference_steps=4)
        np.testing.assert_allclose(out.numpy(), target.expand(4, -1, -1).numpy(), atol=1e-3)


def test_denoise_steps_sample_with_fewer_ddim_passes():
    """`denoise_steps` runs that many denoiser passes (DDIM), on the fast path and the reference alike."""
    trained = TINY.diffusion_steps
    for runtime in ("torch", "reference"):  # (the onnx graph's loop is test_policy_fast's)
        policy = make_policy(denoise_steps=2, runtime=runtime)
        passes = []
        sample = policy.sampler.sample

        def counted(denoiser, *a, **k):
            return sample(lambda x, t: passes.append(int(t[0])) or denoiser(x, t), *a, **k)

        policy.sampler.sample = counted
        rgb, depth = obs()
        step = policy.pointgoal(rgb, depth, np.array([2.0, -0.5]))
        assert passes == [trained - 1, 0] and np.isfinite(step.samples).all()
    ddpm = make_policy()
    assert ddpm.sampler.method == "ddpm" and ddpm.denoise_steps is None
    with pytest.raises(InvalidInputError, match=rf"denoise_steps must be within \[1, {trained}\].*got {trained + 1}"):
        make_policy(denoise_steps=trained + 1)
