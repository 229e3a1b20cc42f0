"""The run-time forward of the policy's denoiser and critic: the same weights and the same operations as
`NavDPNetwork.predict_noise` / `predict_critic` (PyTorch's pre-norm `TransformerDecoder`), without the module
machinery, and with what does not change within one policy call computed once.

Within a call, the K samples share one condition and every denoising step shares it too; only the time token
changes. So the cross-attention keys and values of the condition are projected once, for one row, and
broadcast to the K samples; the time token's are projected once per step, for one row; the sinusoidal time
embeddings are a table. The reference path projects the condition K x steps times. Training keeps the
reference path (it needs autograd and dropout); `tests/test_policy_fast.py` holds the two together.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from mgnav.errors import InvalidInputError


class _Layer:
    """The weights of one `nn.TransformerDecoderLayer` (norm_first, GELU, batch_first), as plain tensors."""

    def __init__(self, layer: nn.TransformerDecoderLayer) -> None:
        sa, ca = layer.self_attn, layer.multihead_attn
        self.self_attn = sa
        d = sa.embed_dim
        self.heads = sa.num_heads
        self.d = d
        self.eps = (layer.norm1.eps, layer.norm2.eps, layer.norm3.eps)
        self.n1 = (layer.norm1.weight, layer.norm1.bias)
        self.n2 = (layer.norm2.weight, layer.norm2.bias)
        self.n3 = (layer.norm3.weight, layer.norm3.bias)
        self.sa_in = (sa.in_proj_weight, sa.in_proj_bias)
        self.sa_out = (sa.out_proj.weight, sa.out_proj.bias)
        w, b = ca.in_proj_weight, ca.in_proj_bias
        self.ca_q = (w[:d], b[:d])
        self.ca_kv = (w[d:], b[d:])
        self.ca_out = (ca.out_proj.weight, ca.out_proj.bias)
        self.ff1 = (layer.linear1.weight, layer.linear1.bias)
        self.ff2 = (layer.linear2.weight, layer.linear2.bias)

    def kv(self, memory: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """memory (B, S, D) -> keys and values (B, heads, S, head_dim)."""
        return self.split_kv(self.kv_rows(memory))

    def kv_rows(self, memory: torch.Tensor) -> torch.Tensor:
        return F.linear(memory, *self.ca_kv)

    def split_kv(self, kv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, S, 2D) projected rows -> keys and values (B, heads, S, head_dim)."""
        b, s, _ = kv.shape
        kv = kv.view(b, s, 2, self.heads, self.d // self.heads)
        return kv[:, :, 0].transpose(1, 2), kv[:, :, 1].transpose(1, 2)

    def forward(self, x: torch.Tensor, k: torch.Tensor, v: torch.Tensor, causal: bool,
                memory_mask: torch.Tensor | None) -> torch.Tensor:
        b, w, d = x.shape
        h, hd = self.heads, d // self.heads
        y = F.layer_norm(x, (d,), *self.n1, self.eps[0])
        if causal or torch.onnx.is_in_onnx_export():
            qkv = F.linear(y, *self.sa_in).view(b, w, 3, h, hd)
            q, ks, vs = (qkv[:, :, i].transpose(1, 2) for i in range(3))
            a = F.scaled_dot_product_attention(q, ks, vs, is_causal=causal)
            x = x + F.linear(a.transpose(1, 2).reshape(b, w, d), *self.sa_out)
        else:  # unmasked self-attention takes PyTorch's fused kernel in the reference: the module call keeps it
            # (that kernel has no ONNX form: an exported graph takes the explicit path above)
            x = x + self.self_attn(y, y, y, need_weights=False)[0]
        y = F.layer_norm(x, (d,), *self.n2, self.eps[1])
        q = F.linear(y, *self.ca_q).view(b, w, h, hd).transpose(1, 2)
        a = F.scaled_dot_product_attention(q, k.expand(b, -1, -1, -1), v.expand(b, -1, -1, -1), attn_mask=memory_mask)
        x = x + F.linear(a.transpose(1, 2).reshape(b, w, d), *self.ca_out)
        y = F.layer_norm(x, (d,), *self.n3, self.eps[2])
        return x + F.linear(F.gelu(F.linear(y, *self.ff1)), *self.ff2)


class FastDecoder:
    """Denoiser and critic of one `NavDPNetwork` for inference. Build it after the weights are loaded: it keeps
    references to them, but its time-token table is computed from them at first use (`NavPolicy` builds one
    per policy; training never goes through it)."""

    def __init__(self, network) -> None:
        self.net = network
        self.layers = [_Layer(layer) for layer in network.decoder.layers]
        self.horizon = network.config.horizon
        self._time_kv: dict[tuple[int, int], list[tuple[torch.Tensor, torch.Tensor]]] = {}
        self._masks: dict[int, torch.Tensor] = {}

    def time_kv(self, t: int, batch: int, length: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Per layer, the keys and values (1, heads, 1, head_dim) of the time token of step t: a table over the
        steps for `batch` samples and conditions of `length` rows. Each entry is projected inside a block of
        the reference's own shape (the time token first of `length + 1` rows, `batch` times, sequence-major as
        `nn.MultiheadAttention` lays it out): BLAS rounds the last bit by where a row falls in the product,
        and this keeps the reference's numbers."""
        table = self._time_kv.get((batch, length))
        if table is None:
            net = self.net
            device = net.cond_pos_embed.position_embedding.weight.device
            per_step = []
            for step in range(net.config.diffusion_steps):
                tok = net.time_emb(torch.full((batch,), step, dtype=torch.long, device=device))[:, None, :]
                tok = tok + net.cond_pos_embed(1)
                block = torch.cat([tok, tok.new_zeros(batch, length, tok.shape[-1])], dim=1).transpose(0, 1)
                per_step.append([layer.kv_rows(block)[:1, :1] for layer in self.layers])  # (1, 1, 2D)
            table = self._time_kv[(batch, length)] = [
                layer.split_kv(torch.cat([rows[i] for rows in per_step])) for i, layer in enumerate(self.layers)]
        return [(k[t:t + 1], v[t:t + 1]) for k, v in table]

    def _run(self, x_t: torch.Tensor, kv: list[tuple[torch.Tensor, torch.Tensor]], causal: bool,
             memory_mask: torch.Tensor | None, head: nn.Linear) -> torch.Tensor:
        net = self.net
        x = F.linear(x_t, net.input_embed.weight, net.input_embed.bias) + net.out_pos_embed(self.horizon)
        for layer, (k, v) in zip(self.layers, kv):
            x = layer.forward(x, k, v, causal, memory_mask)
        ln = net.layernorm
        return F.linear(F.layer_norm(x, ln.normalized_shape, ln.weight, ln.bias, ln.eps), head.weight, head.bias)

    def denoiser(self, condition: torch.Tensor):
        """`(x_t (K, W, dim), t (K,) one step for all) -> predicted noise` over one (1, C, D) condition."""
        if condition.shape[0] != 1:
            raise InvalidInputError(f"the fast denoiser serves one condition (1, C, D), got {tuple(condition.shape)}")
        cond_kv = [layer.kv(condition) for layer in self.layers]

        def predict(x_t: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
            kv = [(torch.cat([tk, ck], dim=2), torch.cat([tv, cv], dim=2))
                  for (tk, tv), (ck, cv) in zip(self.time_kv(int(t[0]), len(t), condition.shape[1]), cond_kv)]
            return self._run(x_t, kv, True, None, self.net.action_head)

        return predict

    def critic(self, displacements: torch.Tensor, condition: torch.Tensor) -> torch.Tensor:
        """Scores (K,) of clean trajectories (K, W, dim) over one (1, C, D) condition; time and goal slots
        masked out, as `NavDPNetwork.predict_critic`."""
        from mgnav.policy.navdp import GOAL_SLOTS

        net = self.net
        n_cond = 1 + condition.shape[1]
        mask = self._masks.get(n_cond)
        if mask is None:
            mask = torch.zeros(self.horizon, n_cond, device=condition.device)
            mask[:, : 1 + GOAL_SLOTS] = float("-inf")
            self._masks[n_cond] = mask
        memory = torch.cat([torch.zeros_like(condition[:, :1]) + net.cond_pos_embed(1), condition], dim=1)
        kv = [layer.kv(memory) for layer in self.layers]
        x = F.linear(displacements, net.input_embed.weight, net.input_embed.bias) + net.out_pos_embed(self.horizon)
        for layer, (k, v) in zip(self.layers, kv):
            x = layer.forward(x, k, v, False, mask)
        ln = net.layernorm
        pooled = F.layer_norm(x, ln.normalized_shape, ln.weight, ln.bias, ln.eps).mean(dim=1)
        return F.linear(pooled, net.critic_head.weight, net.critic_head.bias)[:, 0]
