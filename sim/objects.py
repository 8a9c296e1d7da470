"""Procedural task objects built into an `mujoco.MjSpec` body, each geom labelled with an IIT-AFF affordance.

Every builder takes the object's parameter block from `scenes/kitchen_pour.yaml` and a random generator, adds
geoms to an (already created) free body whose origin sits at the object's base centre, and returns an
`ObjectGeometry` describing what the simulator needs later (inner volume for liquid metrics, footprint for the
placement sampler, which geom carries which affordance).

Hollow objects collide through convex boxes (walls) and cylinders (floors). Where the inside and the outside of a
wall carry different affordances (a cup's inner wall is `contain`, its outside `w-grasp`), the collision wall is
hidden (geom group 3) and two thin visual slabs, one per side, carry the labels.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from scenes.iit_aff import AFFORDANCE_ID, OBJECT_ID
from sim.shapes import InnerVolume, TriangleMesh, quat_z_then_y

VISUAL_GROUP = 2
COLLISION_GROUP = 3


@dataclass
class Footprint:
    """Circles (object frame xy offset in m, radius in m) whose union covers the object seen from above."""

    circles: list[tuple[float, float, float]]


@dataclass
class ObjectGeometry:
    """What the simulator needs to know about one built object. Lengths in metres, in the object's frame."""

    kind: str
    class_id: int
    footprint: Footprint
    height: float
    geom_affordance: dict[str, int] = field(default_factory=dict)  # geom name -> affordance id
    # Containers and the bottle: the volume that holds liquid (None for tools).
    inner: InnerVolume | None = None
    outer_radius: float = 0.0  # widest outer radius of a vessel's wall about its axis
    opening_radius: float = 0.0  # bottle only: inner radius of the neck
    wrap_grasp_top: float = 0.0  # bottle only: height of the top of its wrap-grasp region (the neck's foot)
    # The outer surface's radius by height (knots, linear between): for checking what perception measures.
    outer_heights: np.ndarray | None = None
    outer_radii: np.ndarray | None = None
    mass: float = 0.0
    family: str = ""

    def outer_radius_at(self, z: float) -> float:
        """Outer radius (m) of a vessel's wall at height z (m, object frame)."""
        return float(np.interp(z, self.outer_heights, self.outer_radii))

    @property
    def floor_height(self) -> float:
        return self.inner.floor_z if self.inner is not None else 0.0

    @property
    def rim_height(self) -> float:
        return self.inner.rim_z if self.inner is not None else 0.0

    @property
    def inner_floor_radius(self) -> float:
        """Apothem of the inside at the floor (m)."""
        return float(self.inner.apothems[0]) if self.inner is not None else 0.0

    @property
    def inner_rim_radius(self) -> float:
        """Apothem of the inside at the rim (m)."""
        return float(self.inner.apothems[-1]) if self.inner is not None else 0.0


def sample_range(rng: np.random.Generator, value) -> float:
    """A YAML value is either a number or a [low, high] range sampled uniformly."""
    if isinstance(value, (list, tuple)):
        low, high = float(value[0]), float(value[1])
        return float(rng.uniform(low, high))
    return float(value)


def sample_choice(rng: np.random.Generator, value) -> str:
    """A YAML list of words is a choice drawn uniformly; a single word is itself."""
    if isinstance(value, (list, tuple)):
        return str(value[int(rng.integers(len(value)))])
    return str(value)


def sample_rgba(rng: np.random.Generator, params: dict, value_key: str = "color_value") -> list[float]:
    hue = sample_range(rng, params.get("color_hue", [0.0, 1.0]))
    sat = sample_range(rng, params.get("color_saturation", [0.0, 0.15]))
    val = sample_range(rng, params.get(value_key, [0.3, 0.9]))
    r, g, b = colorsys.hsv_to_rgb(hue % 1.0, sat, val)
    return [r, g, b, 1.0]


