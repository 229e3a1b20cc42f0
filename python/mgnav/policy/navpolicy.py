"""`NavPolicy`: the run-time face of the network (docs/interfaces.md). It validates observations, keeps the RGB
memory queue, samples K trajectories in one batch, scores them (critic + point-goal progress, samples that hit
the depth point cloud rejected) and, in image-goal mode, decides to stop from its own goal-match head.

Checkpoints are safetensors with the `PolicyConfig` in their metadata; loading into another configuration fails.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
import torch.nn.functional as F

from mgnav.embodiment import DEFAULT, Embodiment
from mgnav.errors import CheckpointError, InvalidInputError
from mgnav.io_utils import atomic_write
from mgnav.policy.critic import SelectionConfig, depth_to_points, select_sample
from mgnav.policy.diffusion import DiffusionSampler
from mgnav.policy.fast_decoder import FastDecoder
from mgnav.policy.navdp import NavDPNetwork, PolicyConfig
from mgnav.policy.onnx_runtime import OnnxGeometry, OnnxSampling

CHECKPOINT_FORMAT = "mgnav-policy"
CHECKPOINT_VERSION = "1"
RUNTIMES = ("onnx", "torch", "reference")  # what runs the sampling loop and the critic (NavPolicy's docstring)
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent.parent / "assets" / "policy" / "policy.safetensors"


class GeometrySource(Protocol):
    """What the adapter needs from `mgnav.policy.geometry.GeometryAggregator`."""

    def pooled_tokens(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor: ...


@dataclass
class PolicyStep:
    """One policy call. `waypoints` is the chosen sample; robot frame (forward, left) metres."""

    waypoints: np.ndarray  # (W, 2)
    samples: np.ndarray  # (K, W, 2)
    scores: np.ndarray  # (K,) selection score (critic + progress; -inf where the sample hits the point cloud)
    stop: bool
    critic: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float32))  # (K,) raw critic
    colliding: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (K,)
    stop_prob: float | None = None  # goal-match probability (image-goal mode)


# --- input validation -------------------------------------------------------------------------------------------


def check_rgb(rgb: Any, size: tuple[int, int], name: str = "rgb") -> np.ndarray:
    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] != 3:
        raise InvalidInputError(f"{name} must be (H, W, 3) uint8, got shape {a.shape}")
    if tuple(a.shape[:2]) != tuple(size):
        raise InvalidInputError(f"{name} must be {size[0]}x{size[1]} pixels, got {a.shape[0]}x{a.shape[1]}")
    if a.dtype != np.uint8:
        raise InvalidInputError(f"{name} must be uint8, got {a.dtype}")
    return a


def check_depth(depth: Any, size: tuple[int, int]) -> np.ndarray:
    d = np.asarray(depth)
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[..., 0]
    if d.ndim != 2 or tuple(d.shape) != tuple(size):
        raise InvalidInputError(f"depth must be ({size[0]}, {size[1]}, 1) metres, got shape {np.shape(depth)}")
    if not np.issubdtype(d.dtype, np.floating):
        raise InvalidInputError(f"depth must be float metres, got {d.dtype}")
    if not np.isfinite(d).all():
        raise InvalidInputError(f"depth contains {int((~np.isfinite(d)).sum())} NaN or infinite pixels")
    return d.astype(np.float32)


def check_point_goal(goal_fl: Any) -> np.ndarray:
    g = np.asarray(goal_fl, dtype=np.float64)
    if g.shape != (2,):
        raise InvalidInputError(f"goal_fl must be (2,) (forward, left) metres, got shape {g.shape}")
    if not np.isfinite(g).all():
        raise InvalidInputError(f"goal_fl must be finite, got {g.tolist()}")
    return g.astype(np.float32)


def rgb_tensor(rgb: np.ndarray, size: int) -> torch.Tensor:
    """uint8 (H,W,3) or (B,H,W,3) -> float (B,3,size,size) in [0,1], area-resized (what training sees too)."""
    t = torch.from_numpy(np.ascontiguousarray(rgb))
    if t.dim() == 3:
        t = t[None]
    t = t.permute(0, 3, 1, 2).float() / 255.0
    return t if t.shape[-1] == size else F.interpolate(t, size=(size, size), mode="area")


def depth_tensor(depth: np.ndarray, size: int) -> torch.Tensor:
    """float (H,W) or (B,H,W) metres -> (B,1,size,size); min-pooled so thin obstacles survive the resize."""
    t = torch.from_numpy(np.ascontiguousarray(depth, dtype=np.float32))
    if t.dim() == 2:
        t = t[None]
    t = t[:, None]
    if t.shape[-1] != size:
        t = -F.adaptive_max_pool2d(-t, (size, size))
    return t


def geometry_tokens(geometry: GeometrySource, rgb: np.ndarray, goal: np.ndarray, device: Any = "cpu") -> torch.Tensor:
    """Pooled geometry tokens of uint8 (H,W,3) or (B,H,W,3) observation and goal images, at the geometry
    model's own resolution (the same call in training and at run time)."""
    size = getattr(getattr(geometry, "config", None), "image_size", None) or np.shape(rgb)[-2]
    return geometry.pooled_tokens(rgb_tensor(rgb, size).to(device), rgb_tensor(goal, size).to(device))


