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

    def forward(self, x: torch.Tensor, gate: torch.Tensor) -> torch.Tensor:
        """x (B, in), gate (B, E) softmax coefficients -> (B, out)."""
        e, i, o = self.weight.shape
        # All experts in one (B, in) x (in, E*out) product; einsum's own path for this
        # contraction is ~20x slower in backward when x needs no gradient.
        stacked = self.weight.permute(1, 0, 2).reshape(i, e * o)
        outputs = torch.addmm(self.bias.reshape(-1), x, stacked).view(-1, e, o)
        return torch.einsum("be,beo->bo", gate, outputs)

    def forward_weight_blend(self, x: torch.Tensor, gate: torch.Tensor) -> torch.Tensor:
        """The literal MVAE formulation (per-sample blended weights); reference and benchmark."""
        weight = torch.einsum("be,eio->bio", gate, self.weight)
        bias = gate @ self.bias
        return torch.bmm(x.unsqueeze(1), weight).squeeze(1) + bias
