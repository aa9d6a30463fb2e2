"""The Conditional Motion Generator: m̂_{t+1} = f(m_t, c_t), a gated mixture-of-experts MLP.

As in MVAE's decoder, a gating network maps the input to softmax coefficients over E experts and
every backbone layer is a mixture of E expert layers; unlike MVAE there is no encoder and no latent
(RuN, "Conditional Motion Generator"). Inputs and outputs are normalised features (z-scored motion,
min-max commands); :mod:`runlab.models.inference` wraps the scaling for raw use.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from runlab.models.config import CMGModelConfig
from runlab.models.data import COMMAND_DIM, MOTION_DIM
from runlab.models.joint_range import JointRangeBound
from runlab.models.moe import MoELinear


class GatingNetwork(nn.Module):
    def __init__(self, in_features: int, hidden: int, experts: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(in_features, hidden),
            nn.ELU(),
            nn.Linear(hidden, hidden),
            nn.ELU(),
            nn.Linear(hidden, experts),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.net(x), dim=-1)


class CMG(nn.Module):
    kind = "cmg"
    stochastic = False

    def __init__(
        self, cfg: CMGModelConfig, motion_dim: int = MOTION_DIM, command_dim: int = COMMAND_DIM
    ):
        super().__init__()
        if cfg.layers < 2:
            raise ValueError(f"the backbone needs at least 2 layers, got {cfg.layers}")
        self.cfg = cfg
        self.motion_dim, self.command_dim = motion_dim, command_dim
        inp = motion_dim + command_dim
        self.gate = GatingNetwork(inp, cfg.gate_hidden, cfg.experts)
        extra = command_dim if cfg.condition_every_layer else 0
        sizes = [inp] + [cfg.hidden] * (cfg.layers - 1)
        outs = [cfg.hidden] * (cfg.layers - 1) + [motion_dim]
        self.layers = nn.ModuleList(
            MoELinear(cfg.experts, n_in + (extra if i else 0), n_out)
            for i, (n_in, n_out) in enumerate(zip(sizes, outs, strict=True))
        )
        self.bound = JointRangeBound(motion_dim) if cfg.joint_range else None

    def gating(self, m: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        return self.gate(torch.cat([m, c], dim=-1))

    def forward(self, m: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """m (B, 58) z-scores, c (B, 3) in [-1, 1] -> next frame (B, 58) z-scores."""
        g = self.gating(m, c)
        h = torch.cat([m, c], dim=-1)
        for i, layer in enumerate(self.layers):
            if i and self.cfg.condition_every_layer:
                h = torch.cat([h, c], dim=-1)
            h = layer(h, g)
            if i < len(self.layers) - 1:
                h = F.elu(h)
        out = m + h if self.cfg.residual else h
        return self.bound(out) if self.bound is not None else out

    def step_train(
        self,
        m: torch.Tensor,
        c: torch.Tensor,
        target: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Prediction and extra loss terms (none for the CMG)."""
        return self(m, c), torch.zeros((), device=m.device)

    def step(
        self, m: torch.Tensor, c: torch.Tensor, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        return self(m, c)
