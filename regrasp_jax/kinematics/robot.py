"""`Robot`: a 6R or 7R serial arm read from a URDF at load time, then constants; `fk`, `ik` and link capsules.

The URDF's numbers become Python-float constants (`kinematics.chain`), so that `fk` is scalar
rotation/translation arithmetic with zeros and ones folded away at trace time; IK comes from the arm's
family (`kinematics.ik`): K candidates per pose, 8 for a 6R arm, 8·n_r for a 7R arm of the SRS or the
Panda family (n_r samples of the arm angle or of q7, the task's ``ik_samples``). Collision primitives on the chain's links are capsules
(segment + radius). Maps, plans and motions take both (a 7R arm's plans are ``regrasp-plan/3`` and
``/4``); layouts and the explorer take 6R arms only (`Robot.require_six_joints`).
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
from regrasp_jax.kinematics.ik import (
    DEFAULT_IK_SAMPLES,
    MAX_IK_SAMPLES,
    build_ik_params,
    ik_batched,
    n_candidates,
)
from regrasp_jax.kinematics.terms import IDENTITY, rot_apply, terms_to_matrix, vadd
from regrasp_jax.kinematics.urdf import ArmDescription, read_arm, read_chain
from regrasp_jax.resources import BUILTIN_ROBOTS, builtin_robot

# One jitted function each for every robot: the chain and the IK family are static (hashable) data.
_fk_jit = jax.jit(chain_fk, static_argnums=0)
_ik_jit = jax.jit(ik_batched)


@dataclass(frozen=True, eq=False)
class Robot(ArmDescription):
    """A 6R or 7R serial arm: what its URDF says (`ArmDescription`, numpy) plus its IK family, jitted kinematics.

    ``lower``/``upper`` (n_joints,) rad; capsules: ``capsule_a_local``/``capsule_b_local`` (n_capsule, 3) m in
    the frame after joint ``capsule_frame`` (-1 = root), radii ``capsule_radii`` (n_capsule,) m.
    """

    is_opw: bool = False
    ik_params: Any = None
    opw_reason: str = ""
    arm_collision: bool = True  # False: loaded with --no-arm-collision, the links are checked against nothing

    @property
    def n_joints(self) -> int:
        """Number of revolute joints on the root-to-flange chain (6 or 7)."""
        return len(self.joint_names)

    @property
    def ik_family(self) -> str:
        """The name of the arm's IK family (`kinematics.ik.FAMILIES`): "opw", "ur", "numeric", "srs", "panda"."""
        return str(self.ik_params.family)

    @property
    def ik_candidates(self) -> int:
        """K, the IK candidates per pose: 8 for the 6R families, 8·n_r for the 7R ones (SRS, Panda)."""
        return n_candidates(self.ik_params)

    def require_six_joints(self, what: str = "layouts") -> None:
        """Refuse, with `RegraspInputError`, ``what`` (layouts, the explorer) on an arm of other than 6 joints."""
        if self.n_joints != 6:
            raise _six_joints_only(self.n_joints, what, self.source)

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

    def fk(self, q: Float[ArrayLike, "*batch n_joints"]) -> Float[Array, "*batch 4 4"]:
        """T_root_flange (..., 4, 4) for q (..., n_joints) rad; jitted, differentiable."""
        return _fk_jit(self.chain, jnp.asarray(q))

    def link_frames(self, q: Float[ArrayLike, "*batch n_joints"]) -> Float[Array, "*batch n_frames 4 4"]:
        """Root-frame poses of the frames after joints 0..n_joints−1 and the flange, (..., n_joints + 1, 4, 4)."""
        q = jnp.asarray(q)
        mats = [terms_to_matrix(R, p, q.shape[:-1], q.dtype) for R, p in chain_frames(self.chain, q)]
        return jnp.stack(mats, axis=-3)

    def link_capsules(
        self, q: Float[ArrayLike, "*batch n_joints"]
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
    ) -> tuple[Float[Array, "*batch K n_joints"], Bool[Array, "*batch K"]]:
        """Every IK candidate: q (..., K, n_joints) rad and valid (..., K) (limits and FK(q) = T);
        K = `ik_candidates`."""
        q, valid, _ = self._ik_full(T_root_flange)
        return q, valid

    def ik_margins(self, T_root_flange: Float[ArrayLike, "*batch 4 4"]) -> Float[Array, "*batch K"]:
        """Smooth IK slack per candidate (..., K), rad: > 0 exactly where the candidate is valid."""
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


