"""The default Rerun layout of an episode recording, and the display styles its views rely on.

Layout (tabs, one click apart, are marked |):

    +---------------------------------+--------------------------------------------+
    | Workspace 3D | Whole kitchen 3D | Camera + detections + affordances | Depth | Wrist camera |
    |                                 +----------------------+---------------------+
    |                                 | Predicted (on RGB)   | Ground truth (RGB)  |
    |                                 +----------------------+---------------------+
    |                                 | Affordance colours (legend)                |
    +-----------------+---------------+--------------------------------------------+
    | Liquid | Liquid | Outcome       | Joints (rad)                               |
    | (whole)| (pour) +---------------+--------------+--------------+--------------+
    |        |        | Phases        | Gripper (mm) | Tool (mm)    | Tool (deg)   |
    +-----------------+---------------+--------------+--------------+--------------+

Every plot holds one unit. The workspace view looks from the front right at the episode's bottle and container
(`WorkspaceFraming`, per episode); the whole-kitchen tab frames everything. The second liquid plot spans the
pour (the time the stream is in flight, with a margin) once the episode has one. The time panel follows the
latest data, so that a finished file opens at its end with the outcome on screen. No view title names a time:
each perception result says which look made it in its own data (`pour.recorder`).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun.blueprint.encodings import TextLogColumn, TextLogColumnKind, TimelineColumn

from scenes.iit_aff import AFFORDANCE_COLORS, AFFORDANCES

TIMELINE = "sim_time"

# Eye of the workspace view (world frame, m) when no episode frames it: from the front right of the stove top,
# slightly above the pour.
WORKSPACE_EYE = (1.1, 0.35, 2.1)
WORKSPACE_LOOK_AT = (-0.05, 0.5, 1.68)
# The framing's direction from what it looks at to the eye (world): from the front right and higher than the default
# eye, so that the arm above the objects stays in view; its distance per metre of the task's extent (the
# bottle-container span plus a margin), never nearer than FRAMING_MIN_DISTANCE (m).
FRAMING_DIRECTION = (0.83, -0.12, 0.55)
FRAMING_DISTANCE_PER_M = 2.3
FRAMING_MIN_DISTANCE = 1.3
FRAMING_ABOVE = 0.15  # m: the look target above the objects' tops, where the lifted bottle and the arm move

# The paper's `support` (153, 153, 0) and `w-grasp` (141, 134, 0) are two olives a viewer cannot tell apart; the
# recordings alone draw `support` (only the spatula's head, a distractor) in this yellow. Data, the dataset and the
# docs keep the paper's palette.
SUPPORT_DISPLAY_COLOR = (240, 228, 66)

# Time series: entity path -> (series name with its unit, RGB). Joint colours are distinct (tab10).
JOINT_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
                (227, 119, 194))
SERIES: dict[str, tuple[str, tuple[int, int, int]]] = {
    "metrics/poured_fraction": ("poured (fraction)", (44, 160, 44)),
    "metrics/in_bottle_fraction": ("in bottle (fraction)", (64, 140, 242)),
    "metrics/in_flight_fraction": ("in flight (fraction)", (255, 190, 40)),
    "metrics/spilled_fraction": ("spilled (fraction)", (214, 39, 40)),
    "robot/gripper_width_mm": ("gripper width (mm)", (200, 200, 200)),
    "control/tool_position_error_mm": ("tool position error (mm)", (31, 119, 180)),
    "control/tool_rotation_error_deg": ("tool rotation error (deg)", (148, 103, 189)),
    **{f"robot/joints/q{i + 1}": (f"q{i + 1} (rad)", JOINT_COLORS[i]) for i in range(7)},
}

# View names (the read-back test checks them).
WORKSPACE_VIEW = "Workspace (3D)"
KITCHEN_VIEW = "Whole kitchen (3D)"
CAMERA_VIEW = "Camera: detections + predicted affordances"
WRIST_VIEW = "Wrist camera at the approach"
LIQUID_VIEW = "Liquid (fraction)"
POUR_VIEW = "The pour (fraction)"
OUTCOME_VIEW = "Outcome"
OUTCOME_ENTITY = "log/outcome"
OVERLAY_OPACITY = 0.55  # of the predicted affordances over the camera image
MASK_OPACITY = 0.6  # of the masks over the RGB image in the predicted and ground-truth panels


@dataclass(frozen=True)
class WorkspaceFraming:
    """Where the workspace view's eye is (world, m) and, once known, the pour's window on the timeline (s):
    what the default blueprint of one episode differs in."""

    eye: tuple[float, float, float] = WORKSPACE_EYE
    look_at: tuple[float, float, float] = WORKSPACE_LOOK_AT
    pour_window: tuple[float, float] | None = None

    @classmethod
    def around(cls, points: np.ndarray) -> WorkspaceFraming:
        """Framing of the task's objects: `points` (N, 3, world m) are their bases and tops. The eye looks from
        FRAMING_DIRECTION at the middle of their footprint, FRAMING_ABOVE over their highest top, from a distance
        growing with their horizontal spread (and the arm's height above them)."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        lo, hi = p.min(axis=0), p.max(axis=0)
        look = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] + FRAMING_ABOVE])
        extent = float(np.linalg.norm(hi[:2] - lo[:2])) + 2 * FRAMING_ABOVE
        distance = max(FRAMING_MIN_DISTANCE, FRAMING_DISTANCE_PER_M * extent)
        eye = look + distance * np.asarray(FRAMING_DIRECTION) / np.linalg.norm(FRAMING_DIRECTION)
        return cls(tuple(float(v) for v in eye), tuple(float(v) for v in look))

    def to_property(self) -> dict[str, list[float]]:
        """The recording property (`view`) the screenshot script rebuilds this framing from."""
        out = {"eye": list(self.eye), "look_at": list(self.look_at)}
        if self.pour_window is not None:
            out["pour_window"] = list(self.pour_window)
        return out

    @classmethod
    def from_property(cls, values: dict[str, list[float]]) -> WorkspaceFraming:
        window = values.get("pour_window")
        return cls(tuple(values["eye"]), tuple(values["look_at"]), tuple(window) if window else None)


