"""The tuning of target estimation, one frozen dataclass read from the scene YAML's `geometry:` section."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from perception.geometry.depth_change import DepthChangeParams
from strict_config import Between, Ordered

Percentile = Annotated[float, Between(0.0, 100.0)]
Fraction = Annotated[float, Between(0.0, 1.0)]


@dataclass(frozen=True)
class GeometryParams:
    """Tunable constants of target estimation (m unless said), read from the scene YAML's `geometry:` section
    (`pour.scene.load_geometry_params`, every number >= 0), where each one's reason is written;
    `finger_pad_half_height` is the robot's (`robot.finger_pad_half_height`)."""

    grasp_height_fraction: Fraction  # preferred grasp height, of the body (bottom to shoulder top)
    min_grasp_height: float  # the fingers' lowest height above the counter
    grasp_top_margin: float  # the fingers stay this far below the top of the wrap-grasp region
    gripper_max_width: float  # widest body the open fingers close on with clearance to spare
    profile_slice: float  # height of one slice of the measured body profile
    profile_min_points: int  # points a slice needs to give a radius
    finger_pad_half_height: float  # the finger pads touch this far above and below the grasp height
    grasp_straightness_tolerance: float  # radius spread over the pads within this of the best counts
    neck_height_prior: float  # mouth above the wrap-grasp top when the neck is not seen
    pour_mouth_clearance: float  # the mouth's height above the rim at full tilt (the pour point)
    wall_thickness_prior: float  # container wall: fitted mid-wall radius minus half of it
    rim_band: float  # top band of a container used for the opening fit
    rim_profile_band: float  # top of the rim band whose radius profile gives the opening's axis and radius
    rim_slice: float  # height of one slice of that profile
    max_opening_radius: float  # a fitted opening wider than this is a degenerate fit, not a container
    bottle_axis_margin: float  # points farther than radius + this from the bottle's axis are not the bottle's
    container_axis_margin: float  # a neighbour's points within outer radius + this of the container's axis are its
    extreme_percentile: Percentile  # a region's lowest / highest point: this percentile / 100 minus it (stray pixels)
    body_band_base_margin: float  # the body's circle is fitted above the base by this
    body_band_shoulder_margin: float  # and below the shoulder (where the body narrows to the neck) by this
    surface_ring_px: Annotated[tuple[int, int], Ordered]  # the counter around the bottle: pixels this many from its mask (inner, outer)
    base_surface_max_gap: float  # the counter there is the bottle's base when within this of its lowest points
    obstacle_surface_margin: float  # a neighbour's points less than this above the counter are the counter's
    remeasure_gate: float  # a second view's points farther than radius + this from the known axis are not the bottle's
    remeasure_max_residual: float  # a second view's fit whose median residual exceeds this saw something else
    container_unchanged: DepthChangeParams  # when the container's depth at a look before the pour is as it was
    surface_max_spread: float  # ring points farther than this from their median height are not the counter
    bottle_outlier_mads: float  # the bottle's points beyond median + this many MADs from their median are strays
    outlier_mads: float  # likewise for a container's and a neighbour's points
    neck_min_points: int  # neck points (near the body's axis) needed to measure the mouth instead of the prior
    neck_top_percentile: Percentile  # the mouth's height: this percentile of the neck points' heights
    neck_radius_percentile: Percentile  # the neck's outer radius: this percentile of their distances to the axis
    obstacle_radius_percentile: Percentile  # a round obstacle's radius: this percentile of its points' distances
    remeasure_grid_step: float  # spacing of the grid of axes a second view's fit starts from
    remeasure_grid_sample: int  # points (a seeded subsample) that score each axis of that grid
