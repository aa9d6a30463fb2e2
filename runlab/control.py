"""The control rate and the command box, each defined once in ``assets/`` and read from here.

The rate is the clip store's frame rate (``assets/retarget/g1.toml`` ``output_fps``: every clip is
resampled to it); the generator steps once per stored frame and the policy acts once per
generator step, so both run at it. The command box is the policy's (``assets/sim/g1.toml``
``[commands]``); the generator is trained on at least that box. ``runlab.sim.env`` checks both
against the generator it is given.
"""

from __future__ import annotations

from functools import cache

from runlab.config import ConfigError, load_toml

RATE_FILE = "retarget/g1.toml"
COMMAND_FILE = "sim/g1.toml"
COMMAND_AXES = ("vx", "vy", "wz")


@cache
def frame_rate() -> float:
    """The rate in Hz of the store's frames, the generator's steps and the policy's actions."""
    return float(load_toml(RATE_FILE)["output_fps"])


def command_box(
    commands: dict | None = None,
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(min, max) of (vx, vy, ωz): of ``commands`` (a ``[commands]`` table), by default the
    policy's in ``assets/sim/g1.toml``."""
    table = commands if commands is not None else load_toml(COMMAND_FILE)["commands"]
    try:
        lo, hi = zip(*(map(float, table[axis]) for axis in COMMAND_AXES), strict=True)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"[commands] needs vx, vy and wz as [min, max] ranges: {exc}") from None
    return (lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2])
