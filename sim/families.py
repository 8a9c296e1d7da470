"""Object families: the shape families of each task object class, read from the task YAML and checked once.

``objects.<class>`` in `scenes/kitchen_pour.yaml` holds what a class's families share (mass, friction, colours,
affordances) and ``families``: one parameter block per family, naming its ``shape`` (the builder), its ``split``
(``FamilySet``) and the ranges of the shape's parameters. An episode draws each object's family uniformly from
the families of its class in the chosen set, and then the family's parameters from their ranges.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from sim.errors import SceneConfigError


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
    "primitive": (),  # the hand-built builders; their keys are those of the blocks that ship
    "asset": ("asset", "scale"),  # a LIBERO model by <group>/<name> (sim/asset_objects.py), scaled uniformly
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


def _check_value(value: Any, where: str) -> None:
    """A number, a [low, high] range with low <= high, or a non-empty list of words (a choice)."""
    if isinstance(value, bool) or value is None:
        raise FamilyConfigError(f"{where} is {value!r}; give a number, a [low, high] range or words")
    if isinstance(value, (int, float)):
        return
    if isinstance(value, str):
        return
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, str) for v in value):
        return
    if (isinstance(value, (list, tuple)) and len(value) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        if float(value[0]) > float(value[1]):
            raise FamilyConfigError(f"{where} is the range {list(value)}, whose low end is above its high end; "
                                    "write [low, high]")
        return
    if isinstance(value, dict):
        return
    if isinstance(value, (list, tuple)) and len(value) > 2 and all(isinstance(v, (int, float)) for v in value):
        return  # a vector (friction)
    raise FamilyConfigError(f"{where} is {value!r}; give a number, a [low, high] range or a list of words")


def parse_families(objects: Mapping[str, Any], path: Path, gripper_width: float) -> dict[str, tuple[ObjectFamily, ...]]:
    """Every class's families from the YAML's ``objects`` block, checked; raises FamilyConfigError."""
    out: dict[str, tuple[ObjectFamily, ...]] = {}
    for cls, block in objects.items():
        where_cls = f"{path}: objects.{cls}"
        if not isinstance(block, dict) or not isinstance(block.get("families"), dict) or not block["families"]:
            raise FamilyConfigError(f"{where_cls} needs a 'families' block with at least one family")
        shared = {k: v for k, v in block.items() if k != "families"}
        for key, value in shared.items():
            _check_value(value, f"{where_cls}.{key}")
        families = []
        for name, own in block["families"].items():
            where = f"{where_cls}.families.{name}"
            if not isinstance(own, dict):
                raise FamilyConfigError(f"{where} must be a mapping of parameters")
            for key in FAMILY_KEYS:
                if key not in own:
                    raise FamilyConfigError(f"{where} has no '{key}'; add it (split: one of "
                                            f"{[s.value for s in FamilySet]}, shape: one of {sorted(SHAPE_KEYS)})")
            try:
                split = FamilySet(own["split"])
            except ValueError:
                raise FamilyConfigError(f"{where}.split is '{own['split']}'; choose one of "
                                        f"{[s.value for s in FamilySet]}") from None
            shape = own["shape"]
            if shape not in SHAPE_KEYS:
                raise FamilyConfigError(f"{where}.shape is '{shape}'; choose one of {sorted(SHAPE_KEYS)}")
            params = {**shared, **{k: v for k, v in own.items() if k not in FAMILY_KEYS}}
            if shape != "primitive" and params.get("class", cls) not in SHAPE_CLASSES[shape]:
                raise FamilyConfigError(f"{where}: shape '{shape}' builds {list(SHAPE_CLASSES[shape])}, not "
                                        f"'{params.get('class', cls)}'")
            needed = (SHAPE_KEYS[shape] + HANDLE_KEYS.get(str(params.get("handle", "none")), ())
                      + HEAD_KEYS.get(str(params.get("head", "")), ())
                      + (ASSET_BOTTLE_KEYS if shape == "asset" and params.get("class", cls) == "bottle" else ()))
            if str(params.get("handle", "none")) not in HANDLE_KEYS:
                raise FamilyConfigError(f"{where}.handle is '{params['handle']}'; choose one of {sorted(HANDLE_KEYS)}")
            for key in needed:
                if key not in params:
                    raise FamilyConfigError(f"{where} has no '{key}', which shape '{shape}' needs")
            for key, value in own.items():
                if key not in FAMILY_KEYS:
                    _check_value(value, f"{where}.{key}")
            _check_shape(shape, params, where, gripper_width)
            families.append(ObjectFamily(name, cls, split, shape, MappingProxyType(params)))
        out[cls] = tuple(families)
    return out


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
