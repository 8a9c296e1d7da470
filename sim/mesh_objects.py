"""Object families built from smooth triangle meshes: bottles, cups, bowls and pans revolved from a wall profile,
tools extruded from convex outlines. Each family is a parameter block in `scenes/kitchen_pour.yaml`
(``objects.<class>.families.<family>``) naming one of the shapes here and the ranges of its parameters.

A vessel is seen through one mesh per labelled part (outer wall, inner wall, neck, ...), so the rendered
segmentation labels each part with its affordance; it collides through hidden boxes, one per profile segment and
angular sector (`sim.shapes.wall_pieces`), and a visible floor disc. Its inner volume is the polygon those boxes
enclose. Tools are convex meshes that collide as they look. Frames: object origin at the base centre (vessels) or
where the handle meets the working part (tools), z up, metres.
"""

from __future__ import annotations

import math
from typing import Callable

import mujoco
import numpy as np

from scenes.iit_aff import OBJECT_ID
from sim.objects import (Footprint, ObjectGeometry, circle_chain, PartBuilder, sample_choice, sample_range,
                         sample_rgba, set_body_inertia)
from sim.shapes import (InnerVolume, Profile, ShapeError, TriangleMesh, annulus, blade_outline, ellipse_outline,
                        extrude, merge, nakiri_outline, paddle_outline, refine, revolve, rounded_rect_outline,
                        slanted_outline, wall_pieces)

MESH_STEP = 0.006  # m: the longest profile segment of a visual mesh (smooth at 640x480 from 1 m)
SEGMENTS = 48  # angular segments of a revolved visual mesh


def _revolved_part(parts: PartBuilder, name: str, affordance: str, profile: Profile, z0: float, z1: float,
                   rgba: list[float], sides: tuple[str, ...] = ("outer",)) -> None:
    """The visual surfaces of ``profile`` between heights z0 and z1 (m): its outer and/or inner wall."""
    for side in sides:
        r, z = profile.offset(+1.0 if side == "outer" else -1.0)
        zs = np.unique(np.concatenate([[z0, z1], z[(z > z0) & (z < z1)]]))
        rs = np.interp(zs, z, r)
        rr, zz = refine(rs, zs, MESH_STEP)
        parts.mesh(name, affordance, revolve(rr, zz, SEGMENTS, facing=+1.0 if side == "outer" else -1.0), rgba)


def _collision_wall(parts: PartBuilder, profile: Profile, sides: int) -> None:
    for piece in wall_pieces(profile, sides):
        parts.add("wall", None, mujoco.mjtGeom.mjGEOM_BOX, list(piece.half_size), piece.centre, piece.quat,
                  collide=True, visible=False)


def _floor(parts: PartBuilder, affordance: str, profile: Profile, rgba: list[float]) -> float:
    """A visible floor disc under the wall, from the counter (z = 0) to the wall's foot; returns its radius."""
    radius = float(profile.offset(+1.0)[0][0])
    parts.add("floor", affordance, mujoco.mjtGeom.mjGEOM_CYLINDER, [radius, profile.height[0] / 2],
              [0.0, 0.0, profile.height[0] / 2], rgba=rgba)
    return radius


def _start_vessel(spec: mujoco.MjSpec, body: mujoco.MjsBody, prefix: str, p: dict, rng: np.random.Generator,
                  kind: str, profile: Profile, floor_affordance: str
                  ) -> tuple[ObjectGeometry, PartBuilder, list[float]]:
    """What every revolved vessel starts with: its geometry record, its colour, the hidden collision wall and
    the visible floor."""
    g = ObjectGeometry(kind, OBJECT_ID[kind], Footprint([(0.0, 0.0, profile.max_outer_radius)]),
                       float(profile.height[-1]))
    rgba = sample_rgba(rng, p)
    parts = PartBuilder(body, prefix, p, g, spec)
    _collision_wall(parts, profile, int(p["sides"]))
    _floor(parts, floor_affordance, profile, rgba)
    return g, parts, rgba


def _band_colour(rng: np.random.Generator, p: dict, rgba: list[float]) -> list[float]:
    """A second colour for a decorative band (a bottle's label, a cup's stripe), or the object's own."""
    if rng.uniform() < float(p.get("band_probability", 0.0)):
        return sample_rgba(rng, {"color_hue": [0.0, 1.0], "color_saturation": [0.0, 0.9],
                                 "color_value": [0.3, 1.0]})
    return rgba


