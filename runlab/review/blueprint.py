"""Layouts of the review recordings, and the entity paths they lay out.

The paths live here, next to the views that show them, so a view module and its layout cannot
drift apart: the view logs to these paths, the blueprint points at them, the tests read them back.
"""

from __future__ import annotations

import numpy as np
import rerun.blueprint as rrb

WORLD = "world"

# Clip view.
ROBOT = f"{WORLD}/robot"
HUMAN_SCALED = f"{WORLD}/human/scaled"
HUMAN_BONES = f"{WORLD}/human/bones"
HUMAN_TARGETS = f"{WORLD}/human/targets"
CONTACTS = f"{WORLD}/contacts"
COMMAND = "plots/command"
CONTACT = "plots/contact"
QUALITY = "plots/quality"
QUALITY_SERIES = (
    "keypoint_error_mm",
    "sole_height_mm",
    "joint_step_rad",
    "joint_limit_violations",
    "self_collision",
)
CLIP_INFO = "info/clip"
SEGMENTS = "info/segments"

# Store view.
HISTOGRAMS = "store/histograms"
CLASSES = "store/classes"
REASONS = "store/reject_reasons"
STORE_INFO = "info/store"
REJECTED = "info/rejected"

# CMG sweep view.
RAMP_ROBOT = f"{WORLD}/ramp/robot"
GRID_GENERATED = f"{WORLD}/grid/generated"
GRID_DATA = f"{WORLD}/grid/data"
GRID_LABELS = f"{WORLD}/grid/labels"
RAMP_COMMAND = "plots/ramp/command"
RAMP_JOINTS = "plots/ramp/joints"
CMG_INFO = "info/cmg"

# Policy rollout view (see rollout_view.py).
ROLLOUT_ROBOT = f"{WORLD}/rollout/robot"
ROLLOUT_GHOST = f"{WORLD}/rollout/reference"
VELOCITY = "plots/velocity"
REWARDS = "plots/reward"
ROLLOUT_INFO = "info/rollout"


def _panels(main: rrb.Container | rrb.View, timed: bool = True) -> rrb.Blueprint:
    time_panel = rrb.TimePanel(timeline="time", state="collapsed" if timed else "hidden")
    return rrb.Blueprint(
        main,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        time_panel,
    )


Eye = tuple[np.ndarray, np.ndarray]  # camera position, look target


def eye_for(points: np.ndarray, height: float = 0.7) -> Eye:
    """A camera from the front left that frames ``points`` (N, 3), e.g. a root path.

    Set explicitly because the viewer's own framing is fitted to whatever has streamed in
    first, and Rerun's ``tracking_entity`` sits at arm's length from the body."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    target = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, height])
    extent = float(np.linalg.norm(hi[:2] - lo[:2]))
    direction = np.array([0.55, -1.0, 0.4])
    return target + max(3.0, 1.1 * extent) * direction / np.linalg.norm(direction), target


def _world(name: str, eye: Eye | None = None, **kwargs) -> rrb.Spatial3DView:
    controls = rrb.EyeControls3D(eye_up=[0.0, 0.0, 1.0])
    if eye is not None:
        controls = rrb.EyeControls3D(position=eye[0], look_target=eye[1], eye_up=[0.0, 0.0, 1.0])
    return rrb.Spatial3DView(
        origin=f"/{WORLD}", name=name, line_grid=True, eye_controls=controls, **kwargs
    )


def clip_blueprint(eye: Eye | None = None) -> rrb.Blueprint:
    return _panels(
        rrb.Horizontal(
            _world("robot and scaled human", eye),
            rrb.Vertical(
                rrb.TimeSeriesView(origin=f"/{COMMAND}", name="command labels (heading frame)"),
                rrb.TimeSeriesView(origin=f"/{CONTACT}", name="foot contacts"),
                rrb.Tabs(
                    *[rrb.TimeSeriesView(origin=f"/{QUALITY}/{q}", name=q) for q in QUALITY_SERIES]
                ),
                rrb.Tabs(
                    rrb.TextDocumentView(origin=f"/{CLIP_INFO}", name="clip"),
                    rrb.TextLogView(origin=f"/{SEGMENTS}", name="segments"),
                ),
            ),
            column_shares=[3, 2],
        )
    )


def subset_path(subset: str) -> str:
    """A store subset (``accepted+mirrored``) as an entity path part."""
    return "".join(c if c.isalnum() else "_" for c in subset)


def store_blueprint(histograms: list[str], subsets: list[str]) -> rrb.Blueprint:
    tabs = [
        rrb.Grid(
            *[
                rrb.BarChartView(origin=f"/{HISTOGRAMS}/{subset_path(s)}/{h}", name=f"{h} ({s})")
                for h in histograms
            ],
            name=s,
        )
        for s in subsets
    ]
    return _panels(
        rrb.Horizontal(
            rrb.Tabs(*tabs),
            rrb.Vertical(
                rrb.BarChartView(origin=f"/{CLASSES}", name="clips per motion class"),
                rrb.BarChartView(origin=f"/{REASONS}", name="rejections per rule"),
                rrb.Tabs(
                    rrb.TextDocumentView(origin=f"/{REJECTED}", name="rejected clips"),
                    rrb.TextDocumentView(origin=f"/{STORE_INFO}", name="version"),
                ),
            ),
            column_shares=[3, 2],
        ),
        timed=False,
    )


def cmg_blueprint(ramp_eye: Eye | None = None, grid_eye: Eye | None = None) -> rrb.Blueprint:
    return _panels(
        rrb.Horizontal(
            rrb.Tabs(
                _world(
                    "command ramp",
                    ramp_eye,
                    contents=[f"+ /{WORLD}/**", f"- /{WORLD}/grid/**"],
                ),
                _world(
                    "command grid: generated | data",
                    grid_eye,
                    contents=[f"+ /{WORLD}/**", f"- /{WORLD}/ramp/**"],
                ),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin=f"/{RAMP_COMMAND}", name="ramp command"),
                rrb.TimeSeriesView(origin=f"/{RAMP_JOINTS}", name="ramp joints (rad)"),
                rrb.TextDocumentView(origin=f"/{CMG_INFO}", name="sweep"),
            ),
            column_shares=[3, 2],
        )
    )


def rollout_blueprint(eye: Eye | None = None) -> rrb.Blueprint:
    return _panels(
        rrb.Horizontal(
            _world("policy and reference", eye),
            rrb.Vertical(
                rrb.TimeSeriesView(origin=f"/{VELOCITY}", name="commanded vs actual velocity"),
                rrb.TimeSeriesView(origin=f"/{REWARDS}", name="reward terms"),
                rrb.TextDocumentView(origin=f"/{ROLLOUT_INFO}", name="rollout"),
            ),
            column_shares=[3, 2],
        )
    )