def chain_joint_count(path_or_builtin: str | Path) -> int:
    """The revolute joints on the root-to-flange chain of ``builtin:NAME`` or a URDF (a cheap parse: no
    meshes, no torch), for refusing early what a 7-joint arm cannot do (`require_six_joint_arm`)."""
    return len(read_chain(_resolve(path_or_builtin)).joint_names)


def require_six_joint_arm(path_or_builtin: str | Path, what: str = "layouts") -> None:
    """Refuse early, with `RegraspInputError`, ``what`` (layouts, the explorer: 6-joint arms only) on a
    7-joint arm (from the URDF's chain alone: before any model is loaded or map computed); other joint
    counts are `load_robot`'s to refuse."""
    n = chain_joint_count(path_or_builtin)
    if n == 7:
        raise _six_joints_only(n, what, str(path_or_builtin))


def _six_joints_only(n_joints: int, what: str, file: Any) -> RegraspInputError:
    """The one refusal of what takes 6-joint arms only (layouts, the explorer) on an arm of ``n_joints``."""
    return RegraspInputError(
        f"{n_joints}-joint {what} are not supported yet; `regrasp map` and `regrasp plan` work",
        file=file,
        fix=f"map or plan this arm with `regrasp map TASK` or `regrasp plan TASK`; for {what}, use a 6-joint arm",
    )


def load_robot(
    path_or_builtin: str | Path,
    *,
    cache_dir: Path | None = None,
    package_paths: Sequence[Path] = (),
    arm_collision: bool = True,
    ik_samples: int = DEFAULT_IK_SAMPLES,
) -> Robot:
    """Load a 6R or an SRS / Panda-like 7R arm from ``builtin:NAME`` or a URDF path, with its IK family and collision model.

    ``cache_dir``: where the parsed URDF and its fitted capsules are kept (`kinematics.urdf.read_arm`;
    None: parsed every time). ``package_paths``: folders searched for ``package://`` meshes after those
    above the URDF. ``arm_collision=False`` drops the links' collision geometry (nothing is checked
    against the arm; outputs say so). ``ik_samples``: n_r, the samples per pose of a 7R arm's free
    parameter (the arm angle, q7; the task's ``ik_samples``; 1..16, ignored for a 6R arm).
    Raises `RegraspInputError` (naming the file) for a missing/malformed file, entity declarations, a
    non-tree link graph, joints other than 6 or 7 revolute ones on the root-to-flange chain, a 7-joint arm
    of neither 7R family, missing limits.
    """
    path = _resolve(path_or_builtin)
    if not (isinstance(ik_samples, int) and 1 <= ik_samples <= MAX_IK_SAMPLES):
        raise RegraspInputError(
            f"ik_samples = {ik_samples!r}: a 7-joint arm's samples per pose must be an integer in "
            f"1..{MAX_IK_SAMPLES} (the map's int8 branch array holds the candidate's index, 8·n_r ≤ 128)",
            file=str(path_or_builtin),
            fix=f"give ik_samples between 1 and {MAX_IK_SAMPLES}",
        )
    arm = read_arm(path, cache_dir, package_paths)
    params, reason = build_ik_params(arm.chain, arm.lower, arm.upper, ik_samples)
    if params is None:
        n = len(arm.joint_names)
        raise RegraspInputError(
            f"the chain {arm.root_link!r} → {arm.flange_link!r} has {n} revolute joints but no IK family takes "
            f"it ({reason}); only 6-joint arms and 7-joint arms of the SRS or the Panda family are supported "
            "(the numeric IK fallback is 6R)",
            file=path,
            fix="give a 6-joint arm, or a 7-joint arm with a ZYZ spherical shoulder and a ZYZ spherical wrist, "
            "as the KUKA iiwa's (builtin:iiwa14), or axes 5 ⟂ 6 meeting at the wrist, as the Franka Panda's "
            "(builtin:panda)",
        )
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