class PartBuilder:
    """Adds named, labelled geoms to one body and remembers each geom's affordance."""

    def __init__(self, body: mujoco.MjsBody, prefix: str, params: dict, geometry: ObjectGeometry,
                 spec: mujoco.MjSpec | None = None):
        self.body = body
        self.spec = spec
        self.prefix = prefix
        self.friction = params["friction"]
        self.solref = params.get("solref")
        self.geometry = geometry
        self._count = 0

    def add(
        self,
        part: str,
        affordance: str | None,
        geom_type: mujoco.mjtGeom,
        size: list[float],
        pos: list[float] | np.ndarray,
        quat: list[float] | np.ndarray | None = None,
        rgba: list[float] | None = None,
        collide: bool = True,
        visible: bool = True,
    ) -> mujoco.MjsGeom:
        name = f"{self.prefix}/{part}/{self._count}"
        self._count += 1
        geom = self.body.add_geom()
        geom.name = name
        geom.type = geom_type
        geom.size = list(size) + [0.0] * (3 - len(size))
        geom.pos = list(pos)
        if quat is not None:
            geom.quat = list(quat)
        geom.rgba = rgba if rgba is not None else [0.7, 0.7, 0.7, 1.0]
        if collide:
            geom.contype, geom.conaffinity = 1, 1
            geom.friction = list(self.friction)
            geom.condim = 3
            if self.solref is not None:
                geom.solref = list(self.solref)
            geom.group = VISUAL_GROUP if visible else COLLISION_GROUP
        else:
            geom.contype, geom.conaffinity = 0, 0
            geom.group = VISUAL_GROUP
        if visible and affordance is not None:
            self.geometry.geom_affordance[name] = AFFORDANCE_ID[affordance]
        return geom

    def mesh(self, part: str, affordance: str | None, mesh: TriangleMesh, rgba: list[float],
             collide: bool = False) -> mujoco.MjsGeom:
        """A triangle-mesh geom (object frame). Visual meshes may be open surfaces; a colliding one must be convex
        (MuJoCo collides a mesh as its convex hull)."""
        if self.spec is None:
            raise TypeError("mesh parts need the MjSpec: build the PartBuilder with spec=")
        asset = self.spec.add_mesh()
        asset.name = f"{self.prefix}/{part}/mesh{self._count}"
        asset.uservert = mesh.vertices.astype(np.float64).ravel().tolist()
        asset.userface = mesh.faces.astype(np.int32).ravel().tolist()
        if not collide:  # an open surface has no volume: its (unused) inertia is that of a shell
            asset.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        geom = self.add(part, affordance, mujoco.mjtGeom.mjGEOM_MESH, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], rgba=rgba,
                        collide=collide)
        geom.meshname = asset.name
        return geom

    def ring(
        self,
        part: str,
        affordance: str | None,
        sides: int,
        radius_bottom: float,
        radius_top: float,
        z_bottom: float,
        z_top: float,
        thickness: float,
        rgba: list[float],
        collide: bool = True,
        visible: bool = True,
    ) -> None:
        """A ring of `sides` boxes whose mid-surface runs from radius_bottom at z_bottom to radius_top at z_top.

        Radii are those of the wall's mid-surface. Neighbouring boxes overlap at their outer corners so that no
        5 mm particle can slip between them.
        """
        dr, dz = radius_top - radius_bottom, z_top - z_bottom
        length = math.hypot(dr, dz)
        tilt = math.atan2(dr, dz)  # > 0 leans outward
        half_width = (max(radius_bottom, radius_top) + thickness / 2) * math.tan(math.pi / sides) * 1.05
        rc, zc = (radius_bottom + radius_top) / 2, (z_bottom + z_top) / 2
        for k in range(sides):
            yaw = 2 * math.pi * k / sides
            self.add(
                part,
                affordance,
                mujoco.mjtGeom.mjGEOM_BOX,
                [thickness / 2, half_width, length / 2],
                [rc * math.cos(yaw), rc * math.sin(yaw), zc],
                quat_z_then_y(yaw, tilt),
                rgba,
                collide=collide,
                visible=visible,
            )


def set_body_inertia(body: mujoco.MjsBody, mass: float, com: tuple[float, float, float],
                     extent: tuple[float, float, float]) -> None:
    """Explicit inertia of a solid box of full extents `extent` (m) and `mass` (kg) centred at `com` (body frame).

    Masses come from the YAML (a real bottle's mass is not its walls' volume times a density); a box of the
    object's size is a close enough inertia for grasping and pouring.
    """
    ex, ey, ez = extent
    body.explicitinertial = True
    body.mass = mass
    body.ipos = list(com)
    body.inertia = [mass * (ey**2 + ez**2) / 12, mass * (ex**2 + ez**2) / 12, mass * (ex**2 + ey**2) / 12]


