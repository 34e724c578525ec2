"""The default viewer layout (a rerun blueprint) and ``layout.rbl`` beside the recordings."""

from __future__ import annotations

import functools
import os
import uuid
from pathlib import Path

import rerun.blueprint as rrb

from saatt_mj.recording.entities import APP_ID, HYPOTHESIS_TABLE, LAYOUT_FILE


@functools.lru_cache(maxsize=8)
def default_blueprint(room_width_m: float = 10.0, room_height_m: float = 10.0) -> rrb.Blueprint:
    """The default layout.

    Top row: "Top-down" (the 3D scene seen from straight above the room centre, +x right,
    +y up) and "3D" (an oblique orbit view). Bottom row: the "Decisions" text log (every
    rationale, SAATT's chosen hypothesis each step, all k scored hypotheses at each LLM
    call), a tab pair "Hypotheses (last LLM call)" / "LLM record", and a 2-column grid of
    time series. The time panel is open on the ``step`` timeline.
    """
    W, H = float(room_width_m), float(room_height_m)
    centre = (W / 2, H / 2, 0.0)
    height = 0.85 * max(W, H) + 2.0
    series_views = [
        rrb.TimeSeriesView(
            name="Speed v, v_ref (m/s)", origin="/series", contents=["/series/v", "/series/v_ref"]
        ),
        rrb.TimeSeriesView(
            name="Yaw rate omega (rad/s)", origin="/series", contents=["/series/omega"]
        ),
        rrb.TimeSeriesView(name="Jerk (m/s³)", origin="/series", contents=["/series/jerk"]),
        rrb.TimeSeriesView(
            name="Clearance to nearest pedestrian (m)",
            origin="/series",
            contents=["/series/clearance"],
        ),
        rrb.TimeSeriesView(
            name="Contact force (N, MuJoCo)", origin="/series", contents=["/series/contact_force"]
        ),
        rrb.TimeSeriesView(
            name="LLM latency (s)", origin="/series", contents=["/series/llm_latency"]
        ),
    ]
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Spatial3DView(
                    name="Top-down",
                    origin="/world",
                    eye_controls=rrb.EyeControls3D(
                        kind=rrb.Eye3DKind.Orbital,
                        # straight down, with +y as the eye's up: +x right, +y up on screen
                        position=(W / 2, H / 2, height),
                        look_target=centre,
                        eye_up=(0.0, 1.0, 0.0),
                    ),
                    line_grid=rrb.LineGrid3D(visible=True, spacing=1.0),
                ),
                rrb.Spatial3DView(
                    name="3D",
                    origin="/world",
                    eye_controls=rrb.EyeControls3D(
                        kind=rrb.Eye3DKind.Orbital,
                        position=(W / 2, -0.45 * H, 0.6 * max(W, H)),
                        look_target=centre,
                        eye_up=(0.0, 0.0, 1.0),
                    ),
                ),
                column_shares=[1, 1],
            ),
            rrb.Horizontal(
                rrb.TextLogView(name="Decisions", origin="/decisions"),
                rrb.TextDocumentView(
                    name="Hypotheses and LLM record (last call)", origin=f"/{HYPOTHESIS_TABLE}"
                ),
                rrb.Grid(*series_views, grid_columns=2),
                column_shares=[2, 1, 2],
            ),
            row_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="step", state="expanded"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )


def save_layout(
    directory: str | Path,
    room_width_m: float = 10.0,
    room_height_m: float = 10.0,
    overwrite: bool = False,
) -> Path:
    """Write the default layout to ``directory/layout.rbl`` (atomically) and return it."""
    directory = Path(directory)
    target = directory / LAYOUT_FILE
    if target.exists() and not overwrite:
        return target
    directory.mkdir(parents=True, exist_ok=True)
    tmp = directory / f".layout-{os.getpid()}-{uuid.uuid4().hex[:8]}.rbl"
    try:
        default_blueprint(float(room_width_m), float(room_height_m)).save(APP_ID, str(tmp))
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
    return target
