"""``Gripper``: a parallel-jaw hand as boxes in the flange frame, loaded from ``robots/grippers/*.yaml``.

The file holds the plan's ``gripper`` object (docs/gripper-file.md): boxes with the jaw closed (``palm``, ``finger+``,
``finger-``, any other fixed parts), the hand axes ``hand_i`` (along the fingers, out of the hand) and
``hand_k`` (closing axis, from ``finger-`` to ``finger+``), the grasp point, the opening range and the
minimum pad contact area. At opening w, ``finger+`` moves by +w/2 along ``hand_k``, ``finger-`` by −w/2.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from regrasp_jax.errors import RegraspInputError, require_file
from regrasp_jax.frames import finite_vector, pose_from_spec
from regrasp_jax.resources import grippers_dir

GRIPPER_DIR = grippers_dir()  # built-in gripper files (package data)
_PLANE_TOL = 1e-6  # m: pads must lie on the grasp plane to this (file rounding, not modelling error)


@dataclass(frozen=True)
class GripperBox:
    """One rigid box of the hand: ``half_extents`` (3,) m, ``T_flange_box`` (4, 4)."""

    name: str
    half_extents: np.ndarray
    T_flange_box: np.ndarray


@dataclass(frozen=True)
class Gripper:
    """A parallel-jaw gripper (static model data, numpy, SI units)."""

    name: str
    source: str
    boxes: tuple[GripperBox, ...]
    hand_i: np.ndarray
    hand_k: np.ndarray
    grasp_point: np.ndarray
    min_opening: float
    max_opening: float
    min_contact_area: float

    @property
    def hand_j(self) -> np.ndarray:
        """(3,) ``hand_k × hand_i``, the third hand axis in the flange frame."""
        return np.cross(self.hand_k, self.hand_i)

    @property
    def T_flange_hand(self) -> np.ndarray:
        """(4, 4) the hand frame [i, k×i, k | grasp point] in the flange frame."""
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = self.hand_i, self.hand_j, self.hand_k, self.grasp_point
        return T

    def box(self, name: str) -> GripperBox:
        """The box called ``name``."""
        for b in self.boxes:
            if b.name == name:
                return b
        raise KeyError(name)

    def boxes_at_opening(self, width: float) -> tuple[GripperBox, ...]:
        """The boxes with the jaw open to ``width`` m (fingers moved ±width/2 along ``hand_k``)."""
        out = []
        for b in self.boxes:
            sign = {"finger+": 1.0, "finger-": -1.0}.get(b.name, 0.0)
            T = b.T_flange_box.copy()
            T[:3, 3] = T[:3, 3] + sign * 0.5 * width * self.hand_k
            out.append(GripperBox(b.name, b.half_extents, T))
        return tuple(out)

    def pad_rectangle(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The pad both fingers share, as ((i_lo, i_hi), (j_lo, j_hi)) m about the grasp point in the hand frame."""
        ranges = []
        for name in ("finger+", "finger-"):
            corners = _box_corners(self.box(name)) - self.grasp_point
            ci, cj = corners @ self.hand_i, corners @ self.hand_j
            ranges.append((ci.min(), ci.max(), cj.min(), cj.max()))
        r = np.array(ranges)
        return (float(r[:, 0].max()), float(r[:, 1].min())), (float(r[:, 2].max()), float(r[:, 3].min()))

    @property
    def pad_area(self) -> float:
        """Area (m²) of the shared pad rectangle."""
        (i0, i1), (j0, j1) = self.pad_rectangle()
        return max(i1 - i0, 0.0) * max(j1 - j0, 0.0)

    def to_dict(self) -> dict[str, Any]:
        """The contract's ``gripper`` object (JSON-ready, lists)."""
        return {
            "boxes": [
                {
                    "name": b.name,
                    "half_extents": b.half_extents.tolist(),
                    "T_flange_box": b.T_flange_box.tolist(),
                }
                for b in self.boxes
            ],
            "hand_i": self.hand_i.tolist(),
            "hand_k": self.hand_k.tolist(),
            "grasp_point": self.grasp_point.tolist(),
            "min_opening": self.min_opening,
            "max_opening": self.max_opening,
            "min_contact_area": self.min_contact_area,
        }


def _box_corners(box: GripperBox) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    local = signs * box.half_extents
    return local @ box.T_flange_box[:3, :3].T + box.T_flange_box[:3, 3]


def builtin_grippers() -> list[str]:
    """Names usable as ``builtin:<name>``."""
    return sorted(p.stem for p in GRIPPER_DIR.glob("*.yaml"))


