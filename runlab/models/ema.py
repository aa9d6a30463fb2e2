"""An exponential moving average of a model's weights, the copy that is validated and exported.

A first-order generator's long rollouts are sensitive to where the last optimiser steps left the
weights: two checkpoints a few iterations apart can differ in whether a 60 s rollout keeps
stepping. Averaging the weights over the last few hundred steps removes that step-to-step noise
without changing what is learned.
"""

from __future__ import annotations

import copy
from typing import Any, Generic, TypeVar

import torch
from torch import nn

ModelT = TypeVar("ModelT", bound=nn.Module)


class WeightAverage(Generic[ModelT]):
    """``decay`` per optimiser step, warmed up as ``min(decay, (1 + n) / (10 + n))`` so the first
    steps do not drag the average towards the random initialisation."""

    def __init__(self, model: ModelT, decay: float):
        if not 0.0 < decay < 1.0:
            raise ValueError(f"weight-average decay must be in (0, 1), got {decay}")
        self.decay = decay
        self.steps = 0
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def update(self, model: ModelT) -> None:
        self.steps += 1
        d = min(self.decay, (1 + self.steps) / (10 + self.steps))
        for avg, p in zip(self.model.parameters(), model.parameters(), strict=True):
            avg.lerp_(p.detach(), 1.0 - d)
        for mine, b in zip(self.model.buffers(), model.buffers(), strict=True):
            mine.copy_(b)

    def state_dict(self) -> dict[str, Any]:
        return {"model": self.model.state_dict(), "steps": self.steps}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.model.load_state_dict(state["model"])
        self.steps = int(state["steps"])
