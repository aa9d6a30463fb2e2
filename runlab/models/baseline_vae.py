"""A GMP-like generator: a conditional VAE that predicts the next frame from the current one.

GMP (Zhang et al.) learns a conditional VAE of motion offline and decodes references online. Here
the encoder sees (m_t, c_t, m_{t+1}) and outputs a Gaussian posterior over z; the decoder maps
(z, m_t, c_t) to m_{t+1}, with z concatenated to every layer (as in MVAE) so it cannot be ignored.
At generation time z is drawn from the N(0, I) prior. Same inputs, outputs and normalisation as
the CMG, so both are trained and evaluated by the same code.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from runlab.models.config import BaselineConfig
from runlab.models.data import COMMAND_DIM, MOTION_DIM
from runlab.models.joint_range import JointRangeBound


class ConditionalVAE(nn.Module):
    kind = "baseline"
    stochastic = True

    def __init__(
        self, cfg: BaselineConfig, motion_dim: int = MOTION_DIM, command_dim: int = COMMAND_DIM
    ):
        super().__init__()
        self.cfg = cfg
        self.motion_dim, self.command_dim = motion_dim, command_dim
        cond = motion_dim + command_dim
        h, z = cfg.hidden, cfg.latent
        self.encoder = nn.Sequential(
            nn.Linear(cond + motion_dim, h),
            nn.ELU(),
            nn.Linear(h, h),
            nn.ELU(),
            nn.Linear(h, 2 * z),
        )
        self.dec = nn.ModuleList(
            [nn.Linear(z + cond, h), nn.Linear(z + h, h), nn.Linear(z + h, motion_dim)]
        )
        self.bound = JointRangeBound(motion_dim) if cfg.joint_range else None

    def decode(self, z: torch.Tensor, m: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        h = torch.cat([z, m, c], dim=-1)
        for i, layer in enumerate(self.dec):
            if i:
                h = torch.cat([z, h], dim=-1)
            h = layer(h)
            if i < len(self.dec) - 1:
                h = F.elu(h)
        out = m + h if self.cfg.residual else h
        return self.bound(out) if self.bound is not None else out

    def encode(self, m: torch.Tensor, c: torch.Tensor, target: torch.Tensor):
        mu, logvar = self.encoder(torch.cat([m, c, target], dim=-1)).chunk(2, dim=-1)
        return mu, logvar.clamp(-10.0, 6.0)

    def step_train(
        self,
        m: torch.Tensor,
        c: torch.Tensor,
        target: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Reconstruction from a posterior sample, and beta * KL(q(z|.) || N(0, I))."""
        mu, logvar = self.encode(m, c, target)
        eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
        z = mu + eps * torch.exp(0.5 * logvar)
        kl = -0.5 * torch.mean(torch.sum(1 + logvar - mu.pow(2) - logvar.exp(), dim=-1))
        return self.decode(z, m, c), self.cfg.beta * kl

    def step(
        self, m: torch.Tensor, c: torch.Tensor, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        z = torch.randn(
            (m.shape[0], self.cfg.latent), generator=generator, device=m.device, dtype=m.dtype
        )
        return self.decode(z, m, c)

    def forward(self, m: torch.Tensor, c: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Decoder with an explicit latent (what ONNX export traces)."""
        return self.decode(z, m, c)
