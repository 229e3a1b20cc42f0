"""Few-step DDPM / DDIM over trajectories, epsilon prediction, the squared-cosine schedule NavDP trains with.

Written here rather than taken from diffusers so the policy has no heavy import on its hot path; the test suite
checks the posterior step against diffusers' DDPMScheduler when that is installed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from mgnav.errors import ConfigError

Denoiser = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]  # (x_t, t) -> predicted noise


def squaredcos_betas(steps: int, max_beta: float = 0.999) -> torch.Tensor:
    """Betas of the cosine schedule (Nichol & Dhariwal), as diffusers' 'squaredcos_cap_v2'."""

    def alpha_bar(t: float) -> float:
        return math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2

    betas = [min(1 - alpha_bar((i + 1) / steps) / alpha_bar(i / steps), max_beta) for i in range(steps)]
    return torch.tensor(betas, dtype=torch.float64)


@dataclass
class DiffusionSampler:
    """`steps` training steps; `sample` runs all of them (DDPM) or a subset (DDIM, eta 0)."""

    steps: int = 10
    clip: float = 2.0  # clip of the predicted clean sample, in displacement units (one unit = one expert step)
    method: str = "ddpm"

    def __post_init__(self) -> None:
        if self.steps < 1:
            raise ConfigError(f"diffusion steps must be >= 1, got {self.steps}")
        if self.method not in ("ddpm", "ddim"):
            raise ConfigError(f"sampler method must be 'ddpm' or 'ddim', got {self.method!r}")
        betas = squaredcos_betas(self.steps)
        self.betas = betas
        self.alphas = 1.0 - betas
        self.alphas_cumprod = torch.cumprod(self.alphas, dim=0)

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Forward process q(x_t | x_0) for integer steps t (N,)."""
        abar = self.alphas_cumprod.to(x0.device, torch.float32)[t].view(-1, *([1] * (x0.dim() - 1)))
        return abar.sqrt() * x0 + (1 - abar).sqrt() * noise

    def _clean(self, x_t: torch.Tensor, eps: torch.Tensor, abar: float) -> torch.Tensor:
        x0 = (x_t - math.sqrt(1 - abar) * eps) / math.sqrt(abar)
        return x0.clamp(-self.clip, self.clip)

    def ddpm_step(
        self, eps: torch.Tensor, t: int, x_t: torch.Tensor, generator: torch.Generator | None = None,
        noise: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """One ancestral step x_t -> x_{t-1} (posterior mean + variance 'fixed_small'); its noise is drawn from
        `generator`, or given (`draws` says how many a sampling loop takes)."""
        abar = float(self.alphas_cumprod[t])
        abar_prev = float(self.alphas_cumprod[t - 1]) if t > 0 else 1.0
        beta = float(self.betas[t])
        x0 = self._clean(x_t, eps, abar)
        mean = (math.sqrt(abar_prev) * beta / (1 - abar)) * x0 + (
            math.sqrt(float(self.alphas[t])) * (1 - abar_prev) / (1 - abar)
        ) * x_t
        if t == 0:
            return mean
        variance = max(beta * (1 - abar_prev) / (1 - abar), 1e-20)
        if noise is None:
            noise = torch.randn(x_t.shape, generator=generator, device=x_t.device, dtype=x_t.dtype)
        return mean + math.sqrt(variance) * noise

    def ddim_step(self, eps: torch.Tensor, t: int, t_prev: int, x_t: torch.Tensor) -> torch.Tensor:
        abar = float(self.alphas_cumprod[t])
        abar_prev = float(self.alphas_cumprod[t_prev]) if t_prev >= 0 else 1.0
        x0 = self._clean(x_t, eps, abar)
        eps = (x_t - math.sqrt(abar) * x0) / math.sqrt(1 - abar)
        return math.sqrt(abar_prev) * x0 + math.sqrt(1 - abar_prev) * eps

    def timesteps(self, n: int | None = None) -> list[int]:
        """Descending steps; DDIM may use fewer than `steps` evenly spaced ones."""
        if self.method == "ddpm" or n is None or n >= self.steps:
            return list(range(self.steps - 1, -1, -1))
        if n < 1:
            raise ConfigError(f"inference steps must be >= 1, got {n}")
        return sorted({round(i * (self.steps - 1) / max(n - 1, 1)) for i in range(n)}, reverse=True)

    def draws(self, inference_steps: int | None = None) -> int:
        """How many noise tensors of the sample's shape one `sample` call draws, in order: the start, then one
        per ancestral step above t = 0 (DDIM draws only the start)."""
        steps = self.timesteps(inference_steps)
        return 1 + (sum(t > 0 for t in steps) if self.method == "ddpm" else 0)

    @torch.no_grad()
    def sample(
        self,
        denoiser: Denoiser,
        shape: tuple[int, ...],
        generator: torch.Generator | None = None,
        device: torch.device | str = "cpu",
        inference_steps: int | None = None,
    ) -> torch.Tensor:
        """Draws `shape[0]` samples at once: the batch dimension is where the K trajectories live."""
        x = torch.randn(shape, generator=generator, device=device)
        steps = self.timesteps(inference_steps)
        for i, t in enumerate(steps):
            t_batch = torch.full((shape[0],), t, dtype=torch.long, device=device)
            eps = denoiser(x, t_batch)
            if self.method == "ddpm":
                x = self.ddpm_step(eps, t, x, generator)
            else:
                t_prev = steps[i + 1] if i + 1 < len(steps) else -1
                x = self.ddim_step(eps, t, t_prev, x)
        return x