# ---------------------------------------------------------------------------------------------------- bottles
def bottle_profile(p: dict, rng: np.random.Generator) -> tuple[Profile, float, float, float]:
    """A bottle's mid-wall profile from its sampled parameters; also returns (body top, neck bottom, opening).

    Body: outer radius ``body_radius`` (at its widest) up to ``body_height``, bulging by ``belly`` (0: a straight
    cylinder; 0.2: the ends 20% narrower than the widest point at 45% of the height); a cosine shoulder of
    ``shoulder_height`` narrowing to the neck; a straight neck of inner radius ``neck_radius``. The bulge is
    quartic: the middle of the body stays nearly straight, its ends round off (a barrel, a flask).
    """
    t = sample_range(rng, p["wall_thickness"])
    body_r = sample_range(rng, p["body_radius"]) - t / 2
    body_h = sample_range(rng, p["body_height"])
    belly = sample_range(rng, p["belly"])
    shoulder_h = sample_range(rng, p["shoulder_height"])
    opening = sample_range(rng, p["neck_radius"])
    neck_h = sample_range(rng, p["neck_height"])
    neck_r = opening + t / 2
    if neck_r >= body_r * (1 - belly):
        raise ShapeError(f"bottle neck_radius {opening:.3f} m is not narrower than its body")
    r, z = [], []
    n_body = 1 if belly == 0 else 8
    for s in np.linspace(0.0, 1.0, n_body + 1):
        q = ((s - 0.45) / 0.55) ** 4 if s >= 0.45 else ((0.45 - s) / 0.45) ** 4
        r.append(body_r * (1 - belly * q))
        z.append(t + (body_h - t) * s)
    r_top = r[-1]
    for u in np.linspace(0.0, 1.0, 5)[1:]:
        r.append(neck_r + (r_top - neck_r) * (1 + math.cos(math.pi * u)) / 2)
        z.append(body_h + shoulder_h * u)
    r.append(neck_r)
    z.append(body_h + shoulder_h + neck_h)
    return Profile(np.asarray(r), np.asarray(z), t), body_h, body_h + shoulder_h, opening


def build_mesh_bottle(spec: mujoco.MjSpec, body: mujoco.MjsBody, prefix: str, p: dict,
                      rng: np.random.Generator) -> ObjectGeometry:
    profile, body_top, neck_bottom, opening = bottle_profile(p, rng)
    aff = p["affordances"]
    height, outer = float(profile.height[-1]), profile.max_outer_radius
    g, parts, rgba = _start_vessel(spec, body, prefix, p, rng, "bottle", profile, aff["bottom"])
    # body with an optional label band, shoulder, neck (outside, inside and the lip)
    band = _band_colour(rng, p, rgba)
    z_lo, z_hi = sorted(rng.uniform(0.25, 0.8, 2) * body_top)
    if band is not rgba and z_hi - z_lo > 0.02:
        for z0, z1, colour in ((profile.height[0], z_lo, rgba), (z_lo, z_hi, band), (z_hi, body_top, rgba)):
            _revolved_part(parts, "body", aff["body"], profile, z0, z1, colour)
    else:
        _revolved_part(parts, "body", aff["body"], profile, profile.height[0], body_top, rgba)
    _revolved_part(parts, "shoulder", aff["shoulder"], profile, body_top, neck_bottom, rgba)
    _revolved_part(parts, "neck", aff["neck"], profile, neck_bottom, height, rgba, sides=("outer", "inner"))
    r_out, _ = profile.offset(+1.0)
    r_in, _ = profile.offset(-1.0)
    parts.mesh("neck", aff["neck"], annulus(float(r_in[-1]), float(r_out[-1]), height, SEGMENTS), rgba)
    g.mass = sample_range(rng, p["mass"])
    set_body_inertia(body, g.mass, (0.0, 0.0, height * 0.4), (2 * outer, 2 * outer, height))
    g.inner = InnerVolume.of_profile(profile, int(p["sides"]))
    g.outer_radius, g.opening_radius, g.wrap_grasp_top = outer, opening, neck_bottom
    g.outer_radii, g.outer_heights = profile.offset(+1.0)
    return g


