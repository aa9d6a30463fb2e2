"""A stance classifier for feet placed by fixed-base kinematics, fit to the data's own contacts.

Generated motion has no base pose, so whether a foot is on the ground must be read from the
joints alone. A fixed band above the stride's lowest sole level misreads fast walking (the pelvis
bob moves the stance foot in the pelvis frame), so the rule is replaced by a logistic regression on
kinematic features of each foot (height above the rolling lowest level, its square, the foot's
pelvis-frame velocity components) fit by Newton's method on the training split's source contacts.
It uses no command, so it cannot make a generator look right by construction; its error on the
held-out clips is reported with every evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import minimum_filter1d

from runlab.models.gait_metrics import FootTrack


def stance_features(track: FootTrack, fps: float) -> np.ndarray:
    """(T * 2, 7) features, feet interleaved per frame (rows t*2 + side)."""
    lowest = minimum_filter1d(track.sole_z.min(axis=1), size=int(fps), mode="nearest")
    h = track.sole_z - lowest[:, None]
    vx, vy, vz = track.vel[:, :, 0], track.vel[:, :, 1], track.vel[:, :, 2]
    cols = [h, 10.0 * h * h, vx, vx * vx, vz, np.abs(vy), h * vx]
    return np.stack([c.ravel() for c in cols], axis=1)


@dataclass(frozen=True)
class StanceModel:
    weights: np.ndarray  # (1 + F,) bias first
    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, tracks: list[FootTrack], contacts: list[np.ndarray], fps: float,
            iterations: int = 30, ridge: float = 1e-3) -> StanceModel:  # fmt: skip
        if not tracks:
            raise ValueError("no clips with contact labels to fit the stance model on")
        x = np.concatenate([stance_features(t, fps) for t in tracks])
        y = np.concatenate([np.asarray(c, np.float64).ravel() > 0.5 for c in contacts])
        mean, std = x.mean(0), np.maximum(x.std(0), 1e-9)
        z = np.column_stack([np.ones(len(x)), (x - mean) / std])
        w = np.zeros(z.shape[1])
        for _ in range(iterations):
            p = 1.0 / (1.0 + np.exp(-np.clip(z @ w, -30, 30)))
            hess = (z * (p * (1 - p))[:, None]).T @ z + ridge * np.eye(len(w))
            w -= np.linalg.solve(hess, z.T @ (p - y))
        return cls(w, mean, std)

    def predict(self, track: FootTrack, fps: float) -> np.ndarray:
        """(T, 2) boolean stance."""
        z = (stance_features(track, fps) - self.mean) / self.std
        return (z @ self.weights[1:] + self.weights[0] > 0).reshape(-1, 2)

    def as_dict(self) -> dict[str, list[float]]:
        return {"weights": self.weights.tolist(), "mean": self.mean.tolist(),
                "std": self.std.tolist()}  # fmt: skip
