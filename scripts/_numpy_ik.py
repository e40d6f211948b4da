"""Our analytic OPW IK (regrasp_jax.ik) ported to vectorised numpy: the benchmark's numpy reference.

Same model, branch order and conventions as ``ik.opw_branches`` (atan2 / acos, joint wrap to the
range nearest its centre, strict limits); no FK check (the closed form is exact).
"""

from __future__ import annotations

import numpy as np


def opw_valid(P, R_root_flange: np.ndarray, p_root_flange: np.ndarray) -> np.ndarray:
    """(n, 8) bool: branch reachable and strictly inside the joint limits, for n root-frame flange poses."""
    return opw_solve(P, R_root_flange, p_root_flange)[1]


def opw_solve(P, R_root_flange: np.ndarray, p_root_flange: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q (n, 8, 6) rad and valid (n, 8) for n root-frame flange poses."""
    f = lambda x: np.asarray(x, dtype=np.float64)  # noqa: E731
    a1, a2, b, c1, c2, c3, c4 = (float(f(getattr(P, k))) for k in ("a1", "a2", "b", "c1", "c2", "c3", "c4"))
    sign, off, lo, hi = f(P.signs), f(P.offsets), f(P.lower), f(P.upper)
    Rb, pb, Rt, pt = f(P.R_root_base), f(P.p_root_base), f(P.R_tool_flange), f(P.p_tool_flange)
    R = np.einsum("ji,njk,lk->nil", Rb, R_root_flange, Rt)  # T_base_tool
    p = np.einsum("ji,nj->ni", Rb, p_root_flange - pb) - np.einsum("nij,j->ni", R, pt)
    c = p - c4 * R[:, :, 2]
    cx, cy, cz = c[:, 0], c[:, 1], c[:, 2]
    rho2 = cx * cx + cy * cy
    r = np.sqrt(np.maximum(rho2 - b * b, 1e-30))
    ok_rho = rho2 > b * b if b != 0 else np.ones_like(rho2, dtype=bool)
    phi = np.arctan2(cy, cx)
    th1 = np.stack([phi - np.arctan2(b, r), phi - np.arctan2(b, -r)], 1)  # (n, 2)
    vx = np.stack([r - a1, -(r + a1)], 1)
    vz = (cz - c1)[:, None]
    s2 = vx * vx + vz * vz
    s = np.sqrt(np.maximum(s2, 1e-30))
    k2 = a2 * a2 + c3 * c3
    k = np.sqrt(k2)
    gamma = np.arccos(np.clip((s2 - c2 * c2 - k2) / (2 * c2 * k), -1, 1))
    delta = np.arccos(np.clip((s2 + c2 * c2 - k2) / (2 * s * c2), -1, 1))
    beta = np.arctan2(vx, vz)
    psi = np.arctan2(a2, c3)
    reach = (c2 + k - s > 0) & (s - abs(c2 - k) > 0) & ok_rho[:, None]
    e = np.array([1.0, -1.0])
    t1 = np.repeat(th1, 2, axis=1)  # (n, 4) shoulder-major
    t2 = (beta[:, :, None] - e[None, None, :] * delta[:, :, None]).reshape(-1, 4)
    t3 = (e[None, None, :] * gamma[:, :, None] - psi).reshape(-1, 4)
    ok4 = np.repeat(reach, 2, axis=1)
    c1_, s1_ = np.cos(t1), np.sin(t1)
    ct, st = np.cos(t2 + t3), np.sin(t2 + t3)
    X = c1_[..., None] * R[:, None, 0, :] + s1_[..., None] * R[:, None, 1, :]  # (n, 4, 3)
    Y = c1_[..., None] * R[:, None, 1, :] - s1_[..., None] * R[:, None, 0, :]
    Z = np.broadcast_to(R[:, None, 2, :], X.shape)
    w02 = ct * X[..., 2] - st * Z[..., 2]
    w12 = Y[..., 2]
    w22 = st * X[..., 2] + ct * Z[..., 2]
    w20 = st * X[..., 0] + ct * Z[..., 0]
    w21 = st * X[..., 1] + ct * Z[..., 1]
    sb = np.sqrt(w02 * w02 + w12 * w12)
    t5 = np.arctan2(sb, w22)
    sing = sb < 1e-8
    centre = 0.5 * (lo + hi)
    t4c = sign[3] * centre[3] + off[3]
    t4 = np.where(sing, t4c, np.arctan2(w12, w02))
    w00 = ct * X[..., 0] - st * Z[..., 0]
    w10 = Y[..., 0]
    t6s = np.where(w22 > 0, np.arctan2(w10, w00) - t4c, t4c - np.arctan2(-w10, -w00))
    t6 = np.where(sing, t6s, np.arctan2(w21, -w20))
    theta = np.stack(
        [
            np.concatenate([t1, t1], 1),
            np.concatenate([t2, t2], 1),
            np.concatenate([t3, t3], 1),
            np.concatenate([t4, t4 + np.pi], 1),
            np.concatenate([t5, -t5], 1),
            np.concatenate([t6, t6 + np.pi], 1),
        ],
        -1,
    )  # (n, 8, 6)
    q = sign * (theta - off)
    d = q - centre
    q = centre + d - 2 * np.pi * np.round(d / (2 * np.pi))
    inside = np.all((q - lo > 0) & (hi - q > 0), axis=-1)
    return q, inside & np.concatenate([ok4, ok4], 1)
