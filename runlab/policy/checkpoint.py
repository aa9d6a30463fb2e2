"""Full policy checkpoints: rsl_rl's models and optimiser, plus everything exact resume needs.

The environment (physics integration state, randomised parameters, commands, CMG state, action
history), the recurrent hidden states and every RNG are saved with the weights, so a resumed run
takes the same next step as one that never stopped. Everything is tensors and plain data and is
loaded with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

FORMAT = "runlab.policy/1"


class PolicyCheckpointError(RuntimeError):
    pass


def _hidden(model) -> Any:
    h = model.get_hidden_state() if hasattr(model, "get_hidden_state") else None
    if h is None:
        return None
    return tuple(x.clone() for x in h) if isinstance(h, tuple) else h.clone()


def save_checkpoint(path: Path, runner, env, extra: dict[str, Any]) -> None:
    alg = runner.alg
    payload = {
        "format": FORMAT,
        **alg.save(),
        "iter": runner.current_learning_iteration,
        "env": env.state_dict(),
        "torch_rng": torch.get_rng_state(),
        "actor_hidden": _hidden(alg.actor),
        "critic_hidden": _hidden(alg.critic),
        "learning_rate": float(alg.learning_rate),
        "extra": extra,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def load_checkpoint(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise PolicyCheckpointError(f"no policy checkpoint at {path}")
    payload = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise PolicyCheckpointError(f"{path} is not a runlab policy checkpoint ({FORMAT})")
    return payload


def restore(runner, env, payload: dict[str, Any]) -> None:
    alg = runner.alg
    alg.load(payload, None, strict=True)
    alg.learning_rate = payload["learning_rate"]
    for group in alg.optimizer.param_groups:
        group["lr"] = alg.learning_rate
    runner.current_learning_iteration = payload["iter"]
    env.load_state_dict(payload["env"])
    torch.set_rng_state(payload["torch_rng"])
    for model, key in ((alg.actor, "actor_hidden"), (alg.critic, "critic_hidden")):
        if payload[key] is not None:
            h = payload[key]
            model.reset(None, tuple(x.clone() for x in h) if isinstance(h, tuple) else h.clone())


def load_actor_state(path: Path) -> dict[str, Any]:
    """The actor's weights from a runlab checkpoint or a plain rsl_rl ``model_*.pt``."""
    payload = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or "actor_state_dict" not in payload:
        raise PolicyCheckpointError(f"{path} holds no actor_state_dict")
    return payload