# ---------------------------------------------------------------------------------------------------- vessels
WALLS = ("straight", "hemisphere", "flared")


def vessel_profile(p: dict, rng: np.random.Generator) -> Profile:
    """An open container's mid-wall profile. ``radius`` is the inner radius at the rim, ``floor_radius_ratio``
    the inner floor radius over it; ``wall`` shapes the curve between them: a straight line (cups, pans, a
    conical bowl), a hemisphere-like arc that meets the floor at 60 degrees, or a flare (vertical at the floor,
    opening out towards the rim)."""
    t = sample_range(rng, p["wall_thickness"])
    rim_inner = sample_range(rng, p["radius"])
    rim = rim_inner + t / 2
    floor = rim_inner * sample_range(rng, p["floor_radius_ratio"]) + t / 2
    height = sample_range(rng, p["height"])
    wall = p["wall"]
    if wall == "straight":
        s = np.array([0.0, 1.0])
        r, z = floor + (rim - floor) * s, t + (height - t) * s
    elif wall == "hemisphere":
        phi0 = math.radians(30.0)
        phi = np.linspace(phi0, math.pi / 2, 6)
        r = floor + (rim - floor) * (np.sin(phi) - math.sin(phi0)) / (1 - math.sin(phi0))
        z = t + (height - t) * (math.cos(phi0) - np.cos(phi)) / math.cos(phi0)
    elif wall == "flared":
        u = np.linspace(0.0, 1.0, 5)
        r, z = floor + (rim - floor) * u**2, t + (height - t) * u
    else:
        raise ShapeError(f"wall '{wall}' is not one of {list(WALLS)}")
    return Profile(np.asarray(r), np.asarray(z), t)


def _mug_handle(parts: PartBuilder, affordance: str, profile: Profile, p: dict, rng: np.random.Generator,
                rgba: list[float]) -> list[tuple[float, float, float]]:
    """A C-shaped handle on the +x side: capsules along a half ellipse from near the rim down the wall."""
    radius = sample_range(rng, p["handle_radius"])
    reach = sample_range(rng, p["handle_reach"])
    height = float(profile.height[-1])
    z_top, z_bottom = height * 0.82, height * 0.25
    r_out, z_out = profile.offset(+1.0)
    pts = []
    for a in np.linspace(0.0, math.pi, 7):
        zc = (z_top + z_bottom) / 2 + (z_top - z_bottom) / 2 * math.cos(a)
        x = float(np.interp(zc, z_out, r_out)) - radius * 0.5 + reach * math.sin(a)
        pts.append((x, zc))
    for (x0, z0), (x1, z1) in zip(pts[:-1], pts[1:]):
        length = math.hypot(x1 - x0, z1 - z0)
        tilt = math.atan2(x1 - x0, z1 - z0)
        quat = [math.cos(tilt / 2), 0.0, math.sin(tilt / 2), 0.0]
        parts.add("handle", affordance, mujoco.mjtGeom.mjGEOM_CAPSULE, [radius, length / 2],
                  [(x0 + x1) / 2, 0.0, (z0 + z1) / 2], quat, rgba=rgba)
    x_far = max(x for x, _ in pts) + radius
    return [(x_far - radius * 1.5, 0.0, radius * 2.5)]


def _pan_handle(parts: PartBuilder, affordance: str, profile: Profile, p: dict, rng: np.random.Generator,
                rgba: list[float]) -> list[tuple[float, float, float]]:
    """A straight handle along +x from below the rim, raised by ``handle_angle`` (rad) above the horizontal."""
    radius = sample_range(rng, p["handle_radius"])
    length = sample_range(rng, p["handle_length"])
    angle = sample_range(rng, p["handle_angle"])
    height = float(profile.height[-1])
    x0 = profile.max_outer_radius - radius
    z0 = height * 0.7
    direction = np.array([math.cos(angle), 0.0, math.sin(angle)])
    centre = np.array([x0, 0.0, z0]) + direction * length / 2
    tilt = math.pi / 2 - angle  # the capsule's axis (z) turned towards +x
    parts.add("handle", affordance, mujoco.mjtGeom.mjGEOM_CAPSULE, [radius, length / 2], centre,
              [math.cos(tilt / 2), 0.0, math.sin(tilt / 2), 0.0], rgba=rgba)
    x1 = x0 + length * math.cos(angle)
    return circle_chain(x0, x1, radius * 1.3)