def circle_chain(x0: float, x1: float, radius: float) -> list[tuple[float, float, float]]:
    """Circles of `radius` covering the segment [x0, x1] on the object's x axis."""
    n = max(1, math.ceil((x1 - x0) / radius))
    return [(x0 + (x1 - x0) * (i + 0.5) / n, 0.0, radius * 1.15) for i in range(n)]


def build_bottle(body: mujoco.MjsBody, prefix: str, p: dict, rng: np.random.Generator) -> ObjectGeometry:
    radius = sample_range(rng, p["radius"])
    body_height = sample_range(rng, p["body_height"])
    shoulder, neck = float(p["shoulder_height"]), float(p["neck_height"])
    opening, t = float(p["opening_radius"]), float(p["wall_thickness"])
    aff = p["affordances"]
    g = ObjectGeometry("bottle", OBJECT_ID[p["class"]], Footprint([(0.0, 0.0, radius)]), body_height + shoulder + neck)
    rgba = sample_rgba(rng, p)
    parts = PartBuilder(body, prefix, p, g)
    sides = int(p["sides"])
    wall_mid = radius - t / 2
    neck_mid = opening + t / 2
    parts.add("bottom", aff["bottom"], mujoco.mjtGeom.mjGEOM_CYLINDER, [wall_mid, t / 2], [0, 0, t / 2], rgba=rgba)
    parts.ring("body", aff["body"], sides, wall_mid, wall_mid, t, body_height, t, rgba)  # on the bottom, off the counter
    parts.ring("shoulder", aff["shoulder"], sides, wall_mid, neck_mid, body_height, body_height + shoulder, t, rgba)
    parts.ring("neck", aff["neck"], 12, neck_mid, neck_mid, body_height + shoulder - t, g.height, t, rgba)
    g.mass = float(p["mass"])
    set_body_inertia(body, g.mass, (0.0, 0.0, g.height * 0.4), (2 * radius, 2 * radius, g.height))
    # The inside: the body's polygon (the shoulder and neck rings are walls of the same kind).
    z_neck = body_height + shoulder
    g.inner = InnerVolume(np.array([t, body_height, z_neck, g.height]),
                          np.array([radius - t, radius - t, opening, opening]), sides)
    g.outer_radius, g.opening_radius, g.wrap_grasp_top = radius, opening, z_neck
    g.outer_heights = np.array([0.0, body_height, z_neck, g.height])
    g.outer_radii = np.array([radius, radius, opening + t, opening + t])
    return g


def build_open_container(body: mujoco.MjsBody, prefix: str, p: dict, rng: np.random.Generator) -> ObjectGeometry:
    """Bowl, cup or pan: a floor and a (possibly flared) wall; a pan also gets a handle along +x."""
    kind = p["class"]
    rim_radius = sample_range(rng, p["radius"])
    floor_radius = rim_radius * float(p["floor_radius_ratio"])
    height = sample_range(rng, p["height"])
    t = float(p["wall_thickness"])
    aff = p["affordances"]
    g = ObjectGeometry(kind, OBJECT_ID[kind], Footprint([(0.0, 0.0, rim_radius + t)]), height)
    rgba = sample_rgba(rng, p)
    parts = PartBuilder(body, prefix, p, g)
    sides = int(p["sides"])
    # Hidden collision wall, then two visual slabs so that the inside and the outside carry their own labels.
    # Walls stand on the floor disk (z = t), so that only the floor touches the counter (fewer contacts).
    parts.ring("wall", None, sides, floor_radius + t / 2, rim_radius + t / 2, t, height, t, rgba, visible=False)
    for side, offset in (("inner", t / 4), ("outer", 3 * t / 4)):
        parts.ring(side, aff[side], sides, floor_radius + offset, rim_radius + offset, t, height, t / 2, rgba,
                   collide=False)
    parts.add("floor", aff["floor"], mujoco.mjtGeom.mjGEOM_CYLINDER, [floor_radius + t / 2, t / 2], [0, 0, t / 2],
              rgba=rgba)
    if "handle_length" in p:
        length = sample_range(rng, p["handle_length"])
        width, thick = float(p["handle_width"]), float(p["handle_thickness"])
        handle_rgba = sample_rgba(rng, p, "handle_color_value")
        x0 = rim_radius + t - 0.01
        parts.add("handle", aff["handle"], mujoco.mjtGeom.mjGEOM_BOX, [length / 2, width / 2, thick / 2],
                  [x0 + length / 2, 0.0, height * 0.75], rgba=handle_rgba)
        g.footprint.circles += circle_chain(x0, x0 + length, width)
    g.mass = float(p["mass"])
    set_body_inertia(body, g.mass, (0.0, 0.0, height * 0.35), (2 * rim_radius, 2 * rim_radius, height))
    # The ring's inner slabs face the axis at floor_radius .. rim_radius: the inside is that polygon.
    g.inner = InnerVolume(np.array([t, height]), np.array([floor_radius, rim_radius]), sides)
    g.outer_radius = rim_radius + t
    g.outer_heights, g.outer_radii = np.array([0.0, height]), np.array([floor_radius + t, rim_radius + t])
    return g


