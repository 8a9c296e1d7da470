"""control.pour_path: the tilting bottle's lowest mouth heights keep every point of it clear of the rim, and no
higher than that needs; the perceived bottle's outline; the pour motion follows the heights."""

from __future__ import annotations

import math

import mink
import numpy as np
import pytest

from control.motion import PourMotion
from control.pour_path import BottleOutline, MouthHeights, bottle_outline, clear_mouth_heights
from perception.geometry import BottleEstimate

RIM, FLOOR, OPENING, MARGIN, END = 1.70, 1.72, 0.04, 0.01, 1.73
WINE = BottleOutline(np.array([0.0, 0.06, 0.09, 0.23]), np.array([0.017, 0.017, 0.036, 0.036]))
JAR = BottleOutline(np.array([0.0, 0.015, 0.03, 0.12]), np.array([0.026, 0.026, 0.037, 0.037]))


def _surface_heights(outline: BottleOutline, tilt: float, mouth_z: float):
    """Horizontal distance from the mouth and height of points on the bottle's surface, tilted by `tilt` about
    the world y axis through its mouth (an independent construction: rotate the upright surface)."""
    u = np.linspace(0.0, outline.length, 400)
    r = np.interp(u, outline.distance, outline.radius)
    phi = np.linspace(0.0, 2 * np.pi, 90, endpoint=False)
    uu, pp = np.meshgrid(u, phi)
    rr = np.interp(uu, outline.distance, outline.radius)
    upright = np.stack([rr * np.cos(pp), rr * np.sin(pp), -uu], axis=-1).reshape(-1, 3)  # mouth at the origin
    assert len(r) == 400
    pts = upright @ mink.SO3.from_y_radians(tilt).as_matrix().T + [0.0, 0.0, mouth_z]
    return np.hypot(pts[:, 0], pts[:, 1]), pts[:, 2]


@pytest.mark.parametrize("outline", [WINE, JAR], ids=["wine", "jar"])
def test_every_point_of_the_tilting_bottle_clears_the_rim_and_no_higher_than_needed(outline):
    angle = math.radians(140)
    heights = clear_mouth_heights(angle, outline, FLOOR, RIM, OPENING, END, MARGIN)
    assert np.all(np.diff(heights.z) <= 1e-12), "the mouth only descends while tilting"
    assert heights.z[-1] == pytest.approx(END)
    # upright the base just clears; the first degrees of tilt lower its edge by up to its radius
    assert FLOOR + outline.length - 1e-3 <= heights.z[0] <= FLOOR + outline.length + outline.radius.max()
    slack = []
    for s, z in zip(heights.s, heights.z):
        dist, height = _surface_heights(outline, s * angle, z)
        beyond = dist > OPENING - MARGIN
        assert np.all(height[beyond] >= FLOOR - 1.5e-3), f"a point beyond the opening below the floor at s={s}"
        assert np.all(height[~beyond] >= RIM - 1.5e-3), f"a point over the opening below the rim at s={s}"
        slack.append(min(np.min(height[beyond] - FLOOR, initial=np.inf), np.min(height[~beyond] - RIM,
                                                                               initial=np.inf)))
    slack = np.array(slack)
    # Where the mouth is above the pour point, the bottle touches its constraint somewhere at that tilt or later
    # (the heights are made non-increasing): never more than a few mm of room to spare at the knot that sets it.
    above_end = heights.z > END + 1e-6
    assert np.min(slack[above_end]) < 2e-3
    # The long-necked bottle is low before the liquid flows (past 100 degrees): within 2 cm of the pour point.
    if outline is WINE:
        assert heights.at(110 / 140) < END + 0.02


def test_a_linear_descent_would_have_kept_the_mouth_high():
    """What the heights change: halfway through the tilt the old linear descent held the wine bottle's mouth
    ~7 cm above the pour point (where it flowed out and overshot cups); the clearance rule is far lower."""
    angle = math.radians(140)
    heights = clear_mouth_heights(angle, WINE, FLOOR, RIM, OPENING, END, MARGIN)
    linear = MouthHeights.linear(heights.z[0], END)
    s = 120 / 140
    assert linear.at(s) - END > 0.025
    assert heights.at(s) - END < 0.005


def test_a_narrow_opening_keeps_the_wide_bottle_higher():
    angle = math.radians(140)
    wide = clear_mouth_heights(angle, JAR, FLOOR, RIM, 0.10, END, MARGIN)
    narrow = clear_mouth_heights(angle, JAR, FLOOR, RIM, 0.03, END, MARGIN)
    assert np.all(narrow.z >= wide.z - 1e-12)
    assert np.max(narrow.z - wide.z) > 0.005


