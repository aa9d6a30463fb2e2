"""A mixture-of-experts linear layer that blends expert *outputs*.

MVAE describes the layer as blending the experts' weights per sample,
``W(x) = Σ_e g_e W_e``. Because the layer is linear, ``(Σ_e g_e W_e) x + Σ_e g_e b_e`` equals
``Σ_e g_e (W_e x + b_e)``: computing every expert's output in one matrix product and blending
those is the same function without a (B, in, out) weight tensor per batch.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class MoELinear(nn.Module):
    def __init__(self, experts: int, in_features: int, out_features: int):
        super().__init__()
        self.experts, self.in_features, self.out_features = experts, in_features, out_features
        self.weight = nn.Parameter(torch.empty(experts, in_features, out_features))
        self.bias = nn.Parameter(torch.empty(experts, out_features))
        bound = 1.0 / math.sqrt(in_features)
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)
        self._cache: tuple[tuple[int, int], torch.Tensor] | None = None

    def stacked_weight(self) -> torch.Tensor:
        """(in, E*out): all experts side by side. Cached outside autograd (inference), keyed on
        the weight's storage and version so that loading or training invalidates it."""
        e, i, o = self.weight.shape
        if self.training or torch.is_grad_enabled():
            return self.weight.permute(1, 0, 2).reshape(i, e * o)
        key = (self.weight.data_ptr(), self.weight._version)
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, self.weight.detach().permute(1, 0, 2).reshape(i, e * o).clone())
        return self._cache[1]

    def forward(self, x: torch.Tensor, gate: torch.Tensor) -> torch.Tensor:
        """x (B, in), gate (B, E) softmax coefficients -> (B, out)."""
        e, _, o = self.weight.shape
        # All experts in one (B, in) x (in, E*out) product; einsum's own path for this
        # contraction is ~20x slower in backward when x needs no gradient.
        outputs = torch.addmm(self.bias.reshape(-1), x, self.stacked_weight()).view(-1, e, o)
        # The expert blend einsum("be,beo->bo") as a batched matrix product: same contraction,
        # without einsum's ~13 µs per-call dispatch that dominates a batch-1 step.
        return torch.bmm(gate.unsqueeze(1), outputs).squeeze(1)

    def forward_weight_blend(self, x: torch.Tensor, gate: torch.Tensor) -> torch.Tensor:
        """The literal MVAE formulation (per-sample blended weights); reference and benchmark."""
        weight = torch.einsum("be,eio->bio", gate, self.weight)
        bias = gate @ self.bias
        return torch.bmm(x.unsqueeze(1), weight).squeeze(1) + bias
