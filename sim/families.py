"""Object families: the shape families of each task object class, read from the task YAML and checked once.

``objects.<class>`` in `scenes/kitchen_pour.yaml` holds what a class's families share (mass, friction, colours,
affordances) and ``families``: one parameter block per family, naming its ``shape`` (the builder), its ``split``
(``FamilySet``) and the ranges of the shape's parameters. An episode draws each object's family uniformly from
the families of its class in the chosen set, and then the family's parameters from their ranges.
"""

from __future__ import annotations

import difflib
import enum
import math
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from scenes.iit_aff import AFFORDANCE_ID, OBJECT_ID
from sim.errors import SceneConfigError
from strict_config.errors import shown


class FamilyConfigError(SceneConfigError):
    """A family block is invalid (unknown shape or set, a missing key, an impossible range); names key and file."""


class FamilySet(str, enum.Enum):
    """Which families a scene draws from."""

    TRAIN = "train"  # the families the detector's training data shows
    NOVEL = "novel"  # families it never saw: how detection and geometry carry over to new shapes
    PRIMITIVES = "primitives"  # hand-built box shapes, kept to compare with the figures measured on them
    ASSETS_TRAIN = "assets_train"  # LIBERO's models that training images may show (shape: asset)
    ASSETS_NOVEL = "assets_novel"  # LIBERO's models of other meshes, never in training data

    @property
    def imported(self) -> bool:
        """An asset set: its containers and bottle are LIBERO's; the classes it has no family of (the tools)
        come from the train families."""
        return self in (FamilySet.ASSETS_TRAIN, FamilySet.ASSETS_NOVEL)

    @classmethod
    def parse(cls, value: "FamilySet | str") -> "FamilySet":
        try:
            return cls(value)
        except ValueError:
            raise FamilyConfigError(f"unknown object family set '{value}'; choose one of "
                                    f"{[s.value for s in cls]}") from None


# The keys each shape reads (besides those the class shares); handle keys depend on the handle.
SHAPE_KEYS: dict[str, tuple[str, ...]] = {
    "bottle": ("sides", "body_radius", "body_height", "belly", "shoulder_height", "neck_radius", "neck_height",
               "wall_thickness"),
    "vessel": ("wall", "sides", "radius", "floor_radius_ratio", "height", "wall_thickness"),
    "tool": ("head", "head_length", "head_width", "head_thickness", "handle_section", "handle_length",
             "handle_width", "handle_thickness"),
    "primitive": (),  # sim/objects.py's builders: their keys depend on the class (PRIMITIVE_KEYS)
    "asset": ("asset", "scale"),  # a LIBERO model by <group>/<name> (sim/asset_objects.py), scaled uniformly
}
PRIMITIVE_KEYS: dict[str, tuple[str, ...]] = {
    "bottle": ("sides", "radius", "body_height", "shoulder_height", "neck_height", "opening_radius", "wall_thickness"),
    "bowl": ("sides", "radius", "floor_radius_ratio", "height", "wall_thickness"),
    "cup": ("sides", "radius", "floor_radius_ratio", "height", "wall_thickness"),
    "pan": ("sides", "radius", "floor_radius_ratio", "height", "wall_thickness", "handle_length", "handle_width",
            "handle_thickness"),
    "knife": ("blade_length", "blade_width", "handle_length", "handle_width", "thickness"),
    "spatula": ("head_length", "head_width", "handle_length", "handle_width", "thickness"),
    "hammer": ("head_length", "head_width", "handle_length", "handle_width", "thickness"),
}
# what an imported bottle needs besides (its revolved collision wall)
ASSET_BOTTLE_KEYS = ("wall_thickness", "sides")
HANDLE_KEYS = {"none": (), "mug": ("handle_radius", "handle_reach"),
               "pan": ("handle_length", "handle_radius", "handle_angle")}
