"""How close the training data comes to the held-out motions, per choice of CMG split.

For each test fraction and split seed: the training frames drawn at the test frames' commands
(``command_matched_frames``), scored by ``frame_fd`` against the test clips, with a normalizer
fitted on that split's training clips: the FD_frame/floor a generator that reproduced its
training data exactly would get. No training involved.

    python docs/experiments/2026-12-25-real-g1-clips/split_reference.py STORE [OUT.json]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from runlab.models.config import load_cmg_config
from runlab.models.normalization import Normalizer
from runlab.models.realism import command_matched_frames, frame_fd
from runlab.models.store_adapter import config_split, load_store_split


def main() -> None:
    store = Path(sys.argv[1])
    out_path = Path(sys.argv[2]) if len(sys.argv) > 2 else Path("split-reference.json")
    rows = []
    for test in (0.1, 0.2, 0.3):
        for seed in range(5):
            cfg = load_cmg_config(
                overrides=[f"data.test_fraction={test}", f"data.split_seed={seed}"]
            )
            split = load_store_split(
                store,
                None,
                accepted_only=cfg.data.accepted_only,
                command_lowpass_s=cfg.data.command_lowpass_s,
                command_lead_s=cfg.data.command_lead_s,
                split=config_split(cfg.data),
            )
            nc = cfg.normalization
            norm = Normalizer.fit(
                split.train.motion(),
                split.train.commands(),
                nc.std_floor,
                nc.command_box_min,
                nc.command_box_max,
            )
            gen = SimpleNamespace(normalizer=norm)
            ratios, floor = [], 0.0
            for s in range(3):  # draws of the matched frames and of the FD subsample
                frames = command_matched_frames(split.train, split.test, s)
                fd = frame_fd(gen, split.test, frames, cfg, s)  # type: ignore[arg-type]
                ratios.append(fd.ratio)
                floor = fd.floor
            row = {
                "test_fraction": test,
                "split_seed": seed,
                "train_clips": len(split.train),
                "test_clips": len(split.test),
                "test_frames": split.test.frames,
                "floor": floor,
                "data_ratio": float(np.mean(ratios)),
                "test_motions": sorted({c.group.split("/")[-1] for c in split.test.clips}),
            }
            print(json.dumps(row))
            rows.append(row)
    out_path.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