# --- the policy -------------------------------------------------------------------------------------------------


class NavPolicy:
    """Point-goal and image-goal modes of one network (paper eq. 1)."""

    def __init__(
        self,
        network: NavDPNetwork,
        geometry: GeometrySource | None = None,
        use_adapter: bool = True,
        samples: int | tuple[int, int] = (8, 16),
        stop_threshold: float = 0.5,
        seed: int = 0,
        selection: SelectionConfig = SelectionConfig(),
        device: str = "cpu",
        check_collisions: bool = True,
        batch_samples: bool = True,
        stop_patience: int = 2,  # validated on held-out training scenes 916-925: 1 -> 23%, 2 -> 43%, 3 -> 37% SR
        runtime: str | None = None,
        denoise_steps: int | None = None,
    ) -> None:
        """`runtime` runs the sampling loop and the critic: "onnx" (the default on the CPU) as one ONNX
        Runtime graph of `FastDecoder`'s arithmetic (`policy.onnx_runtime`; the geometry model's pooled tokens
        too, when it is a torch module), "torch" (the default elsewhere) with `FastDecoder` in PyTorch,
        "reference" through the network's modules (what the benchmarks measure against); all three give the
        same numbers, the onnx graph to float rounding.
        `denoise_steps` (default: all the network's training steps, ancestral DDPM as trained) samples with
        that many deterministic DDIM steps instead: fewer denoiser passes a call, other trajectories.
        `samples` is K, the trajectories drawn a call: one count for every mode, or (point-goal, image-goal)
        counts (no-goal mode takes the image-goal count). A hop toward a given point needs fewer, since the
        progress term ranks them (docs/speed.md)."""
        counts = (samples, samples) if isinstance(samples, int) else tuple(samples)
        if len(counts) != 2 or not all(isinstance(k, int) and k >= 1 for k in counts):
            raise InvalidInputError(f"samples must be an int >= 1 or (point-goal, image-goal) ints >= 1, got {samples!r}")
        trained = network.config.diffusion_steps
        if denoise_steps is not None and not 1 <= denoise_steps <= trained:
            raise InvalidInputError(f"denoise_steps must be within [1, {trained}] (the policy's training steps), "
                                    f"got {denoise_steps}")
        if use_adapter and network.adapter is None:
            raise CheckpointError("adapter=True asked, but this policy checkpoint was built without an adapter")
        self.network = network.to(device).eval()
        self.config = network.config
        self.geometry = geometry
        self.use_adapter = use_adapter
        self.samples = counts  # (point-goal K, image-goal K)
        self.stop_threshold = stop_threshold
        self.seed = seed
        self.selection = selection
        self.device = torch.device(device)
        self.check_collisions = check_collisions
        self.batch_samples = batch_samples
        # Stop only after this many consecutive goal-match calls: one false match no longer ends an episode.
        self.stop_patience = stop_patience
        self.embodiment = DEFAULT  # the robot whose frames arrive; the agent sets its own
        self._matches = 0
        self.denoise_steps = denoise_steps
        self.sampler = DiffusionSampler(trained, method="ddpm" if denoise_steps is None else "ddim")
        runtime = runtime or ("onnx" if self.device.type == "cpu" else "torch")
        if runtime not in RUNTIMES:
            raise InvalidInputError(f"runtime must be one of {', '.join(RUNTIMES)}, got {runtime!r}")
        if runtime == "onnx" and self.device.type != "cpu":
            raise InvalidInputError(f"runtime 'onnx' runs on the CPU; device {device!r} takes runtime 'torch'")
        self.runtime = runtime
        self.fast = FastDecoder(self.network)
        self.onnx = OnnxSampling(self.fast, self.sampler, denoise_steps) if runtime == "onnx" else None
        self._onnx_geometry: OnnxGeometry | None = None  # the adapter's geometry tokens on the same runtime
        self._queue: torch.Tensor | None = None
        self._generator = torch.Generator(device=self.device)
        self.reset()

    def set_embodiment(self, e: Embodiment) -> None:
        """Serve robot `e`: its camera back-projects the collision check's points, its body is checked."""
        self.embodiment = e
        if (self.selection.collision_radius, self.selection.collision_height) != (e.radius, e.height):
            self.selection = dataclasses.replace(self.selection, collision_radius=e.radius, collision_height=e.height)

    def reset(self) -> None:
        """New episode: empty memory queue, sampler noise restarted from the seed (episodes are repeatable)."""
        self._queue = None
        self._matches = 0
        self._generator.manual_seed(self.seed)

    # --- public modes ---

    @torch.inference_mode()
    def pointgoal(self, rgb: Any, depth: Any, goal_fl: Any) -> PolicyStep:
        rgb_a, depth_a = self._check_obs(rgb, depth)
        goal = check_point_goal(goal_fl)
        rgb_t, memory = self._observe(rgb_a, depth_a)
        goal_token = self.network.point_goal_token(torch.from_numpy(goal)[None].to(self.device))
        cond = self.network.condition(memory, goal_token, None)
        return self._act(cond, depth_a, goal, stop_prob=None, k=self.samples[0])

    @torch.inference_mode()
    def imagegoal(self, rgb: Any, depth: Any, goal_rgb: Any) -> PolicyStep:
        rgb_a, depth_a = self._check_obs(rgb, depth)
        goal_a = check_rgb(goal_rgb, self.config.obs_size, "goal_rgb")
        rgb_t, memory = self._observe(rgb_a, depth_a)
        goal_t = rgb_tensor(goal_a, self.config.image_size).to(self.device)
        goal_token = self.network.image_goal_token(goal_t, rgb_t)
        cond = self.network.condition(memory, goal_token, self._geometry_tokens(rgb_a, goal_a))
        stop_prob = None
        if self.network.stop is not None:
            stop_prob = float(torch.sigmoid(self.network.predict_stop(cond))[0])
        return self._act(cond, depth_a, None, stop_prob, k=self.samples[1])

    @torch.inference_mode()
    def nogoal(self, rgb: Any, depth: Any) -> PolicyStep:
        """Exploration: the learned no-goal token (NavDP's third mode)."""
        rgb_a, depth_a = self._check_obs(rgb, depth)
        _, memory = self._observe(rgb_a, depth_a)
        cond = self.network.condition(memory, self.network.no_goal_token(1), None)
        return self._act(cond, depth_a, None, None, k=self.samples[1])

    # --- internals ---

    def _check_obs(self, rgb: Any, depth: Any) -> tuple[np.ndarray, np.ndarray]:
        return check_rgb(rgb, self.config.obs_size), check_depth(depth, self.config.obs_size)

    def _observe(self, rgb: np.ndarray, depth: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Push the frame's RGB tokens into the memory queue; return the resized RGB and the memory tokens."""
        s = self.config.image_size
        rgb_t = rgb_tensor(rgb, s).to(self.device)
        tokens = self.network.rgbd_encoder.rgb_tokens(rgb_t)  # (1, P, d)
        if self._queue is None:
            blank = self.network.rgbd_encoder.rgb_tokens(torch.zeros_like(rgb_t))
            self._queue = blank[:, None].repeat(1, self.config.memory_size, 1, 1)
        self._queue = torch.cat([self._queue[:, 1:], tokens[:, None]], dim=1)
        memory = self.network.memory_tokens(self._queue, depth_tensor(depth, s).to(self.device))
        return rgb_t, memory

    def _geometry_tokens(self, rgb: np.ndarray, goal: np.ndarray) -> torch.Tensor | None:
        if not self.use_adapter:
            return None
        if self.geometry is None:
            from mgnav.policy.geometry import load_geometry

            self.geometry = load_geometry()
        geometry = self.geometry
        if self.runtime == "onnx" and isinstance(geometry, torch.nn.Module):
            if self._onnx_geometry is None or self._onnx_geometry.model is not geometry:
                self._onnx_geometry = OnnxGeometry(geometry)
            geometry = self._onnx_geometry
        tokens = geometry_tokens(geometry, rgb, goal, self.device)
        expected = (1, self.config.geometry_tokens, self.config.geometry_dim)
        if tuple(tokens.shape) != expected:
            raise CheckpointError(
                f"geometry model gives pooled tokens of shape {tuple(tokens.shape)}, the policy's adapter "
                f"expects {expected}; load the geometry checkpoint the policy was trained with"
            )
        return tokens.float()

    def _sample_reference(self, cond: torch.Tensor, k: int) -> tuple[torch.Tensor, np.ndarray]:
        """The K samples and their critic scores through the network's modules (unbatched: one at a time)."""
        c = self.config
        groups = [k] if self.batch_samples else [1] * k  # unbatched: the benchmark's baseline
        x0_parts, critic_parts = [], []
        for n in groups:
            cond_n = cond.expand(n, -1, -1)
            x0 = self.sampler.sample(
                lambda x, t: self.network.predict_noise(x, t, cond_n),
                (n, c.horizon, c.waypoint_dim),
                generator=self._generator,
                device=self.device,
                inference_steps=self.denoise_steps,
            )
            x0_parts.append(x0)
            critic_parts.append(self.network.predict_critic(x0, cond_n))
        return torch.cat(x0_parts), torch.cat(critic_parts).cpu().numpy()

    def _act(self, cond: torch.Tensor, depth: np.ndarray, goal: np.ndarray | None, stop_prob: float | None,
             k: int) -> PolicyStep:
        c = self.config
        if self.runtime == "onnx" and self.batch_samples:
            x0, critic = self.onnx.sample(cond, k, self._generator)
        elif self.runtime == "torch" and self.batch_samples:
            x0 = self.sampler.sample(self.fast.denoiser(cond), (k, c.horizon, c.waypoint_dim),
                                     generator=self._generator, device=self.device, inference_steps=self.denoise_steps)
            critic = self.fast.critic(x0, cond).cpu().numpy()
        else:
            x0, critic = self._sample_reference(cond, k)
        samples = (torch.cumsum(x0 * c.step_scale, dim=1)[..., :2]).cpu().numpy().astype(np.float32)
        e = self.embodiment  # the view of the frames the agent hands in (agent.frames.FramePrep.view): their true hfov
        points = (depth_to_points(depth, hfov_deg=e.depth_hfov, camera_height=e.sensor_height,
                                  max_height=e.height + 0.1) if self.check_collisions else None)
        best, scores, colliding = select_sample(samples, critic, points, goal, self.selection)
        if stop_prob is not None:
            self._matches = self._matches + 1 if stop_prob > self.stop_threshold else 0
        stop = stop_prob is not None and self._matches >= self.stop_patience
        return PolicyStep(
            waypoints=samples[best],
            samples=samples,
            scores=scores.astype(np.float32),
            stop=bool(stop),
            critic=critic.astype(np.float32),
            colliding=colliding,
            stop_prob=stop_prob,
        )


# --- checkpoints ------------------------------------------------------------------------------------------------


def save_checkpoint(network: NavDPNetwork, path: str | Path, extra: dict[str, Any] | None = None, half: bool = True) -> Path:
    """Atomic safetensors write; fp16 by default (the shipped weights), the config in the metadata."""
    from safetensors.torch import save_file

    tensors = {}
    for name, value in network.state_dict().items():
        v = value.detach().cpu().contiguous()
        tensors[name] = v.half() if half and v.is_floating_point() else v
    metadata = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "config": json.dumps(network.config.to_dict()),
        **{k: json.dumps(v) for k, v in (extra or {}).items()},
    }
    return atomic_write(path, lambda p: save_file(tensors, str(p), metadata=metadata))