# a tool head's own keys; other heads need none
HEAD_KEYS = {"blade": ("tip_drop",), "paddle": ("end_depth",), "slanted": ("slant",)}
SHAPE_CLASSES = {"bottle": ("bottle",), "vessel": ("bowl", "cup", "pan"), "tool": ("knife", "spatula", "hammer"),
                 "asset": ("bowl", "cup", "pan", "bottle")}
FAMILY_KEYS = ("split", "shape")
# The parts each class's builders label (sim/objects.py, sim/mesh_objects.py, sim/asset_objects.py): the keys of
# its `affordances` mapping, every one of them
CLASS_PARTS: dict[str, tuple[str, ...]] = {
    "bottle": ("body", "shoulder", "neck", "bottom"), "bowl": ("inner", "outer", "floor"),
    "cup": ("inner", "outer", "floor", "handle"), "pan": ("inner", "outer", "floor", "handle"),
    "knife": ("blade", "handle"), "spatula": ("head", "handle"), "hammer": ("head", "handle"),
}
SHARED_KEYS = ("mass", "friction", "color_value", "affordances")  # every class block has them
# what a class's families share: any family may hold them (a family's value replaces the class's)
OPTIONAL_KEYS = ("class", "mass", "friction", "color_hue", "color_saturation", "color_value", "handle_color_value",
                 "band_probability", "affordances", "handle")


@dataclass(frozen=True)
class ObjectFamily:
    """One shape family: its class, split, shape (builder) and its parameters merged over the class's."""

    name: str
    object_class: str
    split: FamilySet
    shape: str
    params: Mapping[str, Any]

    @property
    def key(self) -> str:
        return f"{self.object_class}/{self.name}"


def _high(value: Any) -> float:
    return float(value[1]) if isinstance(value, (list, tuple)) else float(value)


def _low(value: Any) -> float:
    return float(value[0]) if isinstance(value, (list, tuple)) else float(value)


class Kind(enum.Enum):
    """What an object parameter holds."""

    SIZE = "a positive size in m, or a [low, high] range of them"
    FRACTION = "a fraction in [0, 1], or a [low, high] range of them"
    POSITIVE_FRACTION = "a fraction in (0, 1], or a [low, high] range of them"
    ANGLE = "an angle in rad within [-pi/2, pi/2], or a [low, high] range of them"
    MASS = "a positive mass in kg"
    COUNT = "a whole number >= 3"
    FRICTION = "three friction coefficients >= 0 (sliding, torsional, rolling)"
    WORD = "a word"
    WORDS = "a word or a non-empty list of words (a choice)"
    AFFORDANCES = "a mapping of part names to IIT-AFF affordance names"


# every key an object block or a family may hold, and what it holds; a key outside this table is a misspelling
PARAM_KINDS: dict[str, Kind] = {
    "class": Kind.WORD, "mass": Kind.MASS, "friction": Kind.FRICTION, "color_hue": Kind.FRACTION,
    "color_saturation": Kind.FRACTION, "color_value": Kind.FRACTION, "handle_color_value": Kind.FRACTION,
    "band_probability": Kind.FRACTION, "affordances": Kind.AFFORDANCES,
    "sides": Kind.COUNT, "radius": Kind.SIZE, "body_radius": Kind.SIZE, "body_height": Kind.SIZE,
    "belly": Kind.FRACTION, "shoulder_height": Kind.SIZE, "neck_radius": Kind.SIZE, "neck_height": Kind.SIZE,
    "opening_radius": Kind.SIZE, "wall_thickness": Kind.SIZE, "wall": Kind.WORD,
    "floor_radius_ratio": Kind.POSITIVE_FRACTION, "height": Kind.SIZE, "handle": Kind.WORD,
    "handle_radius": Kind.SIZE, "handle_reach": Kind.SIZE, "handle_angle": Kind.ANGLE, "handle_length": Kind.SIZE,
    "handle_width": Kind.SIZE, "handle_thickness": Kind.SIZE, "handle_section": Kind.WORDS, "head": Kind.WORD,
    "head_length": Kind.SIZE, "head_width": Kind.SIZE, "head_thickness": Kind.SIZE, "tip_drop": Kind.FRACTION,
    "end_depth": Kind.FRACTION, "slant": Kind.FRACTION, "blade_length": Kind.SIZE, "blade_width": Kind.SIZE,
    "thickness": Kind.SIZE, "asset": Kind.WORD, "scale": Kind.SIZE,
}
_BOUNDS = {Kind.SIZE: (0.0, math.inf, True), Kind.FRACTION: (0.0, 1.0, False),
           Kind.POSITIVE_FRACTION: (0.0, 1.0, True), Kind.ANGLE: (-math.pi / 2, math.pi / 2, False)}


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _choices(key: str) -> tuple[str, ...] | None:
    """The words a word-valued key may take (None: any word)."""
    from sim.mesh_objects import HANDLE_SECTIONS, HEADS, WALLS

    return {"wall": WALLS, "head": HEADS, "handle_section": HANDLE_SECTIONS,
            "handle": tuple(HANDLE_KEYS), "class": None}.get(key)


