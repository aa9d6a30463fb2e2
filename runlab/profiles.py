"""Named profiles of the whole chain (``assets/profiles.toml``): each stage's options per profile.

``workflow.py all --profile small`` gives every stage of the chain the options its profile names,
so one command runs a small end-to-end pass and another the full default, with no stage's own
defaults changed.
"""

from __future__ import annotations

from typing import Any

from runlab.config import ConfigError, load_toml

PROFILES_CONFIG = "profiles.toml"


def profile_names() -> list[str]:
    return sorted(load_toml(PROFILES_CONFIG).get("profiles", {}))


def profile_options(name: str, stage_options: dict[str, set[str]]) -> dict[str, dict[str, Any]]:
    """The options of each stage under profile ``name``, checked against ``stage_options`` (each
    stage's option names) so a typo in the profile is an error before anything runs."""
    profiles = load_toml(PROFILES_CONFIG).get("profiles", {})
    if name not in profiles:
        raise ConfigError(
            f"unknown profile {name!r} in assets/{PROFILES_CONFIG}; known: {sorted(profiles)}"
        )
    out: dict[str, dict[str, Any]] = {}
    for stage, options in profiles[name].items():
        if stage == "description":
            continue
        if stage not in stage_options:
            raise ConfigError(
                f"assets/{PROFILES_CONFIG} [profiles.{name}]: no stage {stage!r}; "
                f"stages: {sorted(stage_options)}"
            )
        if not isinstance(options, dict):
            raise ConfigError(
                f"assets/{PROFILES_CONFIG} [profiles.{name}] {stage}: expected a table of options"
            )
        unknown = set(options) - stage_options[stage]
        if unknown:
            raise ConfigError(
                f"assets/{PROFILES_CONFIG} [profiles.{name}] {stage}: unknown options "
                f"{sorted(unknown)}; {stage} takes {sorted(stage_options[stage])}"
            )
        out[stage] = dict(options)
    return out
