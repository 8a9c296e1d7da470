"""The default Rerun layout of an episode recording, and the display styles its views rely on.

Layout (tabs, one click apart, are marked |):

    +---------------------------------+--------------------------------------------+
    | Workspace 3D | Whole kitchen 3D | Camera + detections + affordances | Depth | Wrist camera |
    |                                 +----------------------+---------------------+
    |                                 | Predicted            | Ground truth        |
    |                                 +----------------------+---------------------+
    |                                 | Affordance colours (legend)                |
    +----------------------+----------+--------------------------------------------+
    |                      |          | Joints (rad)                               |
    | Liquid (fraction)    | Phases   +--------------+--------------+--------------+
    |                      |          | Gripper (m)  | Tool (mm)    | Tool (deg)   |
    +----------------------+----------+--------------+--------------+--------------+

Every plot holds one unit. The workspace view looks at the stove top from the front right, where the grasp and the
pour are both in sight; the whole-kitchen tab frames everything.
"""

from __future__ import annotations

import enum

import rerun as rr
import rerun.blueprint as rrb
from rerun.blueprint.encodings import TextLogColumn, TextLogColumnKind, TimelineColumn

from scenes.iit_aff import AFFORDANCE_COLORS, AFFORDANCES

TIMELINE = "sim_time"

# Eye of the workspace view (world frame, m): from the front right of the stove top, slightly above the pour.
WORKSPACE_EYE = (1.1, 0.35, 2.1)
WORKSPACE_LOOK_AT = (-0.05, 0.5, 1.68)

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
    "robot/gripper_width": ("gripper width (m)", (200, 200, 200)),
    "control/tool_position_error_mm": ("tool position error (mm)", (31, 119, 180)),
    "control/tool_rotation_error_deg": ("tool rotation error (deg)", (148, 103, 189)),
    **{f"robot/joints/q{i + 1}": (f"q{i + 1} (rad)", JOINT_COLORS[i]) for i in range(7)},
}

# View names (the read-back test checks them).
WORKSPACE_VIEW = "Workspace (3D)"
KITCHEN_VIEW = "Whole kitchen (3D)"
CAMERA_VIEW = "Camera: detections + predicted affordances"
WRIST_VIEW = "Wrist camera at the approach"
OVERLAY_OPACITY = 0.55  # of the predicted affordances over the camera image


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


def _scene_views() -> rrb.Tabs:
    workspace = rrb.Spatial3DView(
        name=WORKSPACE_VIEW, origin="world",
        eye_controls=rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=WORKSPACE_EYE,
                                       look_target=WORKSPACE_LOOK_AT, eye_up=(0.0, 0.0, 1.0)))
    kitchen = rrb.Spatial3DView(name=KITCHEN_VIEW, origin="world")
    return rrb.Tabs(workspace, kitchen, active_tab=0)


def _perception_views(perception_time: float | None, tab: CameraTab = CameraTab.CAMERA
                      ) -> list[rrb.Container | rrb.View]:
    seen = f" at t = {perception_time:.2f} s" if perception_time is not None else ""
    camera = rrb.Spatial2DView(
        name=CAMERA_VIEW + seen, origin="camera",
        contents=["camera/rgb", "camera/rgb/detections", "camera/affordance_pred"],
        overrides={"camera/affordance_pred": rr.SegmentationImage.from_fields(opacity=OVERLAY_OPACITY)})
    depth = rrb.Spatial2DView(name="Depth (m)" + seen, origin="camera/depth")
    # the closed loop's look from the approach's first pose (its depth is what the bottle is fitted to)
    wrist = rrb.Horizontal(rrb.Spatial2DView(name=WRIST_VIEW, origin="wrist/rgb"),
                           rrb.Spatial2DView(name="Wrist camera depth (m)", origin="wrist/depth"),
                           name="Wrist camera")
    predicted = rrb.Spatial2DView(name="Predicted affordances", origin="camera/affordance_pred")
    truth = rrb.Spatial2DView(name="Ground-truth affordances", origin="camera/affordance_gt")
    legend = rrb.Spatial2DView(name="Affordance colours", origin="camera/legend",
                               visual_bounds=rrb.VisualBounds2D(x_range=[50.0, 950.0], y_range=[-12.0, 34.0]))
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


def default_blueprint(perception_time: float | None = None, time_panel: rrb.TimePanel | None = None,
                      camera_tab: CameraTab = CameraTab.CAMERA) -> rrb.Blueprint:
    """The layout sketched in the module docstring; `perception_time` (s) names when the camera views were seen,
    `time_panel` sets the time panel (the screenshot script makes it follow the latest data), `camera_tab` the
    camera tab it opens on."""
    left = rrb.Vertical(
        _scene_views(),
        rrb.Horizontal(_plot("Liquid (fraction of particles)", "metrics", (-0.02, 1.45), rrb.Corner2D.LeftTop),
                       _phase_log(), column_shares=[1, 1]),
        row_shares=[7, 4])
    right = rrb.Vertical(
        *_perception_views(perception_time, camera_tab),
        _joint_plots(),
        rrb.Horizontal(_plot("Gripper width (m)", "robot/gripper_width", (0.0, 0.085), legend=None),
                       _plot("Tool position error (mm)", "control/tool_position_error_mm", legend=None),
                       _plot("Tool rotation error (deg)", "control/tool_rotation_error_deg", legend=None)),
        row_shares=[7, 4.5, 1.6, 5, 4.5])
    panels = [time_panel] if time_panel is not None else []
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=[11, 9]), *panels, collapse_panels=True)