def _check_value(key: str, value: Any, where: str) -> None:
    """`value` is what `PARAM_KINDS[key]` says; raises FamilyConfigError naming `where` and the fix."""
    if key not in PARAM_KINDS:
        close = difflib.get_close_matches(key, list(PARAM_KINDS), n=1)
        raise FamilyConfigError(f"{where} is not a known object parameter; "
                                + (f"did you mean '{close[0]}'?" if close else
                                   f"the parameters are {', '.join(sorted(PARAM_KINDS))}"))
    kind = PARAM_KINDS[key]
    bad = FamilyConfigError(f"{where} is {shown(value)}; write {kind.value}")
    if kind in _BOUNDS:
        low, high, low_open = _BOUNDS[kind]
        pair = isinstance(value, (list, tuple)) and len(value) == 2
        numbers = list(value) if pair else [value]
        if not all(_is_number(v) for v in numbers):
            raise bad
        if any(v < low or v > high or (low_open and v <= low) for v in numbers):
            raise bad
        if pair and numbers[0] > numbers[1]:
            raise FamilyConfigError(f"{where} is the range {list(value)}, whose low end is above its high end; "
                                    "write [low, high]")
    elif kind is Kind.MASS:
        if not _is_number(value) or value <= 0:
            raise bad
    elif kind is Kind.COUNT:
        if not isinstance(value, int) or isinstance(value, bool) or value < 3:
            raise bad
    elif kind is Kind.FRICTION:
        if not (isinstance(value, (list, tuple)) and len(value) == 3
                and all(_is_number(v) and v >= 0 for v in value)):
            raise bad
    elif kind in (Kind.WORD, Kind.WORDS):
        words = value if kind is Kind.WORDS and isinstance(value, (list, tuple)) else [value]
        if not words or not all(isinstance(w, str) for w in words):
            raise bad
        allowed = _choices(key)
        for w in words:
            if allowed is not None and w not in allowed:
                raise FamilyConfigError(f"{where} is '{w}'; choose one of {list(allowed)}")
    elif kind is Kind.AFFORDANCES:
        if not isinstance(value, dict) or not value:
            raise bad
        for part, name in value.items():
            if name not in AFFORDANCE_ID or name == "background":
                raise FamilyConfigError(f"{where}.{part} is {shown(name)}, not an IIT-AFF affordance; choose one "
                                        f"of {[a for a in AFFORDANCE_ID if a != 'background']}")


def parse_families(objects: Mapping[str, Any], path: Path, gripper_width: float) -> dict[str, tuple[ObjectFamily, ...]]:
    """Every class's families from the YAML's ``objects`` block, checked; raises FamilyConfigError."""
    return {cls: parse_class(cls, block, path, gripper_width) for cls, block in objects.items()}


