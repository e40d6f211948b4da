"""IK: completeness and exactness of the 8 OPW branches, singular and unreachable targets, margins and
their gradients, the numeric fallback."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from regrasp_jax.kinematics import ik as IK
from regrasp_jax.kinematics import numeric
from regrasp_jax.kinematics import opw as OPW
from regrasp_jax.kinematics.robot import load_robot
from regrasp_jax.tolerances import IK_POS_TOL

DATA = Path(__file__).parent / "data"
ARMS = ["builtin:puma560", "builtin:irb120"]
# FK(IK(T)) = T to this (m and rotation entries); the branches' validity uses ik.POS_TOL / ROT_TOL.
ROUNDTRIP_TOL = 1e-9
# "IK returned q itself": angle difference modulo 2π (rad); away from singularities the closed form
# reproduces q to ~1e-12.
SAME_Q_TOL = 1e-6


@functools.cache
def _robot(name):
    return load_robot(name)


@pytest.fixture(scope="module", params=ARMS)
def robot(request):
    return _robot(request.param)


def _angle_diff(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi)


def test_fk_ik_roundtrip_and_completeness_1e4(robot):
    rng = np.random.default_rng(10)
    q = rng.uniform(robot.lower, robot.upper, size=(10_000, 6))
    T = np.asarray(robot.fk(q))
    qs, valid = robot.ik(T)
    qs, valid = np.asarray(qs), np.asarray(valid)
    assert qs.shape == (10_000, 8, 6) and valid.shape == (10_000, 8)
    assert np.all(np.isfinite(qs))
    err = np.abs(np.asarray(robot.fk(qs)) - T[:, None]).max(axis=(-1, -2))
    assert err[valid].max() < ROUNDTRIP_TOL
    assert np.all(qs[valid] >= robot.lower) and np.all(qs[valid] <= robot.upper)
    same = (_angle_diff(qs, q[:, None, :]).max(-1) < SAME_Q_TOL) & valid
    assert same.any(-1).all(), "IK missed an existing solution"


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(0.001, 0.999), min_size=6, max_size=6), st.sampled_from(ARMS))
def test_ik_finds_q_itself(u, name):
    robot = _robot(name)
    q = robot.lower + np.asarray(u) * (robot.upper - robot.lower)
    # on the wrist singularity q4 and q6 are not unique; test_wrist_singularity_is_finite_and_solved covers it
    theta5 = float(robot.ik_params.signs[4] * q[4] + robot.ik_params.offsets[4])
    assume(abs(np.sin(theta5)) > 1e-6)
    qs, valid = robot.ik(robot.fk(q))
    same = (_angle_diff(qs, q[None]).max(-1) < SAME_Q_TOL) & np.asarray(valid)
    assert same.any()


def test_out_of_reach_targets(robot):
    rng = np.random.default_rng(3)
    T = np.tile(np.eye(4), (200, 1, 1))
    d = rng.normal(size=(200, 3))
    T[:, :3, 3] = 3.0 * d / np.linalg.norm(d, axis=1, keepdims=True)  # 3 m: beyond both arms' reach
    qs, valid = robot.ik(T)
    m = robot.ik_margins(T)
    assert not np.asarray(valid).any()
    assert np.all(np.isfinite(np.asarray(qs))) and np.all(np.asarray(m) < 0)


def _target_from_wrist(robot, R_base_tool, C_base):
    """T_root_flange whose OPW wrist centre is C_base (OPW base frame) with tool rotation R_base_tool."""
    P = robot.ik_params
    T_bt = np.eye(4)
    T_bt[:3, :3] = R_base_tool
    T_bt[:3, 3] = C_base + float(P.c4) * R_base_tool[:, 2]
    T_rb, T_tf = np.eye(4), np.eye(4)
    T_rb[:3, :3], T_rb[:3, 3] = np.asarray(P.R_root_base), np.asarray(P.p_root_base)
    T_tf[:3, :3], T_tf[:3, 3] = np.asarray(P.R_tool_flange), np.asarray(P.p_tool_flange)
    return T_rb @ T_bt @ T_tf


def test_wrist_singularity_is_finite_and_solved(robot):
    """θ5 = 0: the convention puts joint 4 at the centre of its range; the target is still reached."""
    rng = np.random.default_rng(4)
    q = rng.uniform(0.5 * robot.lower, 0.5 * robot.upper, size=(50, 6))
    q[:, 4] = -np.asarray(robot.ik_params.offsets)[4] * np.asarray(robot.ik_params.signs)[4]
    T = np.asarray(robot.fk(q))
    qs, valid = robot.ik(T)
    qs, valid = np.asarray(qs), np.asarray(valid)
    assert np.all(np.isfinite(qs)) and valid.any(-1).all()
    err = np.abs(np.asarray(robot.fk(qs)) - T[:, None]).max(axis=(-1, -2))
    assert err[valid].max() < IK_POS_TOL
    centre4 = 0.5 * (robot.lower[3] + robot.upper[3])
    assert np.any(np.abs(qs[valid][:, 3] - centre4) < 1e-12)


def test_wrist_over_shoulder_axis_is_finite(robot):
    """Wrist centre on the joint-1 axis: reachable (joint 1 at its centre) when b = 0, unreachable else."""
    P = robot.ik_params
    k = float(np.hypot(P.a2, P.c3))
    C = np.array([0.0, 0.0, float(P.c1) + 0.5 * (float(P.c2) + k)])
    T = _target_from_wrist(robot, np.eye(3)[[0, 1, 2]], C)
    qs, valid = robot.ik(T)
    m = robot.ik_margins(T)
    Ts = jnp.asarray(np.broadcast_to(T, (N_GRAD, 4, 4)))
    g = _jacs(robot)[0](Ts[:, :3, 3], Ts)
    assert np.all(np.isfinite(np.asarray(qs))) and np.all(np.isfinite(np.asarray(m)))
    assert np.all(np.isfinite(np.asarray(g)))
    if abs(float(P.b)) > 0:
        assert not np.asarray(valid).any()
    else:
        err = np.abs(np.asarray(robot.fk(qs)) - T[None]).max(axis=(-1, -2))
        assert np.asarray(valid).any() and err[np.asarray(valid)].max() < IK_POS_TOL


def _random_targets(robot, n, seed):
    """Half reachable (FK of random q), half random positions in a box around the arm."""
    rng = np.random.default_rng(seed)
    T = np.array(robot.fk(rng.uniform(robot.lower, robot.upper, size=(n, 6))))
    T[n // 2 :, :3, 3] = rng.uniform(-1.2, 1.2, size=(n - n // 2, 3)) + np.array(
        [0, 0, float(robot.ik_params.c1)]
    )
    return T


def test_margins_positive_exactly_where_valid(robot):
    T = _random_targets(robot, 4000, 5)
    _, valid = robot.ik(T)
    m = np.asarray(robot.ik_margins(T))
    assert np.all(np.isfinite(m))
    np.testing.assert_array_equal(m > 0, np.asarray(valid))
    assert 0.05 < np.asarray(valid).mean() < 0.95  # both sides of the boundary were sampled


# one batch size for every gradient check, so that each jitted Jacobian compiles once per arm
N_GRAD = 64


@functools.cache
def _branches(robot):
    return jax.jit(jax.vmap(functools.partial(OPW.opw_branches, robot.ik_params)))


@functools.cache
def _jacs(robot):
    """Jitted, vmapped (jacrev, jacfwd) of the margins (8,) wrt the target position, (n, 8, 3)."""

    def f(p, T):
        return robot.ik_margins(T.at[:3, 3].set(p))

    return tuple(jax.jit(jax.vmap(jac(f))) for jac in (jax.jacrev, jax.jacfwd))


def test_margin_gradients_finite_everywhere(robot):
    T = jnp.asarray(_random_targets(robot, N_GRAD, 6))
    for jac in _jacs(robot):
        g = np.asarray(jac(T[:, :3, 3], T))
        assert g.shape == (N_GRAD, 8, 3) and np.all(np.isfinite(g))


def _far_from_kinks(robot, T, p_eps=1e-4):
    """(n, 8): True unless near a named kink (min switching, angle wrap, wrist singularity)."""
    br = _branches(robot)(T[:, :3, :3], T[:, :3, 3])
    terms = np.concatenate([np.asarray(br["reach_slack"])[..., None], np.asarray(br["joint_slack"])], axis=-1)
    srt = np.sort(terms, axis=-1)
    min_gap = srt[..., 1] - srt[..., 0]
    q = np.asarray(br["q"])
    centre = 0.5 * (robot.lower + robot.upper)
    wrap_gap = np.abs(np.abs(q - centre) - np.pi).min(axis=-1)
    sin5 = np.asarray(br["sin_theta5"])
    return (min_gap > p_eps) & (wrap_gap > p_eps) & (sin5 > 0.05)


def test_margin_gradients_equal_finite_differences_away_from_kinks(robot):
    h = 1e-7
    T = jnp.asarray(_random_targets(robot, N_GRAD, 7))
    g = np.asarray(_jacs(robot)[0](T[:, :3, 3], T))
    fd = np.zeros_like(g)
    for k, e in enumerate(np.eye(3)):
        up = np.asarray(robot.ik_margins(T.at[:, :3, 3].add(h * e)))
        down = np.asarray(robot.ik_margins(T.at[:, :3, 3].add(-h * e)))
        fd[..., k] = (up - down) / (2 * h)
    ok = _far_from_kinks(robot, T)
    np.testing.assert_allclose(g[ok], fd[ok], atol=1e-5, rtol=1e-5)
    assert ok.sum() > 120


def test_jacfwd_equals_jacrev(robot):
    T = jnp.asarray(_random_targets(robot, N_GRAD, 8))
    rev, fwd = (np.asarray(j(T[:, :3, 3], T)) for j in _jacs(robot))
    np.testing.assert_allclose(fwd, rev, atol=1e-9)


def test_named_kinks_are_finite():
    """Angle wrap (PUMA joint 4 at the centre ± π) and the wrist singularity: gradients stay finite."""
    robot = _robot("builtin:puma560")
    q = np.array([[0.3, 0.2, -0.4, np.pi, 0.7, 0.1], [0.3, 0.2, -0.4, 0.5, 0.0, 0.1]])
    T = robot.fk(np.resize(q, (N_GRAD, 6)))
    for jac in _jacs(robot):
        assert np.all(np.isfinite(np.asarray(jac(T[:, :3, 3], T))))


def test_kernel_vmap_jit_with_params_as_argument(robot):
    T = jnp.asarray(_random_targets(robot, 16, 9))
    f = jax.jit(jax.vmap(IK.ik_kernel, in_axes=(None, 0, 0)))
    q, valid, margin = f(robot.ik_params, T[:, :3, :3], T[:, :3, 3])
    q2, valid2 = robot.ik(T)
    assert q.shape == (16, 8, 6) and valid.shape == margin.shape == (16, 8)
    np.testing.assert_array_equal(np.asarray(valid), np.asarray(valid2))
    np.testing.assert_allclose(np.asarray(q), np.asarray(q2), atol=1e-12)


def test_soft_max_margin_is_smooth_upper_bound():
    m = jnp.asarray([[-0.2, 0.1, 0.05, -1.0, 0.0, 0.02, -0.3, 0.09]])
    s = IK.soft_max_margin(m, 0.01)
    assert s.shape == (1,) and float(s[0]) >= 0.1


def test_numeric_fallback_finds_the_closed_forms_branches(robot):
    # the OPW arms' closed form is complete (test above): the fraction of its valid branches that the
    # numeric fallback, run on the same chain, finds to 1e-4 rad (measured 0.994 on the PUMA 560 and 0.980 on the IRB 120: the misses are targets near a singularity or a joint limit)
    params, _ = numeric.FAMILY.build(robot.chain, robot.lower, robot.upper)
    num = dataclasses.replace(robot, ik_params=params, opw_reason="")
    rng = np.random.default_rng(12)
    q = rng.uniform(robot.lower, robot.upper, size=(100, 6))
    T = np.asarray(robot.fk(q))
    qa, va = (np.asarray(x) for x in robot.ik(T))
    qn, vn = (np.asarray(x) for x in num.ik(T))
    d = _angle_diff(qn[:, :, None, :], qa[:, None, :, :]).max(-1)  # (target, numeric slot, branch)
    match = (d < 1e-4) & va[:, None, :] & vn[:, :, None]
    assert match.any(-1)[vn].all(), "a numeric branch that the closed form does not have"
    found = match.any(1)[va].mean()
    print(f"{robot.name}: the numeric fallback finds {found:.3f} of the closed form's valid branches")
    assert found >= 0.95


def test_numeric_fallback_complete_on_99_percent():
    # the UR5-like arm has the UR closed form (kinematics.ur); the fallback is tested on it by hand
    ur_like = load_robot(DATA / "robot_ur5_like.urdf")
    params, _ = numeric.FAMILY.build(ur_like.chain, ur_like.lower, ur_like.upper)
    robot = dataclasses.replace(ur_like, ik_params=params, opw_reason="")
    rng = np.random.default_rng(11)
    q = rng.uniform(robot.lower, robot.upper, size=(400, 6))
    T = np.asarray(robot.fk(q))
    qs, valid = robot.ik(T)
    qs, valid = np.asarray(qs), np.asarray(valid)
    assert qs.shape == (400, 8, 6) and np.all(np.isfinite(qs))
    assert valid.any(-1).mean() >= 0.99
    err = np.abs(np.asarray(robot.fk(qs)) - T[:, None]).max(axis=(-1, -2))
    assert err[valid].max() < IK_POS_TOL
    m = np.asarray(robot.ik_margins(T))
    np.testing.assert_array_equal(m > 0, valid)
    far = np.array(T)
    far[:, :3, 3] *= 10.0
    _, v_far = robot.ik(far[:20])
    assert not np.asarray(v_far).any()


def test_spd_solve_equals_numpy_on_damped_normal_equations():
    # what the numeric fallback solves: H = JᵀJ + λI from random 12 x 6 Jacobians, λ as small as it gets
    rng = np.random.default_rng(3)
    for lam in (1e-12, 1e-4, 1.0):
        J = rng.normal(size=(50, 12, 6))
        H = np.einsum("nki,nkj->nij", J, J) + lam * np.eye(6)
        b = rng.normal(size=(50, 6))
        x = np.asarray(jax.vmap(numeric.spd_solve)(jnp.asarray(H), jnp.asarray(b)))
        ref = np.linalg.solve(H, b[..., None])[..., 0]
        # float64 Cholesky of a well-conditioned 6 x 6 system: agreement to round-off times its condition
        cond = np.linalg.cond(H)
        assert np.all(np.abs(x - ref).max(-1) <= 1e-12 * cond * np.abs(ref).max(-1) + 1e-14)