def test_outline_of_a_perceived_bottle_is_neck_then_measured_body():
    b = BottleEstimate(axis_xy=np.array([0.0, 0.5]), bottom_z=1.60, top_z=1.82, radius=0.033, shoulder_z=1.76,
                       profile_z=np.array([1.61, 1.65, 1.70, 1.75]), profile_radius=np.array([0.03, 0.033, 0.032,
                                                                                              0.02]),
                       neck_radius=0.016)
    o = bottle_outline(b)
    assert o.length == pytest.approx(0.22)
    assert np.interp(0.03, o.distance, o.radius) == pytest.approx(0.016)  # in the neck
    assert np.interp(0.17, o.distance, o.radius) == pytest.approx(0.033)  # the profile at z 1.65
    assert o.radius[-1] == pytest.approx(0.03)  # the base keeps the lowest slice's radius
    # Neither neck nor profile seen: a cylinder of the widest radius below a neck of that radius too.
    bare = bottle_outline(BottleEstimate(np.array([0.0, 0.5]), 1.60, 1.82, 0.033, 1.76))
    assert np.allclose(bare.radius, 0.033)


def test_outline_rejects_a_bad_shape():
    with pytest.raises(ValueError):
        BottleOutline(np.array([0.0, 0.1, 0.05]), np.array([0.02, 0.03, 0.03]))
    with pytest.raises(ValueError):
        BottleOutline(np.array([0.0, 0.1]), np.array([0.02, 0.0]))


def test_pour_motion_follows_its_mouth_heights():
    start = mink.SE3.from_rotation_and_translation(mink.SO3.from_x_radians(0.3), np.array([0.1, 0.5, 1.8]))
    mouth_in_tool = np.array([-0.1, 0.0, 0.03])
    m0, m1 = np.array([0.0, 0.55, 1.95]), np.array([0.02, 0.56, 1.75])
    heights = MouthHeights(np.array([0.0, 0.5, 1.0]), np.array([1.95, 1.76, 1.75]))
    pm = PourMotion(start, mouth_in_tool, np.array([1.0, 0.0, 0.0]), math.radians(140), m0, m1, 3.0,
                    mouth_heights=heights)
    for s in (0.0, 0.25, 0.5, 0.8, 1.0):
        mouth = pm.pose_at(s).apply(mouth_in_tool)
        assert np.allclose(mouth[:2], ((1 - s) * m0 + s * m1)[:2], atol=1e-9)
        assert mouth[2] == pytest.approx(heights.at(s), abs=1e-9)
    back = pm.reversed(2.0)
    assert back.duration == 2.0 and back.mouth_heights is heights
    assert np.allclose(back.pose(0.0).translation(), pm.pose(3.0).translation())


def test_the_hand_that_tilts_with_the_bottle_keeps_clear_and_may_hang_low_beyond_the_container():
    """A point of the hand 5 cm beside the mouth (towards where the base swings) and 6 cm along the tilt axis: at
    full tilt it hangs 3.2 cm below the mouth. Over the container's wall it holds the mouth up; beyond the
    container's outer radius only the surroundings count."""
    angle = math.radians(140)
    hand = np.array([[-0.05, 0.06, 0.0]])
    bare = clear_mouth_heights(angle, WINE, FLOOR, RIM, OPENING, END, MARGIN)
    over_wall = clear_mouth_heights(angle, WINE, FLOOR, RIM, OPENING, END, MARGIN, held_points=hand)
    for s, z in zip(over_wall.s, over_wall.z):  # an independent rotation of the point about the tilt axis
        point = mink.SO3.from_y_radians(-s * angle).apply(hand[0]) + [0.0, 0.0, z]
        assert point[2] >= FLOOR - 1e-9
    assert over_wall.z[-1] == pytest.approx(FLOOR + 0.05 * math.sin(angle)) and bare.z[-1] == pytest.approx(END)
    past_cup = clear_mouth_heights(angle, WINE, FLOOR, RIM, OPENING, END, MARGIN, held_points=hand,
                                   outer_radius=0.045, surround_z=1.62)
    assert past_cup.z[-1] == pytest.approx(END)  # 7 cm out, past a 4.5 cm cup: the counter is far below
    assert np.all(past_cup.z <= over_wall.z + 1e-12)  # beyond the container the bottle may swing lower too
