"""Inverse kinematics behind one interface: the first `IKFamily` whose builder accepts the chain.

Families, tried in order on the chains of their joint count: for 6R arms OPW (`kinematics.opw`, the
closed form of ortho-parallel arms with a spherical wrist), UR (`kinematics.ur`, the closed form of arms
with three parallel middle axes and an offset wrist), then the numeric fallback (`kinematics.numeric`),
which accepts any 6R chain; for 7R arms the SRS family (`kinematics.srs`, Shimizu et al. 2008: the arm
angle sampled, all seven joints in closed form; tried first, since the Panda family's conditions hold
for an SRS arm too) and the Panda family (`kinematics.panda`, He & Liu 2021: q7 sampled, the other six
in closed form), and nothing else: a 7-joint arm of another kind has no family (the numeric fallback is
6R). Every kernel returns, for one pose, its K candidates: q (K, n_joints) rad, valid (K,) and margin
(K,) rad, > 0 exactly where valid (K = 8 for the 6R families, 8·n_r for the 7R ones). A new family is one module with a ``FAMILY`` added to ``FAMILIES``.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from regrasp_jax._typing import ArrayLike
from regrasp_jax.kinematics import numeric, opw, panda, srs, ur
from regrasp_jax.kinematics.chain import Chain
from regrasp_jax.kinematics.family import IKFamily

FAMILIES: tuple[IKFamily, ...] = (opw.FAMILY, ur.FAMILY, numeric.FAMILY, srs.FAMILY, panda.FAMILY)
_BY_NAME = {f.name: f for f in FAMILIES}

#: samples per pose of a redundant arm's free parameter (the Panda family's q7, the SRS family's arm
#: angle) unless the task's ``ik_samples`` says otherwise; at most `panda.MAX_N_R` (= `srs.MAX_N_R`: the
#: map's int8 ``branch`` holds the candidate's index).
DEFAULT_IK_SAMPLES = panda.DEFAULT_N_R
MAX_IK_SAMPLES = panda.MAX_N_R


def build_ik_params(
    chain: Chain, lower: np.ndarray, upper: np.ndarray, n_samples: int = DEFAULT_IK_SAMPLES
) -> tuple[Any | None, str]:
    """IK parameters of the first family that accepts the chain, and why the ones before it did not.

    ``n_samples``: the free parameter's samples per pose of a family that has one (the Panda's q7, the
    SRS arm angle); (None, why) when no family of the chain's joint count accepts it (a 7-joint arm of
    neither 7R family).
    """
    reasons: list[str] = []
    n = len(chain.axes)
    for family in FAMILIES:
        if family.n_joints != n:
            continue
        params, reason = family.build(chain, lower, upper)
        if params is not None:
            if family.with_samples is not None:
                params = family.with_samples(params, n_samples)
            return params, "; ".join(reasons)
        reasons.append(reason)
    if not reasons:
        reasons.append(f"no IK family takes {n}-joint chains")
    return None, "; ".join(reasons)


def family_of(params: Any) -> IKFamily:
    """The `IKFamily` whose builder produced ``params``."""
    return _BY_NAME[params.family]


def n_candidates(params: Any) -> int:
    """K: the candidates `ik_kernel` returns per pose (8 for the 6R families, 8·n_r for the 7R ones)."""
    family = family_of(params)
    return family.n_branch if family.candidates is None else int(family.candidates(params))


def ik_kernel(
    params: Any, R_root_flange: Float[ArrayLike, "3 3"], p_root_flange: Float[ArrayLike, "3"]
) -> tuple[Float[Array, "K n_joints"], Bool[Array, " K"], Float[Array, " K"]]:
    """IK for ONE pose: q (K, n_joints) rad, valid (K,), margin (K,) rad (> 0 exactly where valid)."""
    return _BY_NAME[params.family].kernel(params, R_root_flange, p_root_flange)


def ik_batched(
    params: Any, T_root_flange: Float[ArrayLike, "*batch 4 4"]
) -> tuple[Float[Array, "*batch K n_joints"], Bool[Array, "*batch K"], Float[Array, "*batch K"]]:
    """`ik_kernel` vmapped over any batch shape of 4x4 targets."""
    T = jnp.asarray(T_root_flange)
    if not jnp.issubdtype(T.dtype, jnp.floating):
        T = T.astype(jnp.result_type(float))
    batch = T.shape[:-2]
    flat = T.reshape((-1, 4, 4))
    q, valid, margin = jax.vmap(lambda t: ik_kernel(params, t[:3, :3], t[:3, 3]))(flat)
    k, n = q.shape[-2:]
    return q.reshape((*batch, k, n)), valid.reshape((*batch, k)), margin.reshape((*batch, k))


def soft_max_margin(
    margins: Float[ArrayLike, "*batch n_branch"], temperature: float = 0.01
) -> Float[Array, "*batch"]:
    """Smooth max over branches, rad: temperature·logsumexp(margins / temperature)."""
    m = jnp.asarray(margins)
    return temperature * jax.nn.logsumexp(m / temperature, axis=-1)
