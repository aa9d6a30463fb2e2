"""Test setup: the offline robot model and a per-test data root."""

from __future__ import annotations

import os
from pathlib import Path

_SHARED_MENAGERIE = Path(__file__).resolve().parents[2] / "shared" / "menagerie"
if "MENAGERIE_ROOT" not in os.environ and _SHARED_MENAGERIE.is_dir():
    os.environ["MENAGERIE_ROOT"] = str(_SHARED_MENAGERIE)


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def small_data(tmp_path_factory) -> Path:
    """A data root holding the small AMASS-format fixture set and the synthetic body models."""
    from runlab.pipeline.body_model import resolve_body_model_folder
    from runlab.pipeline.fixtures import run_fixtures_stage

    root = tmp_path_factory.mktemp("small_data")
    run_fixtures_stage(root, small=True)
    resolve_body_model_folder(None, root)
    return root