def build_mesh_vessel(spec: mujoco.MjSpec, body: mujoco.MjsBody, prefix: str, p: dict,
                      rng: np.random.Generator) -> ObjectGeometry:
    """A cup, bowl or pan: floor disc, inner and outer walls (and rim), optionally a mug's or a pan's handle."""
    kind = p["class"]
    profile = vessel_profile(p, rng)
    aff = p["affordances"]
    height, outer = float(profile.height[-1]), profile.max_outer_radius
    g, parts, rgba = _start_vessel(spec, body, prefix, p, rng, kind, profile, aff["floor"])
    band = _band_colour(rng, p, rgba)
    z_band = height - (height - profile.height[0]) * float(rng.uniform(0.15, 0.35))
    if band is not rgba:
        _revolved_part(parts, "outer", aff["outer"], profile, profile.height[0], z_band, rgba)
        _revolved_part(parts, "outer", aff["outer"], profile, z_band, height, band)
    else:
        _revolved_part(parts, "outer", aff["outer"], profile, profile.height[0], height, rgba)
    _revolved_part(parts, "inner", aff["inner"], profile, profile.height[0], height, rgba, sides=("inner",))
    r_out, _ = profile.offset(+1.0)
    r_in, _ = profile.offset(-1.0)
    parts.mesh("inner", aff["inner"], annulus(0.0, float(r_in[0]), float(profile.height[0]) + 1e-4, SEGMENTS), rgba)
    parts.mesh("outer", aff["outer"], annulus(float(r_in[-1]), float(r_out[-1]), height, SEGMENTS), band)
    handle = p.get("handle", "none")
    if handle != "none":
        handle_rgba = sample_rgba(rng, p, "handle_color_value") if "handle_color_value" in p else rgba
        add_handle = {"mug": _mug_handle, "pan": _pan_handle}[handle]
        g.footprint.circles += add_handle(parts, aff["handle"], profile, p, rng, handle_rgba)
    g.mass = sample_range(rng, p["mass"])
    set_body_inertia(body, g.mass, (0.0, 0.0, height * 0.35), (2 * outer, 2 * outer, height))
    g.inner = InnerVolume.of_profile(profile, int(p["sides"]))
    g.outer_radius = outer
    g.outer_radii, g.outer_heights = profile.offset(+1.0)
    return g


# ---------------------------------------------------------------------------------------------------- tools
# A flat head's outline (m, along +x from the handle's end) from its length, width and neck width, the family's
# parameters and the scene's generator, which draws the head's own keys (`sim.families.HEAD_KEYS`).
FlatOutline = Callable[[float, float, float, dict, np.random.Generator], np.ndarray]
FLAT_HEADS: dict[str, FlatOutline] = {
    "blade": lambda length, width, neck, p, rng: blade_outline(length, width, sample_range(rng, p["tip_drop"])),
    "nakiri": lambda length, width, neck, p, rng: nakiri_outline(length, width),
    "cleaver": lambda length, width, neck, p, rng: rounded_rect_outline(0.0, length, width / 2, 0.2 * width),
    "turner": lambda length, width, neck, p, rng: np.array(
        [[0.0, -neck / 2], [length * 0.25, -width / 2], [length, -width / 2], [length, width / 2],
         [length * 0.25, width / 2], [0.0, neck / 2]]),
    "paddle": lambda length, width, neck, p, rng: paddle_outline(length, width, neck,
                                                                 sample_range(rng, p["end_depth"])),
    "slanted": lambda length, width, neck, p, rng: slanted_outline(length, width, neck, sample_range(rng, p["slant"])),
    "oval": lambda length, width, neck, p, rng: ellipse_outline(length / 2, width / 2, centre_x=length / 2),
}
BULKY_HEADS = ("block", "mallet")  # a box or a cylinder across the handle's end
HEADS = (*FLAT_HEADS, *BULKY_HEADS)
HANDLE_SECTIONS = ("round", "square", "oval")