def load_gripper(source: str | Path, *, base_dir: Path | None = None) -> Gripper:
    """Load a gripper from ``builtin:<name>`` or a yaml/json path (relative to ``base_dir``)."""
    src = str(source)
    if src.startswith("builtin:"):
        name = src.split(":", 1)[1]
        path = GRIPPER_DIR / f"{name}.yaml"
        if not path.is_file():
            raise RegraspInputError(
                f"unknown built-in gripper {name!r}",
                fix=f"use one of {['builtin:' + n for n in builtin_grippers()]}",
            )
    else:
        path = Path(src)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        path = require_file(path.resolve(), "gripper file", "check the path (relative to the task file)")
    try:
        data = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise RegraspInputError(f"not valid YAML/JSON: {str(e).splitlines()[0]}", file=path) from None
    return gripper_from_dict(data, file=str(path), name=path.stem)


def gripper_from_dict(data: Any, *, file: str | None = None, name: str = "gripper") -> Gripper:
    """Build and validate a ``Gripper`` from the contract's ``gripper`` object."""
    if not isinstance(data, dict):
        raise RegraspInputError("a gripper file must hold a mapping (the gripper object)", file=file)
    known = {
        "boxes",
        "hand_i",
        "hand_k",
        "grasp_point",
        "min_opening",
        "max_opening",
        "min_contact_area",
        "name",
    }
    unknown = set(data) - known
    if unknown:
        raise RegraspInputError(
            f"unknown key(s) {sorted(unknown)}", file=file, fix=f"allowed keys: {sorted(known)}"
        )
    for key in known - {"name"}:
        if key not in data:
            raise RegraspInputError(f"missing key {key!r}", file=file)
    if not isinstance(data["boxes"], list) or not data["boxes"]:
        raise RegraspInputError("'boxes' must be a non-empty list", file=file)
    boxes = []
    for n, b in enumerate(data["boxes"]):
        if not isinstance(b, dict) or set(b) != {"name", "half_extents", "T_flange_box"}:
            raise RegraspInputError(f"boxes[{n}] needs exactly name, half_extents, T_flange_box", file=file)
        half = finite_vector(b["half_extents"], 3, file=file, field=f"boxes[{n}].half_extents")
        if np.any(half <= 0):
            raise RegraspInputError(
                f"boxes[{n}] ({b['name']}): half_extents must be > 0, got {half.tolist()}",
                file=file,
                fix="give half the box's edge lengths in metres, all positive",
            )
        T = pose_from_spec(b["T_flange_box"], file=file, field=f"boxes[{n}].T_flange_box")
        boxes.append(GripperBox(str(b["name"]), half, T))
    names = [b.name for b in boxes]
    for required in ("palm", "finger+", "finger-"):
        if names.count(required) != 1:
            raise RegraspInputError(
                f"needs exactly one box named {required!r}, found {names.count(required)}", file=file
            )

    def unit(key: str) -> np.ndarray:
        v = finite_vector(data[key], 3, file=file, field=key)
        if abs(np.linalg.norm(v) - 1.0) > 1e-6:
            raise RegraspInputError(
                f"{key} must be a unit vector, |{key}| = {np.linalg.norm(v):.6g}", file=file
            )
        return v

    hand_i, hand_k = unit("hand_i"), unit("hand_k")
    if abs(hand_i @ hand_k) > 1e-6:
        raise RegraspInputError(
            f"hand_i and hand_k must be orthogonal (dot = {hand_i @ hand_k:.3g})", file=file
        )
    grasp_point = finite_vector(data["grasp_point"], 3, file=file, field="grasp_point")
    try:
        lo, hi, area = (float(data[k]) for k in ("min_opening", "max_opening", "min_contact_area"))
    except (TypeError, ValueError):
        raise RegraspInputError(
            "min_opening, max_opening, min_contact_area must be numbers", file=file
        ) from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo < hi):
        raise RegraspInputError(
            f"opening range must satisfy 0 <= min_opening < max_opening, got [{lo}, {hi}] m",
            file=file,
            fix="swap the two values if they are reversed",
        )
    if not (np.isfinite(area) and area >= 0.0):
        raise RegraspInputError(f"min_contact_area must be >= 0, got {area}", file=file)
    gripper = Gripper(
        str(data.get("name", name)), str(file), tuple(boxes), hand_i, hand_k, grasp_point, lo, hi, area
    )
    for fname, side in (("finger+", 1.0), ("finger-", -1.0)):
        box = gripper.box(fname)
        axes_k = np.abs(box.T_flange_box[:3, :3].T @ hand_k)
        if axes_k.max() < 1 - 1e-6:
            raise RegraspInputError(
                f"{fname}: one box axis must be parallel to hand_k (flat pads)", file=file
            )
        offsets = (_box_corners(box) - grasp_point) @ hand_k
        inner = offsets.min() if side > 0 else offsets.max()
        if abs(inner) > _PLANE_TOL or np.any(side * offsets < -_PLANE_TOL):
            raise RegraspInputError(
                f"{fname}: its pad face must lie on the plane through grasp_point normal to hand_k "
                f"with the finger on the {'+' if side > 0 else '-'} side (pad offset {inner:.6g} m)",
                file=file,
            )
    if gripper.pad_area <= 0.0:
        raise RegraspInputError("the two finger pads do not overlap in the grasp plane", file=file)
    return gripper
