"""Inverse kinematics of 6R arms behind one interface: the first `IKFamily` whose builder accepts the chain.

Families, tried in order: OPW (`kinematics.opw`, the closed form of ortho-parallel arms with a spherical
wrist), UR (`kinematics.ur`, the closed form of arms with three parallel middle axes and an offset wrist),
then the numeric fallback (`kinematics.numeric`), which accepts any 6R chain. Every kernel
returns, for one pose, q (n_branch, 6) rad, valid (n_branch,) and margin (n_branch,) rad, > 0 exactly
where valid. A new family is one module with a ``FAMILY`` added to ``FAMILIES``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from regrasp_jax._typing import ArrayLike
from regrasp_jax.kinematics import numeric, opw, ur
from regrasp_jax.kinematics.chain import Chain
from regrasp_jax.kinematics.family import IKFamily, IKParams

FAMILIES: tuple[IKFamily, ...] = (opw.FAMILY, ur.FAMILY, numeric.FAMILY)
_BY_NAME = {f.name: f for f in FAMILIES}


def build_ik_params(chain: Chain, lower: np.ndarray, upper: np.ndarray) -> tuple[IKParams, str]:
    """IK parameters of the first family that accepts the chain, and why the ones before it did not."""
    reasons: list[str] = []
    for family in FAMILIES:
        params, reason = family.build(chain, lower, upper)
        if params is not None:
            return params, "; ".join(reasons)
        reasons.append(reason)
    raise AssertionError("the numeric family accepts every chain")


def family_of(params: IKParams) -> IKFamily:
    """The `IKFamily` whose builder produced ``params``."""
    return _BY_NAME[params.family]


def ik_kernel(
    params: IKParams, R_root_flange: Float[ArrayLike, "3 3"], p_root_flange: Float[ArrayLike, "3"]
) -> tuple[Float[Array, "n_branch 6"], Bool[Array, " n_branch"], Float[Array, " n_branch"]]:
    """IK for ONE pose: q (8, 6) rad, valid (8,), margin (8,) rad (> 0 exactly where valid)."""
    return _BY_NAME[params.family].kernel(params, R_root_flange, p_root_flange)


def ik_batched(
    params: IKParams, T_root_flange: Float[ArrayLike, "*batch 4 4"]
) -> tuple[Float[Array, "*batch 8 6"], Bool[Array, "*batch 8"], Float[Array, "*batch 8"]]:
    """`ik_kernel` vmapped over any batch shape of 4x4 targets."""
    T = jnp.asarray(T_root_flange)
    if not jnp.issubdtype(T.dtype, jnp.floating):
        T = T.astype(jnp.result_type(float))
    batch = T.shape[:-2]
    flat = T.reshape((-1, 4, 4))
    q, valid, margin = jax.vmap(lambda t: ik_kernel(params, t[:3, :3], t[:3, 3]))(flat)
    return q.reshape((*batch, 8, 6)), valid.reshape((*batch, 8)), margin.reshape((*batch, 8))


def soft_max_margin(
    margins: Float[ArrayLike, "*batch n_branch"], temperature: float = 0.01
) -> Float[Array, "*batch"]:
    """Smooth max over branches, rad: temperature·logsumexp(margins / temperature)."""
    m = jnp.asarray(margins)
    return temperature * jax.nn.logsumexp(m / temperature, axis=-1)
