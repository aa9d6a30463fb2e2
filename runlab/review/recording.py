"""One ``.rrd`` file per view, written headless: no viewer needed, so review runs on CI.

Each view has its own application id, because the Rerun viewer keeps one blueprint per
application: a clip recording and a store recording opened together keep their own layouts.
"""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

APP_PREFIX = "runlab"


def application_id(view: str) -> str:
    return f"{APP_PREFIX}-{view}"  # dots are not allowed in entry names


@contextmanager
def rrd_recording(
    path: Path,
    view: str,
    name: str,
    blueprint: rrb.Blueprint | None = None,
    world: bool = True,
) -> Iterator[rr.RecordingStream]:
    """A recording streamed to ``path``; the file appears only once the view logged without error
    (written to a temporary name first), so a half-written recording never looks complete."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    rec = rr.RecordingStream(application_id(view), recording_id=uuid.uuid4())
    rec.set_log_time_enabled(False)  # only runlab's own timelines (time, frame)
    rec.set_log_tick_enabled(False)
    rec.save(tmp, default_blueprint=blueprint)
    rec.send_recording_name(name)
    if world:  # runlab's frame: z up, x forward
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    ok = False
    try:
        yield rec
        ok = True
    finally:
        rec.flush()
        rec.disconnect()
        if ok:
            tmp.replace(path)
        else:
            tmp.unlink(missing_ok=True)