def parse_class(cls: str, block: Any, path: Path, gripper_width: float) -> tuple[ObjectFamily, ...]:
    """The families of one class from its block ``objects.<cls>``, checked; raises FamilyConfigError."""
    where_cls = f"{path}: objects.{cls}"
    if not isinstance(block, dict) or not isinstance(block.get("families"), dict) or not block["families"]:
        raise FamilyConfigError(f"{where_cls}.families is missing or empty; add at least one family")
    shared = {k: v for k, v in block.items() if k != "families"}
    for key, value in shared.items():
        _check_value(str(key), value, f"{where_cls}.{key}")
    if shared.get("class", cls) not in OBJECT_ID or shared.get("class", cls) == "background":
        raise FamilyConfigError(f"{where_cls}.class is '{shared.get('class', cls)}', not an IIT-AFF object class; "
                                f"choose one of {[c for c in OBJECT_ID if c != 'background']}")
    for key in SHARED_KEYS:
        if key not in shared:
            raise FamilyConfigError(f"{where_cls}.{key} is missing; add it (every class has its {key})")
    families = []
    for name, own in block["families"].items():
        where = f"{where_cls}.families.{name}"
        if not isinstance(own, dict):
            raise FamilyConfigError(f"{where} is {shown(own)}; write its parameters indented below it")
        for key in FAMILY_KEYS:
            if key not in own:
                raise FamilyConfigError(f"{where}.{key} is missing; add it (split: one of "
                                        f"{[s.value for s in FamilySet]}, shape: one of {sorted(SHAPE_KEYS)})")
        try:
            split = FamilySet(own["split"])
        except ValueError:
            raise FamilyConfigError(f"{where}.split is {shown(own['split'])}; choose one of "
                                    f"{[s.value for s in FamilySet]}") from None
        shape = own["shape"]
        if not isinstance(shape, str) or shape not in SHAPE_KEYS:
            raise FamilyConfigError(f"{where}.shape is {shown(shape)}; choose one of {sorted(SHAPE_KEYS)}")
        params = {**shared, **{k: v for k, v in own.items() if k not in FAMILY_KEYS}}
        cls_name = str(params.get("class", cls))
        if shape != "primitive" and cls_name not in SHAPE_CLASSES[shape]:
            raise FamilyConfigError(f"{where}.shape '{shape}' builds {list(SHAPE_CLASSES[shape])}, not "
                                    f"'{cls_name}'; choose the shape of a {cls_name}")
        if shape == "primitive" and cls_name not in PRIMITIVE_KEYS:
            raise FamilyConfigError(f"{where}.shape 'primitive' builds {sorted(PRIMITIVE_KEYS)}, not "
                                    f"'{cls_name}'; choose another shape")
        if str(params.get("handle", "none")) not in HANDLE_KEYS:
            raise FamilyConfigError(f"{where}.handle is {shown(params['handle'])}; choose one of "
                                    f"{sorted(HANDLE_KEYS)}")
        needed = (PRIMITIVE_KEYS[cls_name] if shape == "primitive" else
                  SHAPE_KEYS[shape] + HANDLE_KEYS.get(str(params.get("handle", "none")), ())
                  + HEAD_KEYS.get(str(params.get("head", "")), ())
                  + (ASSET_BOTTLE_KEYS if shape == "asset" and cls_name == "bottle" else ()))
        for key, value in own.items():
            if key not in FAMILY_KEYS:
                _check_value(str(key), value, f"{where}.{key}")
        for key in needed:
            if key not in params:
                raise FamilyConfigError(f"{where}.{key} is missing; add it (shape '{shape}' needs it)")
        for key in params:
            if key not in needed and key not in OPTIONAL_KEYS:
                raise FamilyConfigError(f"{where}.{key} is not a parameter of shape '{shape}'"
                                        + (f" with head '{params.get('head')}'" if "head" in params else "")
                                        + f"; remove it (its parameters: {', '.join(needed)})")
        _check_parts(cls_name, params["affordances"], where if "affordances" in own else where_cls)
        _check_shape(shape, params, where, gripper_width)
        families.append(ObjectFamily(name, cls, split, shape, MappingProxyType(params)))
    return tuple(families)