def build_flat_tool(body: mujoco.MjsBody, prefix: str, p: dict, rng: np.random.Generator) -> ObjectGeometry:
    """Knife, spatula or hammer lying on the counter: a handle along -x and a working part along +x."""
    kind = p["class"]
    head_part = {"knife": "blade", "spatula": "head", "hammer": "head"}[kind]
    aff = p["affordances"]
    handle_len = sample_range(rng, p["handle_length"])
    handle_w = float(p["handle_width"])
    thick = float(p["thickness"])
    head_len = sample_range(rng, p.get("blade_length", p.get("head_length")))
    head_w = sample_range(rng, p.get("blade_width", p.get("head_width")))
    g = ObjectGeometry(kind, OBJECT_ID[kind], Footprint([]), thick)
    parts = PartBuilder(body, prefix, p, g)
    handle_rgba = sample_rgba(rng, {"color_value": p["color_value"], "color_saturation": [0.3, 0.8]})
    head_rgba = sample_rgba(rng, {"color_value": [0.55, 0.85], "color_saturation": [0.0, 0.1]})
    parts.add("handle", aff["handle"], mujoco.mjtGeom.mjGEOM_BOX, [handle_len / 2, handle_w / 2, thick / 2],
              [-handle_len / 2, 0.0, thick / 2], rgba=handle_rgba)
    if kind == "hammer":
        # The head crosses the handle's end: a block of head_length along y.
        head_t = float(p["head_width"])
        parts.add(head_part, aff[head_part], mujoco.mjtGeom.mjGEOM_BOX, [head_t / 2, head_len / 2, thick / 2],
                  [head_t / 2, 0.0, thick / 2], rgba=head_rgba)
        g.footprint.circles = circle_chain(-handle_len, 0.0, handle_w) + [(head_t / 2, 0.0, head_len / 2 * 1.1)]
    else:
        head_thick = thick * (0.35 if kind == "knife" else 0.4)
        parts.add(head_part, aff[head_part], mujoco.mjtGeom.mjGEOM_BOX, [head_len / 2, head_w / 2, head_thick / 2],
                  [head_len / 2, 0.0, head_thick / 2], rgba=head_rgba)
        g.footprint.circles = circle_chain(-handle_len, 0.0, handle_w) + circle_chain(0.0, head_len, head_w / 2)
    g.mass = float(p["mass"])
    length = handle_len + (float(p["head_width"]) if kind == "hammer" else head_len)
    width = head_len if kind == "hammer" else max(head_w, handle_w)
    set_body_inertia(body, g.mass, ((length / 2 - handle_len), 0.0, thick / 2), (length, width, thick))
    return g


BUILDERS = {
    "bottle": build_bottle,
    "bowl": build_open_container,
    "cup": build_open_container,
    "pan": build_open_container,
    "knife": build_flat_tool,
    "spatula": build_flat_tool,
    "hammer": build_flat_tool,
}
