"""The policy's sampling loop on ONNX Runtime (`mgnav.onnx_session`): the K-sample denoising of one call (every
step, the noise given) and the critic of its result as one graph, run in one call.

At the policy's size (K x 8 waypoints, width 96, two layers) a denoising step is a few dozen small operations,
and PyTorch's dispatch costs more than their arithmetic (on the 2-core box, K = 8: 7.7 -> 4.0 ms a call;
docs/speed.md). The graph is traced from `FastDecoder`, the same arithmetic, so samples and scores agree with
it to float rounding (~1e-6); the noise is drawn by the policy's own generator in `DiffusionSampler.sample`'s
order, so the random stream is the same too.

A graph is built per (K, condition rows), once, at the first call of that shape (about a second), and holds
the weights of that moment: a policy whose weights change afterwards needs a new `NavPolicy`. The geometry
model's pooled tokens, the other large cost of an image-goal call, run the same way (`OnnxGeometry`).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from mgnav.onnx_session import ort_session, require_onnxruntime
from mgnav.policy.diffusion import DiffusionSampler
from mgnav.policy.fast_decoder import FastDecoder


class _PooledTokens(nn.Module):
    """A geometry model's `pooled_tokens` as the module's forward, for tracing."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return self.model.pooled_tokens(obs, goal)


class OnnxGeometry:
    """A geometry model's `pooled_tokens(obs, goal)` (what the adapter reads) as an ONNX Runtime graph per input
    shape; the model's other uses stay in PyTorch. On the 2-core box: 14 -> 5 ms a pair (docs/speed.md)."""

    def __init__(self, model: nn.Module) -> None:
        require_onnxruntime()  # now, not at the first call
        self.model = model
        self._sessions: dict[tuple, object] = {}

    @property
    def config(self):
        return self.model.config

    def pooled_tokens(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        obs = obs.detach().to("cpu", torch.float32).contiguous()
        goal = goal.detach().to("cpu", torch.float32).contiguous()
        threads = torch.get_num_threads()
        key = (tuple(obs.shape), tuple(goal.shape), threads)
        session = self._sessions.get(key)
        if session is None:
            session = self._sessions[key] = ort_session(self.model, lambda: _PooledTokens(self.model),
                                                     (obs, goal), ["obs", "goal"], ["tokens"], threads)
        return torch.from_numpy(session.run(None, {"obs": obs.numpy(), "goal": goal.numpy()})[0])


class _SamplingLoop(nn.Module):
    """cond (1, C, D), noise (draws, K, W, dim) -> clean samples (K, W, dim), critic scores (K,)."""

    def __init__(self, fast: FastDecoder, sampler: DiffusionSampler, inference_steps: int | None, k: int, rows: int):
        super().__init__()
        self.fast, self.sampler, self.k, self.rows = fast, sampler, k, rows
        self.steps = sampler.timesteps(inference_steps)

    def forward(self, cond: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        fast, sampler = self.fast, self.sampler
        cond_kv = [layer.kv(cond) for layer in fast.layers]
        x, drawn = noise[0], 1
        for i, t in enumerate(self.steps):
            kv = [(torch.cat([tk, ck], dim=2), torch.cat([tv, cv], dim=2))
                  for (tk, tv), (ck, cv) in zip(fast.time_kv(t, self.k, self.rows), cond_kv)]
            eps = fast._run(x, kv, True, None, fast.net.action_head)
            if sampler.method == "ddpm":
                step_noise = noise[drawn] if t > 0 else None
                drawn += t > 0
                x = sampler.ddpm_step(eps, t, x, noise=step_noise)
            else:
                x = sampler.ddim_step(eps, t, self.steps[i + 1] if i + 1 < len(self.steps) else -1, x)
        return x, fast.critic(x, cond)


class OnnxSampling:
    """`sample(cond, k, generator) -> (x0 torch (K, W, dim), critic numpy (K,))` for one network on the CPU."""

    def __init__(self, fast: FastDecoder, sampler: DiffusionSampler, inference_steps: int | None) -> None:
        require_onnxruntime()  # now, not at the first call
        self.fast, self.sampler, self.inference_steps = fast, sampler, inference_steps
        self.draws = sampler.draws(inference_steps)
        self._sessions: dict[tuple[int, int, int], object] = {}

    def _session(self, k: int, rows: int):
        threads = torch.get_num_threads()
        key = (k, rows, threads)
        session = self._sessions.get(key)
        if session is None:
            session = self._sessions[key] = self._build(k, rows, threads)
        return session

    def _build(self, k: int, rows: int, threads: int):
        net = self.fast.net
        c = net.config
        example = (torch.zeros(1, rows, c.token_dim), torch.zeros(self.draws, k, c.horizon, c.waypoint_dim))

        def loop() -> nn.Module:  # a FastDecoder of its own: the one in use holds views of weights that need grad
            return _SamplingLoop(FastDecoder(net), self.sampler, self.inference_steps, k, rows)

        return ort_session(net, loop, example, ["cond", "noise"], ["x0", "critic"], threads)

    def sample(self, cond: torch.Tensor, k: int, generator: torch.Generator) -> tuple[torch.Tensor, np.ndarray]:
        c = self.fast.net.config
        shape = (k, c.horizon, c.waypoint_dim)
        # the draws DiffusionSampler.sample makes, one by one in its order (one batched draw is another stream)
        noise = torch.stack([torch.randn(shape, generator=generator) for _ in range(self.draws)])
        cond = cond.detach().to("cpu", torch.float32).contiguous()
        x0, critic = self._session(k, cond.shape[1]).run(None, {"cond": cond.numpy(), "noise": noise.numpy()})
        return torch.from_numpy(x0), critic