class CameraTab(str, enum.Enum):
    """The tabs of the camera views, in their order: the one a blueprint opens on."""

    CAMERA = "camera"
    DEPTH = "depth"
    WRIST = "wrist"

    @property
    def index(self) -> int:
        return list(CameraTab).index(self)


def affordance_display_colors() -> list[tuple[int, int, int]]:
    """RGB per IIT-AFF affordance id as recordings draw them: the paper's, but `support` (SUPPORT_DISPLAY_COLOR)."""
    colors = list(AFFORDANCE_COLORS)
    colors[AFFORDANCES.index("support")] = SUPPORT_DISPLAY_COLOR
    return colors


def affordance_annotations() -> rr.AnnotationContext:
    """IIT-AFF affordance ids with their names and display colours; background fully transparent (so that a
    segmentation image shows only the masks)."""
    colors = affordance_display_colors()
    classes = [rr.AnnotationInfo(id=0, label="background", color=(0, 0, 0, 0))]
    classes += [rr.AnnotationInfo(id=i, label=AFFORDANCES[i], color=tuple(colors[i]))
                for i in range(1, len(AFFORDANCES))]
    return rr.AnnotationContext(classes)


def _plot(name: str, origin: str, axis_range: tuple[float, float] | None = None,
          legend: rrb.Corner2D | None = rrb.Corner2D.RightTop, contents: list[str] | None = None
          ) -> rrb.TimeSeriesView:
    """A time series view of one unit; `legend` None hides the legend (a single series, named by the title)."""
    return rrb.TimeSeriesView(name=name, origin=origin, contents=contents or "$origin/**",
                              plot_legend=rrb.PlotLegend(legend, visible=legend is not None),
                              axis_y=rrb.ScalarAxis(range=axis_range) if axis_range is not None else None)


def _joint_plots() -> rrb.Horizontal:
    """Shoulder and elbow (q1-q4) beside the wrist (q5-q7): each legend fits its plot."""
    joints = [f"robot/joints/q{i}" for i in range(1, 8)]
    return rrb.Horizontal(_plot("Arm joints q1-q4 (rad)", "robot/joints", contents=joints[:4]),
                          _plot("Wrist joints q5-q7 (rad)", "robot/joints", contents=joints[4:]))


def _scene_views(framing: WorkspaceFraming) -> rrb.Tabs:
    workspace = rrb.Spatial3DView(
        name=WORKSPACE_VIEW, origin="world",
        eye_controls=rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=framing.eye,
                                       look_target=framing.look_at, eye_up=(0.0, 0.0, 1.0)))
    kitchen = rrb.Spatial3DView(name=KITCHEN_VIEW, origin="world")
    return rrb.Tabs(workspace, kitchen, active_tab=0)


