"""Generator checkpoints: plain tensors and JSON-like data, loaded with ``weights_only=True``.

A checkpoint holds everything inference needs (the model's kind and sizes, its weights, the
normaliser, a standing start frame, the joint order and the store version it was trained on), so
a simulator can load one file and nothing else.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch

from runlab.models.baseline_vae import ConditionalVAE
from runlab.models.cmg import CMG
from runlab.models.config import BaselineConfig, CMGModelConfig, _section
from runlab.models.normalization import Normalizer

# The generators a checkpoint holds; both step the same way (``step``, ``step_train``).
MotionModel = CMG | ConditionalVAE


class CheckpointError(RuntimeError):
    """A checkpoint file is missing, from another format, or inconsistent."""


def build_model(kind: str, sizes: dict[str, Any]) -> MotionModel:
    if kind == "cmg":
        return CMG(_section(CMGModelConfig, sizes, "model"))
    if kind == "baseline":
        return ConditionalVAE(_section(BaselineConfig, sizes, "baseline"))
    raise CheckpointError(f"unknown generator kind {kind!r} (known: cmg, baseline)")


@dataclass
class Generator:
    """A trained generator with its scaling and metadata."""

    model: MotionModel
    normalizer: Normalizer
    standing: torch.Tensor  # (58,) raw motion frame of the data's most still standing frame
    meta: dict[str, Any]

    @property
    def kind(self) -> str:
        return self.model.kind

    def save(self, path: Path) -> None:
        sizes = asdict(self.model.cfg)
        payload = {
            "format": "runlab.cmg/1",
            "kind": self.kind,
            "sizes": sizes,
            "model": self.model.state_dict(),
            "normalizer": self.normalizer.state_dict(),
            "standing": self.standing,
            "meta": self.meta,
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        torch.save(payload, tmp)
        tmp.replace(path)


def load_generator(path: str | Path, device: str | torch.device = "cpu") -> Generator:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no generator checkpoint at {path}")
    payload = torch.load(path, map_location=device, weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != "runlab.cmg/1":
        raise CheckpointError(f"{path} is not a runlab generator checkpoint")
    model = build_model(payload["kind"], payload["sizes"]).to(device)
    model.load_state_dict(payload["model"])
    model.eval()
    return Generator(
        model,
        Normalizer.from_state_dict(payload["normalizer"]).to(device),
        payload["standing"],
        payload["meta"],
    )


def random_generator(
    command_lo: tuple[float, ...] | list[float], command_hi: tuple[float, ...] | list[float]
) -> Generator:
    """A CMG of the configured size (``assets/cmg.toml``) with random weights, its command scale
    covering the given box and its standing frame the G1's default pose: a stand-in for a trained
    generator wherever only the cost of a step matters (benchmarks), never for behaviour."""
    import numpy as np

    from runlab.models.config import load_cmg_config
    from runlab.robot import load_g1

    q0 = load_g1().default_qpos("default")[7:]
    rng = np.random.default_rng(0)
    motion = np.c_[q0 + rng.normal(0, 0.05, (500, 29)), rng.normal(0, 0.3, (500, 29))]
    lo, hi = np.asarray(command_lo, float), np.asarray(command_hi, float)
    box = (tuple(float(x) for x in lo), tuple(float(x) for x in hi))
    norm = Normalizer.fit(motion, rng.uniform(lo, hi, (500, 3)), box_min=box[0], box_max=box[1])
    standing = torch.as_tensor(np.r_[q0, np.zeros(29)], dtype=torch.float32)
    with torch.random.fork_rng():  # the same weights every call, the caller's RNG untouched
        torch.manual_seed(0)
        model = CMG(load_cmg_config("cmg.toml").model).eval()
    return Generator(model, norm, standing, {"store_version": None})