def file_digest(path: str | Path) -> str:
    """The first 16 hex digits of a file's sha256: how a policy checkpoint names the geometry it was trained on."""
    from mgnav.io_utils import file_digest as digest

    return digest(path, 16)


def read_checkpoint(path: str | Path) -> tuple[PolicyConfig, dict[str, torch.Tensor], dict[str, str]]:
    from mgnav.perception.weights_file import read_safetensors

    path = Path(path)
    if path.is_dir():  # a `mgnav train policy` run folder
        path = path / "model.safetensors"
    if not path.is_file():
        raise CheckpointError(f"no policy checkpoint at {path}; train one with `mgnav train policy`")
    metadata, tensors = read_safetensors(path, "policy")
    if metadata.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not an MG-Nav policy checkpoint (format {metadata.get('format')!r})")
    if metadata.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"{path} has checkpoint version {metadata.get('version')!r}, expected {CHECKPOINT_VERSION}")
    config = PolicyConfig.from_dict(json.loads(metadata["config"]))
    return config, tensors, metadata


def load_network(path: str | Path, expect: PolicyConfig | None = None) -> NavDPNetwork:
    config, tensors, _ = read_checkpoint(path)
    if expect is not None and expect != config:
        diff = {k: (v, getattr(config, k)) for k, v in expect.to_dict().items() if getattr(config, k) != v}
        raise CheckpointError(f"{path} was trained for another configuration: (expected, found) {diff}")
    network = NavDPNetwork(config)
    own = network.state_dict()
    missing = sorted(set(own) - set(tensors))
    unexpected = sorted(set(tensors) - set(own))
    if missing or unexpected:
        raise CheckpointError(f"{path}: missing keys {missing[:8]}, unexpected keys {unexpected[:8]}")
    for name, value in tensors.items():
        if tuple(value.shape) != tuple(own[name].shape):
            raise CheckpointError(f"{path}: {name} has shape {tuple(value.shape)}, expected {tuple(own[name].shape)}")
    network.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in tensors.items()})
    return network.eval()


