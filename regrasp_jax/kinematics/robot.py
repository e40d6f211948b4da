"""`Robot`: a 6R serial arm read from a URDF at load time, then constants; `fk`, `ik` and link capsules.

The URDF's numbers become Python-float constants (`kinematics.chain`), so that `fk` is scalar
rotation/translation arithmetic with zeros and ones folded away at trace time; IK comes from the arm's
family (`kinematics.ik`). Collision primitives on the chain's links are capsules (segment + radius).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from regrasp_jax._typing import ArrayLike
from regrasp_jax.errors import RegraspInputError
from regrasp_jax.kinematics.chain import chain_fk, chain_frames
from regrasp_jax.kinematics.collision import Capsule, LinkCollision
from regrasp_jax.kinematics.ik import build_ik_params, ik_batched
from regrasp_jax.kinematics.terms import IDENTITY, rot_apply, terms_to_matrix, vadd
from regrasp_jax.kinematics.urdf import ArmDescription, read_arm
from regrasp_jax.resources import BUILTIN_ROBOTS, builtin_robot

# One jitted function each for every robot: the chain and the IK family are static (hashable) data.
_fk_jit = jax.jit(chain_fk, static_argnums=0)
_ik_jit = jax.jit(ik_batched)


@dataclass(frozen=True, eq=False)
class Robot(ArmDescription):
    """A 6R serial arm: what its URDF says (`ArmDescription`, numpy) plus its IK family, with jitted kinematics.

    ``lower``/``upper`` (6,) rad; capsules: ``capsule_a_local``/``capsule_b_local`` (n_capsule, 3) m in
    the frame after joint ``capsule_frame`` (-1 = root), radii ``capsule_radii`` (n_capsule,) m.
    """

    is_opw: bool = False
    ik_params: Any = None
    opw_reason: str = ""
    arm_collision: bool = True  # False: loaded with --no-arm-collision, the links are checked against nothing

    @property
    def n_capsule(self) -> int:
        """Number of link capsules."""
        return len(self.capsule_radii)

    def collision_model(self) -> tuple[LinkCollision, ...]:
        """Per link of the chain with collision geometry: the capsules (link frame) that contain it."""
        out = []
        for link, volume in zip(self.geometry_links, self.geometry_volumes, strict=True):
            caps = tuple(
                Capsule(
                    link, self.capsule_link_a[c], self.capsule_link_b[c], float(self.capsule_radii[c]), src
                )
                for c, (name, src) in enumerate(zip(self.capsule_links, self.capsule_sources, strict=True))
                if name == link
            )
            out.append(LinkCollision(link, caps, float(volume)))
        return tuple(out)

    def fk(self, q: Float[ArrayLike, "*batch 6"]) -> Float[Array, "*batch 4 4"]:
        """T_root_flange (..., 4, 4) for q (..., 6) rad; jitted, differentiable."""
        return _fk_jit(self.chain, jnp.asarray(q))

    def link_frames(self, q: Float[ArrayLike, "*batch 6"]) -> Float[Array, "*batch 7 4 4"]:
        """Root-frame poses of the frames after joints 0..5 and the flange, (..., 7, 4, 4)."""
        q = jnp.asarray(q)
        mats = [terms_to_matrix(R, p, q.shape[:-1], q.dtype) for R, p in chain_frames(self.chain, q)]
        return jnp.stack(mats, axis=-3)

    def link_capsules(
        self, q: Float[ArrayLike, "*batch 6"]
    ) -> tuple[Float[Array, "*batch n_capsule 3"], Float[Array, "*batch n_capsule 3"]]:
        """Capsule segment endpoints (a, b) in the ROOT frame, m; radii in ``capsule_radii``."""
        q = jnp.asarray(q)
        frames = chain_frames(self.chain, q)
        shape, dtype = q.shape[:-1], q.dtype
        ends = []
        for local in (self.capsule_a_local, self.capsule_b_local):
            pts = []
            for c in range(self.n_capsule):
                k = int(self.capsule_frame[c])
                R, p = IDENTITY if k < 0 else frames[k]
                v = tuple(float(x) for x in local[c])
                w = vadd(rot_apply(R, v), p)  # type: ignore[arg-type]
                pts.append(jnp.stack([jnp.broadcast_to(jnp.asarray(t, dtype=dtype), shape) for t in w], -1))
            ends.append(jnp.stack(pts, axis=-2) if pts else jnp.zeros((*shape, 0, 3), dtype=dtype))
        return ends[0], ends[1]

    def ik(
        self, T_root_flange: Float[ArrayLike, "*batch 4 4"]
    ) -> tuple[Float[Array, "*batch 8 6"], Bool[Array, "*batch 8"]]:
        """Every IK branch: q (..., 8, 6) rad and valid (..., 8) (limits and FK(q) = T)."""
        q, valid, _ = self._ik_full(T_root_flange)
        return q, valid

    def ik_margins(self, T_root_flange: Float[ArrayLike, "*batch 4 4"]) -> Float[Array, "*batch 8"]:
        """Smooth IK slack per branch (..., 8), rad: > 0 exactly where the branch is valid."""
        return self._ik_full(T_root_flange)[2]

    def _ik_full(self, T: Float[ArrayLike, "*batch 4 4"]):
        return _ik_jit(self.ik_params, jnp.asarray(T))


def _resolve(path_or_builtin: str | Path) -> Path:
    s = str(path_or_builtin)
    if s.startswith("builtin:"):
        key = s.split(":", 1)[1]
        path = builtin_robot(key)
        if path is None:
            raise RegraspInputError(
                f"unknown built-in robot {key!r}",
                file=s,
                fix=f"use one of {sorted(BUILTIN_ROBOTS)} or a URDF path",
            )
        return path
    return Path(s).expanduser().resolve()


def load_robot(
    path_or_builtin: str | Path,
    *,
    cache_dir: Path | None = None,
    package_paths: Sequence[Path] = (),
    arm_collision: bool = True,
) -> Robot:
    """Load a 6R arm from ``builtin:NAME`` or a URDF path, with its IK family and collision model.

    ``cache_dir``: where the parsed URDF and its fitted capsules are kept (`kinematics.urdf.read_arm`;
    None: parsed every time). ``package_paths``: folders searched for ``package://`` meshes after those
    above the URDF. ``arm_collision=False`` drops the links' collision geometry (nothing is checked
    against the arm; outputs say so).
    Raises `RegraspInputError` (naming the file) for a missing/malformed file, entity declarations, a
    non-tree link graph, joints other than 6 revolute ones on the root-to-flange chain, missing limits.
    """
    path = _resolve(path_or_builtin)
    arm = read_arm(path, cache_dir, package_paths)
    params, reason = build_ik_params(arm.chain, arm.lower, arm.upper)
    if params.family == "numeric":
        warnings.warn(
            f"{path}: no closed-form IK family fits ({reason}); using the numeric IK "
            "fallback (damped least squares from 64 seeds, clustered into branches: slower than a closed form)",
            stacklevel=2,
        )
    fields = {f.name: getattr(arm, f.name) for f in dataclasses.fields(ArmDescription)}
    if not arm_collision:
        none3 = np.zeros((0, 3))
        fields.update(
            capsule_links=(), capsule_frame=np.zeros(0, dtype=np.int64), capsule_a_local=none3,
            capsule_b_local=none3, capsule_radii=np.zeros(0), capsule_sources=(), capsule_link_a=none3,
            capsule_link_b=none3, geometry_links=(), geometry_volumes=np.zeros(0),
        )  # fmt: skip
    return Robot(
        **fields,
        is_opw=bool(params.is_opw),
        ik_params=params,
        opw_reason=reason,
        arm_collision=bool(arm_collision),
    )
