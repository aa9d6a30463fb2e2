"""How many torch (intra-op) threads a training process uses.

A positive setting is taken as is. ``0`` asks for the cores that are free right now: the CPUs this
process may run on (``os.sched_getaffinity``) less the one-minute load average, at least one. The
shipped configs say 1: on two shared cores a CMG training step at 2 threads ran 9-11x slower than
at 1 while other work wanted the cores, and no faster setting is safe on a machine that is not
known to be idle (docs/usage.md "Threads", ``benchmarks/torch_threads.py``).
"""

from __future__ import annotations

import os


def available_cpus() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def free_cpus() -> int:
    """CPUs not busy with other work: the affinity set less the one-minute load average."""
    cpus = available_cpus()
    try:
        busy = os.getloadavg()[0]
    except (AttributeError, OSError):
        busy = 0.0
    return max(1, min(cpus, cpus - round(busy)))


def resolve_threads(setting: int) -> int:
    """The thread count for a config value: itself when positive, ``free_cpus()`` for 0."""
    if setting < 0:
        raise ValueError(f"a thread count must be >= 0 (0: the free cores), got {setting}")
    return setting if setting > 0 else free_cpus()


def set_torch_threads(setting: int) -> int:
    """``torch.set_num_threads`` with the resolved count; returns it."""
    import torch

    n = resolve_threads(setting)
    torch.set_num_threads(n)
    return n