def load_policy(
    path: str | Path | None = None,
    device: str = "cpu",
    adapter: bool = True,
    geometry: GeometrySource | None = None,
    **options: Any,
) -> NavPolicy:
    """The shipped policy (or `path`). `adapter=False` is the ablation: the geometry tokens are replaced by the
    learned 'absent' tokens the network was trained with (adapter dropout), and no geometry model is run."""
    path = Path(path or DEFAULT_CHECKPOINT)
    network = load_network(path)
    if "stop_threshold" not in options:
        options["stop_threshold"] = calibrated_stop_threshold(path, adapter)
    if adapter and geometry is None and network.adapter is not None:
        geometry = _matching_geometry(path, device)
    return NavPolicy(network, geometry=geometry, use_adapter=adapter, device=device, **options)


def calibrated_stop_threshold(path: str | Path, adapter: bool, default: float = 0.5) -> float:
    """The goal-match threshold `mgnav train policy` calibrated on held-out training scenes (per variant)."""
    _, _, metadata = read_checkpoint(path)
    calibration = json.loads(metadata.get("stop_calibration", "{}"))
    entry = calibration.get("adapter" if adapter else "no-adapter")
    return float(entry["threshold"]) if entry else default


def trained_geometry(path: str | Path) -> str | None:
    """'<file>:<sha256 prefix>' of the geometry model whose tokens the adapter was trained on (None: none)."""
    _, _, metadata = read_checkpoint(path)
    train = json.loads(metadata.get("train", "{}"))
    return train.get("geometry")


def _matching_geometry(path: Path, device: str) -> GeometrySource:
    """The shipped geometry model, refused when it is not the one the adapter was trained with."""
    from mgnav.policy.geometry import load_geometry
    from mgnav.policy.vggt_loading import SHIPPED_DIR, WEIGHTS_NAME

    recorded = trained_geometry(path)
    if recorded is None:
        raise CheckpointError(
            f"{path} was trained without geometry tokens, so its adapter is untrained: load it with adapter=False"
        )
    shipped = SHIPPED_DIR / WEIGHTS_NAME
    digest = file_digest(shipped) if shipped.is_file() else None
    if digest is not None and not recorded.endswith(f":{digest}"):
        raise CheckpointError(
            f"{path}'s adapter was trained on geometry {recorded}, but the shipped geometry is {shipped.name}:{digest}; "
            "retrain the policy (`mgnav train policy`) or pass geometry= the model it was trained with"
        )
    return load_geometry(device=device).eval()