def _check_parts(cls: str, affordances: Mapping[str, Any], where: str) -> None:
    """The affordance mapping names exactly the parts the class's builders make."""
    parts = CLASS_PARTS.get(cls)
    if parts is None:
        return
    for part in affordances:
        if part not in parts:
            close = difflib.get_close_matches(str(part), parts, n=1)
            raise FamilyConfigError(f"{where}.affordances.{part} is not a part of a {cls}; "
                                    + (f"did you mean '{close[0]}'?" if close else f"its parts are {', '.join(parts)}"))
    missing = [part for part in parts if part not in affordances]
    if len(missing) == 1:
        raise FamilyConfigError(f"{where}.affordances.{missing[0]} is missing; give it its IIT-AFF affordance "
                                f"(a {cls}'s parts: {', '.join(parts)})")
    if missing:
        raise FamilyConfigError(f"{where}.affordances misses {', '.join(missing)}; give each part of a {cls} its "
                                "IIT-AFF affordance")


def _check_shape(shape: str, p: Mapping[str, Any], where: str, gripper_width: float) -> None:
    """What a range cannot say by itself: the bottle fits the gripper, a neck is narrower than its body."""
    if shape == "bottle":
        if 2 * _high(p["body_radius"]) > gripper_width - 0.01:
            raise FamilyConfigError(f"{where}.body_radius reaches {_high(p['body_radius'])} m: a bottle wider than "
                                    f"the open gripper ({gripper_width} m) less 1 cm cannot be grasped; lower it")
        half_wall = _high(p["wall_thickness"]) / 2  # compare mid-wall radii, as the profile is built
        narrowest_body = (_low(p["body_radius"]) - half_wall) * (1 - _high(p["belly"]))
        if _high(p["neck_radius"]) + half_wall >= narrowest_body:
            raise FamilyConfigError(f"{where}.neck_radius reaches {_high(p['neck_radius'])} m, not narrower than "
                                    "the body; lower it or widen body_radius")
    if shape == "vessel":
        if not (0.0 < _low(p["floor_radius_ratio"]) and _high(p["floor_radius_ratio"]) <= 1.0):
            raise FamilyConfigError(f"{where}.floor_radius_ratio must lie in (0, 1]")
    if shape == "asset":
        ref = p["asset"]
        if not isinstance(ref, str) or len(ref.split("/")) != 2 or not all(ref.split("/")):
            raise FamilyConfigError(f"{where}.asset is {ref!r}; write <group>/<name> of a LIBERO object "
                                    "(e.g. stable_scanned_objects/white_bowl)")
    for key in ("wall_thickness", "height", "radius", "body_height", "head_length", "handle_length", "scale"):
        if key in p and _low(p[key]) <= 0:
            raise FamilyConfigError(f"{where}.{key} must be positive, got {p[key]!r}")


def families_in(families: Mapping[str, tuple[ObjectFamily, ...]], cls: str, family_set: FamilySet,
                path: Path | None = None) -> tuple[ObjectFamily, ...]:
    """The families of ``cls`` in ``family_set``; raises FamilyConfigError when there is none."""
    chosen = tuple(f for f in families.get(cls, ()) if f.split is family_set)
    if not chosen and family_set.imported:
        chosen = tuple(f for f in families.get(cls, ()) if f.split is FamilySet.TRAIN)
    if not chosen:
        raise FamilyConfigError(f"{path or 'the task YAML'}: objects.{cls}.families has no family with split "
                                f"'{family_set.value}'; add one or choose another --objects set")
    return chosen


def draw_family(options: tuple[ObjectFamily, ...], rng: np.random.Generator) -> ObjectFamily:
    """One family, uniformly; a class with a single family in the set draws nothing from ``rng`` (so the
    primitives set builds exactly the scenes it built before families existed)."""
    if len(options) == 1:
        return options[0]
    return options[int(rng.integers(len(options)))]