def _perception_views(tab: CameraTab = CameraTab.CAMERA) -> list[rrb.Container | rrb.View]:
    """The camera tabs, the predicted and ground-truth masks over the RGB image they were made from, the legend.
    Each view shows the latest look at the time cursor; the look's label (`camera/look`) says which it was."""
    camera = rrb.Spatial2DView(
        name=CAMERA_VIEW, origin="camera",
        contents=["camera/rgb", "camera/rgb/detections", "camera/affordance_pred", "camera/look"],
        overrides={"camera/affordance_pred": rr.SegmentationImage.from_fields(opacity=OVERLAY_OPACITY)})
    depth = rrb.Spatial2DView(name="Depth (m)", origin="camera", contents=["camera/depth", "camera/look"])
    # the closed loop's look from the approach's first pose (its depth is what the bottle is fitted to)
    wrist = rrb.Horizontal(rrb.Spatial2DView(name=WRIST_VIEW, origin="wrist", contents=["wrist/rgb", "wrist/look"]),
                           rrb.Spatial2DView(name="Wrist camera depth (m)", origin="wrist", contents=["wrist/depth"]),
                           name="Wrist camera")
    on_rgb = {"camera/affordance_pred": rr.SegmentationImage.from_fields(opacity=MASK_OPACITY),
              "camera/affordance_gt": rr.SegmentationImage.from_fields(opacity=MASK_OPACITY)}
    predicted = rrb.Spatial2DView(name="Predicted affordances", origin="camera",
                                  contents=["camera/rgb", "camera/affordance_pred"], overrides=on_rgb)
    truth = rrb.Spatial2DView(name="Ground-truth affordances", origin="camera",
                              contents=["camera/rgb", "camera/affordance_gt"], overrides=on_rgb)
    legend = rrb.Spatial2DView(name="Affordance colours", origin="legend",
                               visual_bounds=rrb.VisualBounds2D(x_range=[-20.0, 1000.0], y_range=[-14.0, 30.0]))
    return [rrb.Tabs(camera, depth, wrist, active_tab=tab.index), rrb.Horizontal(predicted, truth), legend]


def _phase_log() -> rrb.TextLogView:
    """Phase starts, perception and outcome lines, body only: the times are in the text (the timeline column cut
    them short), a failure says so in its outcome line, and the entity path is always the same."""
    return rrb.TextLogView(
        name="Phases", origin="log/phases",
        columns=rrb.TextLogColumns(timeline_columns=[TimelineColumn(TIMELINE, visible=False)],
                                   text_log_columns=[TextLogColumn(TextLogColumnKind.LogLevel, visible=False),
                                                     TextLogColumn(TextLogColumnKind.Body),
                                                     TextLogColumn(TextLogColumnKind.EntityPath, visible=False)]),
        format_options=rrb.TextLogFormat(monospace_body=True))


def _liquid_plots(framing: WorkspaceFraming) -> rrb.Horizontal:
    """The whole episode's liquid fractions, and the same zoomed on the pour (the whole episode until it has one)."""
    whole = _plot(LIQUID_VIEW, "metrics", (-0.02, 1.45), rrb.Corner2D.LeftTop)
    window = framing.pour_window
    axis = None if window is None else rrb.TimeAxis(view_range=rr.TimeRange(
        start=rr.TimeRangeBoundary.absolute(seconds=window[0]), end=rr.TimeRangeBoundary.absolute(seconds=window[1])))
    pour = rrb.TimeSeriesView(name=POUR_VIEW, origin="metrics", plot_legend=rrb.PlotLegend(visible=False),
                              axis_y=rrb.ScalarAxis(range=(-0.02, 1.05)), axis_x=axis)
    return rrb.Horizontal(whole, pour)


def default_blueprint(framing: WorkspaceFraming = WorkspaceFraming(), time_panel: rrb.TimePanel | None = None,
                      camera_tab: CameraTab = CameraTab.CAMERA) -> rrb.Blueprint:
    """The layout sketched in the module docstring; `framing` places the workspace view's eye and the pour plot's
    window, `time_panel` replaces the time panel that follows the latest data, `camera_tab` is the camera tab it
    opens on."""
    text = rrb.Vertical(rrb.TextDocumentView(name=OUTCOME_VIEW, origin=OUTCOME_ENTITY), _phase_log(),
                        row_shares=[1, 5])
    left = rrb.Vertical(
        _scene_views(framing),
        rrb.Horizontal(_liquid_plots(framing), text, column_shares=[10, 11]),
        row_shares=[7, 4])
    right = rrb.Vertical(
        *_perception_views(camera_tab),
        _joint_plots(),
        rrb.Horizontal(_plot("Gripper width (mm)", "robot/gripper_width_mm", legend=None),
                       _plot("Tool position error (mm)", "control/tool_position_error_mm", legend=None),
                       _plot("Tool rotation error (deg)", "control/tool_rotation_error_deg", legend=None)),
        row_shares=[7, 4.5, 1.2, 5, 4.5])
    panel = time_panel or rrb.TimePanel(state="collapsed", timeline=TIMELINE,
                                        play_state=rrb.components.PlayState.Following)
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=[11, 9]), panel, collapse_panels=True)