def _handle(parts: PartBuilder, affordance: str, section: str, length: float, width: float, thick: float,
            rgba: list[float]) -> None:
    """A handle along -x from x = 0, lying on the counter, with a round, square or oval cross-section."""
    if section == "round":
        radius = thick / 2
        parts.add("handle", affordance, mujoco.mjtGeom.mjGEOM_CAPSULE, [radius, max(length / 2 - radius, 1e-3)],
                  [-length / 2, 0.0, radius], [math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0], rgba=rgba)
    elif section == "square":
        parts.add("handle", affordance, mujoco.mjtGeom.mjGEOM_BOX, [length / 2, width / 2, thick / 2],
                  [-length / 2, 0.0, thick / 2], rgba=rgba)
    elif section == "oval":
        # an ellipse in (y, z) extruded along x: (a, b, c) -> (y, z, x) is a cyclic (orientation-keeping) swap
        ell = ellipse_outline(width / 2, thick / 2, n=20)
        m = extrude(ell, -length, 0.0)
        v = m.vertices[:, [2, 0, 1]] + np.array([0.0, 0.0, thick / 2])
        parts.mesh("handle", affordance, TriangleMesh(v, m.faces), rgba, collide=True)
    else:
        raise ShapeError(f"handle_section '{section}' is not one of {list(HANDLE_SECTIONS)}")


def build_mesh_tool(spec: mujoco.MjSpec, body: mujoco.MjsBody, prefix: str, p: dict,
                    rng: np.random.Generator) -> ObjectGeometry:
    """A knife, spatula or hammer lying on the counter: a handle along -x and its working part along +x."""
    kind = p["class"]
    aff = p["affordances"]
    part = "blade" if kind == "knife" else "head"
    handle_len = sample_range(rng, p["handle_length"])
    handle_w = sample_range(rng, p["handle_width"])
    handle_t = sample_range(rng, p["handle_thickness"])
    head_len = sample_range(rng, p["head_length"])
    head_w = sample_range(rng, p["head_width"])
    head_t = sample_range(rng, p["head_thickness"])
    g = ObjectGeometry(kind, OBJECT_ID[kind], Footprint([]), max(handle_t, head_t))
    parts = PartBuilder(body, prefix, p, g, spec)
    handle_rgba = sample_rgba(rng, {"color_value": p["color_value"], "color_saturation": [0.3, 0.8]})
    head_rgba = sample_rgba(rng, {"color_value": [0.55, 0.85], "color_saturation": [0.0, 0.1]})
    _handle(parts, aff["handle"], sample_choice(rng, p["handle_section"]), handle_len, handle_w, handle_t, handle_rgba)
    head = p["head"]
    if head in FLAT_HEADS:
        outline = FLAT_HEADS[head](head_len, head_w, min(handle_w, head_w) * 0.8, p, rng)
        parts.mesh(part, aff[part], extrude(outline, 0.0, head_t), head_rgba, collide=True)
        g.footprint.circles = circle_chain(-handle_len, 0.0, handle_w) + circle_chain(0.0, head_len, head_w / 2)
        extent = (handle_len + head_len, max(head_w, handle_w), g.height)
        com_x = (head_len - handle_len) / 2
    elif head in BULKY_HEADS:
        # the head crosses the handle's end: head_length along y, head_width along x
        if head == "block":
            parts.add(part, aff[part], mujoco.mjtGeom.mjGEOM_BOX, [head_w / 2, head_len / 2, head_t / 2],
                      [head_w / 2, 0.0, head_t / 2], rgba=head_rgba)
        else:
            parts.add(part, aff[part], mujoco.mjtGeom.mjGEOM_CYLINDER, [head_t / 2, head_len / 2],
                      [head_t / 2, 0.0, head_t / 2], [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0],
                      rgba=head_rgba)
        g.footprint.circles = (circle_chain(-handle_len, 0.0, handle_w)
                               + [(head_w / 2, 0.0, head_len / 2 * 1.1)])
        extent = (handle_len + head_w, head_len, g.height)
        com_x = 0.0
    else:
        raise ShapeError(f"head '{head}' is not one of {list(HEADS)}")
    g.mass = sample_range(rng, p["mass"])
    set_body_inertia(body, g.mass, (com_x, 0.0, g.height / 2), extent)
    return g


MeshBuilder = Callable[[mujoco.MjSpec, mujoco.MjsBody, str, dict, np.random.Generator], ObjectGeometry]
MESH_BUILDERS: dict[str, MeshBuilder] = {"bottle": build_mesh_bottle, "vessel": build_mesh_vessel,
                                         "tool": build_mesh_tool}
