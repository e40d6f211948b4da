"""IK of the UR family (`kinematics.ur`) on the UR5e and a UR10e-sized arm: FK(IK(T)) = T on every valid
branch, completeness, unreachable and singular targets, f32, rounded URDF numbers (polish), agreement
with the numeric fallback, and the URDF's FK against pytorch-kinematics."""

from __future__ import annotations

import dataclasses
import functools
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import pytorch_kinematics as pk
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from regrasp_jax.kinematics import ik as IK
from regrasp_jax.kinematics import numeric, ur
from regrasp_jax.kinematics.robot import load_robot
from regrasp_jax.resources import robots_dir
from regrasp_jax.tolerances import FAMILY_VERIFY_TOL, IK_POS_TOL, IK_POS_TOL_F32, IK_ROT_TOL

DATA = Path(__file__).parent / "data"
UR5E = robots_dir() / "ur5e.urdf"
# UR10e: Universal Robots' published DH parameters (the same family, other numbers)
UR10E = {"d1": 0.1807, "a2": -0.6127, "a3": -0.57155, "d4": 0.17415, "d5": 0.11985, "d6": 0.11655}
UR5E_DH = {"d1": 0.1625, "a2": -0.425, "a3": -0.3922, "d4": 0.1333, "d5": 0.0997, "d6": 0.0996}
ARMS = ("ur5e", "ur10e")
# FK(IK(T)) = T to this (m and rotation entries): the closed form is exact for its model, which the loader
# accepts as the URDF's arm when their FK agree to FAMILY_VERIFY_TOL (ur_description's rpy 1.570796327
# is 3.2e-10 rad from π/2); twice that leaves room for round-off.
ROUNDTRIP_TOL = 2 * FAMILY_VERIFY_TOL
# "IK returned q itself": angle difference modulo 2π (rad)
SAME_Q_TOL = 1e-6
# Completeness is asked away from singularities: the model's FK miss (≤ FAMILY_VERIFY_TOL; 7e-10 for the
# UR5e's rounded rolls) moves the branch by that over the Jacobian's smallest singular value, ≈ 0.1 m
# (the wrist levers d5, d6) × sin of the distance to a singularity (wrist: θ5 − γ; elbow: the elbow
# angle; shoulder: r/|b|); at 0.02 that is ≤ 5e-7 rad < SAME_Q_TOL.
AWAY = 0.02
# a numeric solution is "the same" as an analytic branch to this (rad): its FK matches to IK_POS_TOL, so
# its joints are off by up to that over the smallest singular value of the Jacobian
AGREE_TOL = 1e-4
# the fraction of the closed form's valid branches the numeric fallback must find (README: "Robot families")
NUMERIC_COMPLETENESS = 0.99


def dh_urdf(dh: dict[str, float], rpy_half_pi: str | None = None) -> str:
    """The UR5e file with other DH numbers (and optionally its π/2 roll angles rounded)."""
    text = UR5E.read_text()
    for old, new in (
        ('xyz="0 0 0.1625"', f'xyz="0 0 {dh["d1"]}"'),
        ('xyz="-0.425 0 0"', f'xyz="{dh["a2"]} 0 0"'),
        ('xyz="-0.3922 0 0.1333"', f'xyz="{dh["a3"]} 0 {dh["d4"]}"'),
        ('xyz="0 -0.0997 ', f'xyz="0 {-dh["d5"]} '),
        ('xyz="0 0.0996 ', f'xyz="0 {dh["d6"]} '),
    ):
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    if rpy_half_pi is not None:
        text = text.replace('rpy="1.570796326589793 ', f'rpy="{rpy_half_pi} ')
        text = text.replace('rpy="1.570796327 ', f'rpy="{rpy_half_pi} ')
    return text.replace('name="ur5e"', 'name="ur_test"')


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ur")
    (folder / "ur10e.urdf").write_text(dh_urdf(UR10E))
    (folder / "ur5e_rounded.urdf").write_text(dh_urdf(UR5E_DH, rpy_half_pi="1.5708"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a closed form: no fallback warning
        return {
            "ur5e": load_robot("builtin:ur5e"),
            "ur10e": load_robot(folder / "ur10e.urdf"),
            "ur5e_rounded": load_robot(folder / "ur5e_rounded.urdf"),
        }


def _angle_diff(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi)


def _away_from_singularities(robot, q: np.ndarray) -> np.ndarray:
    """(n,) True where q is at least AWAY from the wrist, elbow and shoulder singularities."""
    P = robot.ik_params
    s, off = np.asarray(P.signs), np.asarray(P.offsets)
    wrist = np.abs(np.sin(q[:, 4] - off[5]))
    elbow = np.abs(np.sin(s[2] * q[:, 2] + np.arctan2(float(P.a2), float(P.c3)) - off[1]))
    T = np.asarray(robot.fk(q))
    R_tf, p_tf = np.asarray(P.R_tool_flange), np.asarray(P.p_tool_flange)
    p_root_tool = T[:, :3, 3] - np.einsum("nij,kj,k->ni", T[:, :3, :3], R_tf, p_tf)
    w = (p_root_tool - np.asarray(P.p_root_base)) @ np.asarray(P.R_root_base)
    r = np.sqrt(np.maximum(w[:, 0] ** 2 + w[:, 1] ** 2 - float(P.b) ** 2, 0.0))
    return (wrist > AWAY) & (elbow > AWAY) & (r / abs(float(P.b)) > AWAY)


def test_ur_arms_take_the_ur_family_with_their_dh_numbers(arms):
    """UR5e / UR10e: the UR closed form, exact (no polish); its constants are the published DH numbers."""
    for name, dh in (("ur5e", UR5E_DH), ("ur10e", UR10E)):
        P = arms[name].ik_params
        assert P.family == "ur" and not arms[name].is_opw and P.polish == 0
        assert float(P.c1) == pytest.approx(dh["d1"], abs=1e-9)
        assert float(P.c2) == pytest.approx(-dh["a2"], abs=1e-9)
        assert float(np.hypot(P.a2, P.c3)) == pytest.approx(-dh["a3"], abs=1e-9)
        assert float(P.b) == pytest.approx(dh["d4"], abs=1e-9)
        assert abs(float(P.c4)) == pytest.approx(dh["d5"], abs=1e-9)
        assert float(np.linalg.norm(P.p_tool_flange)) == pytest.approx(dh["d6"], abs=1e-9)
    assert arms["ur5e"].flange_link == "tool0" and "OPW" not in arms["ur5e"].opw_reason
    assert "not parallel" not in arms["ur5e"].opw_reason  # OPW said no for the wrist, UR accepted


def test_other_arms_are_refused_with_a_reason(arms):
    puma = load_robot("builtin:puma560")
    params, why = ur.build_ur(puma.chain, puma.lower, puma.upper)
    assert params is None and "joint axes 2 and 4 are not parallel" in why
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        skew = load_robot(DATA / "robot_skew_wrist.urdf")
    params, why = ur.build_ur(skew.chain, skew.lower, skew.upper)
    assert params is None and "joint axes 5 and 6 are not orthogonal" in why


@pytest.mark.parametrize("name", ARMS)
def test_roundtrip_and_completeness_on_2000_random_q(arms, name):
    robot = arms[name]
    rng = np.random.default_rng(20)
    q = rng.uniform(robot.lower, robot.upper, size=(2000, 6))
    T = np.asarray(robot.fk(q))
    qs, valid = (np.asarray(x) for x in robot.ik(T))
    assert qs.shape == (2000, 8, 6) and np.all(np.isfinite(qs))
    err = np.abs(np.asarray(robot.fk(qs)) - T[:, None]).max(axis=(-1, -2))
    assert err[valid].max() < ROUNDTRIP_TOL
    assert np.all(qs[valid] >= robot.lower) and np.all(qs[valid] <= robot.upper)
    same = ((_angle_diff(qs, q[:, None]).max(-1) < SAME_Q_TOL) & valid).any(-1)
    away = _away_from_singularities(robot, q)
    print(f"{name}: q found on {same.mean():.4f} of all q, {same[away].mean():.4f} away from singularities")
    assert away.mean() > 0.9 and same[away].all()
    m = np.asarray(robot.ik_margins(T))
    np.testing.assert_array_equal(m > 0, valid)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.001, 0.999), min_size=6, max_size=6), st.sampled_from(ARMS))
def test_fk_ik_on_every_valid_branch_and_q_itself(arms, u, name):
    robot = arms[name]
    q = robot.lower + np.asarray(u) * (robot.upper - robot.lower)
    T = np.asarray(robot.fk(q))
    qs, valid = (np.asarray(x) for x in robot.ik(T))
    err = np.abs(np.asarray(robot.fk(qs)) - T[None]).max(axis=(-1, -2))
    assert np.all(err[valid] < ROUNDTRIP_TOL)
    # on a singularity q may be on the reach limit (margin 0: not valid) or one of a continuum
    assume(bool(_away_from_singularities(robot, q[None])[0]))
    assert ((_angle_diff(qs, q[None]).max(-1) < SAME_Q_TOL) & valid).any()


@pytest.mark.parametrize("name", ARMS)
def test_unreachable_targets_have_no_valid_branch(arms, name):
    robot = arms[name]
    P = robot.ik_params
    rng = np.random.default_rng(3)
    T = np.tile(np.eye(4), (100, 1, 1))
    d = rng.normal(size=(100, 3))
    T[:, :3, 3] = 3.0 * d / np.linalg.norm(d, axis=1, keepdims=True)  # 3 m: beyond both arms' reach
    # wrist point on joint 1's axis: inside the cylinder of radius b (UR's d4) that it can never enter
    R_rb, p_rb = np.asarray(P.R_root_base), np.asarray(P.p_root_base)
    R_tf, p_tf = np.asarray(P.R_tool_flange), np.asarray(P.p_tool_flange)
    for i, z in enumerate(np.linspace(-0.3, 0.8, 20)):
        T[i, :3, 3] = p_rb + R_rb @ np.array([0.0, 0.0, z]) + T[i, :3, :3] @ R_tf.T @ p_tf
    qs, valid = (np.asarray(x) for x in robot.ik(T))
    m = np.asarray(robot.ik_margins(T))
    assert not valid.any() and np.all(np.isfinite(qs)) and np.all(m < 0)


def _margin_jacobian(robot):
    def f(p, T):
        return robot.ik_margins(T.at[:3, 3].set(p))

    return jax.jit(jax.vmap(jax.jacrev(f)))


@pytest.mark.parametrize("name", ARMS)
def test_singular_targets_are_finite_and_solved(arms, name):
    """Wrist singular (θ5 = γ, γ + π), elbow stretched (reach limit): finite q, margins and gradients."""
    robot = arms[name]
    P = robot.ik_params
    rng = np.random.default_rng(4)
    q = rng.uniform(0.5 * robot.lower, 0.5 * robot.upper, size=(48, 6))
    gamma = float(P.offsets[5])
    q[:16, 4] = gamma
    q[16:32, 4] = gamma + np.pi
    ang3 = float(np.arctan2(P.a2, P.c3))
    q[32:, 2] = float(P.signs[2]) * (float(P.offsets[1]) - ang3)  # elbow angle 0: the arm stretched
    q[32:, 2] = q[32:, 2] - 2 * np.pi * np.round(q[32:, 2] / (2 * np.pi))
    T = np.asarray(robot.fk(q))
    qs, valid = (np.asarray(x) for x in robot.ik(T))
    m = np.asarray(robot.ik_margins(T))
    assert np.all(np.isfinite(qs)) and np.all(np.isfinite(m))
    err = np.abs(np.asarray(robot.fk(qs)) - T[:, None]).max(axis=(-1, -2))
    assert valid[:32].any(-1).all() and err[valid].max() < IK_POS_TOL
    g = np.asarray(_margin_jacobian(robot)(jnp.asarray(T[:, :3, 3]), jnp.asarray(T)))
    assert g.shape == (48, 8, 3) and np.all(np.isfinite(g))


@pytest.mark.parametrize("name", ARMS)
def test_margin_gradients_are_finite_on_random_targets(arms, name):
    robot = arms[name]
    rng = np.random.default_rng(6)
    T = np.array(robot.fk(rng.uniform(robot.lower, robot.upper, size=(48, 6))))
    T[24:, :3, 3] = rng.uniform(-1.2, 1.2, size=(24, 3))
    g = np.asarray(_margin_jacobian(robot)(jnp.asarray(T[:, :3, 3]), jnp.asarray(T)))
    assert np.all(np.isfinite(g))


def test_float32_kernel(arms):
    """The kernel in float32 (params and target): valid branches meet the float32 tolerances."""
    robot = arms["ur5e"]
    P32 = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), robot.ik_params)
    rng = np.random.default_rng(7)
    q = rng.uniform(robot.lower, robot.upper, size=(500, 6))
    T = np.asarray(robot.fk(q))
    T32 = jnp.asarray(T, jnp.float32)
    qs, valid, margin = jax.jit(jax.vmap(IK.ik_kernel, in_axes=(None, 0, 0)))(
        P32, T32[:, :3, :3], T32[:, :3, 3]
    )
    assert qs.dtype == jnp.float32 and np.all(np.isfinite(np.asarray(qs)))
    qs, valid = np.asarray(qs, np.float64), np.asarray(valid)
    err = np.abs(np.asarray(robot.fk(qs)) - T[:, None]).max(axis=(-1, -2))
    assert err[valid].max() < IK_POS_TOL_F32
    assert valid.any(-1).mean() > 0.99
    np.testing.assert_array_equal(np.asarray(margin) > 0, valid)


def test_rounded_urdf_numbers_keep_the_closed_form_polished(arms):
    """rpy 1.5708 for π/2 (3.7e-6 rad off): the UR closed form of the ideal arm, polished on the URDF."""
    robot = arms["ur5e_rounded"]
    P = robot.ik_params
    assert P.family == "ur" and P.polish > 0 and 0.0 < P.model_error < 1e-4
    rng = np.random.default_rng(8)
    q = rng.uniform(robot.lower, robot.upper, size=(500, 6))
    T = np.asarray(robot.fk(q))
    qs, valid = (np.asarray(x) for x in robot.ik(T))
    err = np.abs(np.asarray(robot.fk(qs)) - T[:, None]).max(axis=(-1, -2))
    assert err[valid].max() <= max(IK_POS_TOL, IK_ROT_TOL)
    same = ((_angle_diff(qs, q[:, None]).max(-1) < SAME_Q_TOL) & valid).any(-1)
    away = _away_from_singularities(robot, q)
    assert same[away].mean() >= 0.99, same[away].mean()


def test_kernel_vmap_jit_with_params_as_argument(arms):
    robot = arms["ur10e"]
    T = jnp.asarray(robot.fk(np.random.default_rng(9).uniform(robot.lower, robot.upper, size=(16, 6))))
    q, valid, margin = jax.jit(jax.vmap(IK.ik_kernel, in_axes=(None, 0, 0)))(
        robot.ik_params, T[:, :3, :3], T[:, :3, 3]
    )
    q2, valid2 = robot.ik(T)
    assert q.shape == (16, 8, 6) and valid.shape == margin.shape == (16, 8)
    np.testing.assert_array_equal(np.asarray(valid), np.asarray(valid2))
    np.testing.assert_allclose(np.asarray(q), np.asarray(q2), atol=1e-12)


@functools.cache
def _numeric(robot):
    params, _ = numeric.FAMILY.build(robot.chain, robot.lower, robot.upper)
    return dataclasses.replace(robot, ik_params=params)


@pytest.mark.parametrize("name", ARMS)
def test_numeric_fallback_finds_only_analytic_branches(arms, name):
    """Every valid numeric solution is one of the analytic branches, and it finds nearly all of them."""
    robot = arms[name]
    num = _numeric(robot)
    rng = np.random.default_rng(10)
    q = rng.uniform(robot.lower, robot.upper, size=(200, 6))
    T = np.asarray(robot.fk(q))
    qa, va = (np.asarray(x) for x in robot.ik(T))
    qn, vn = (np.asarray(x) for x in num.ik(T))
    d = _angle_diff(qn[:, :, None, :], qa[:, None, :, :]).max(-1)  # (n, numeric seed, analytic branch)
    match = (d < AGREE_TOL) & va[:, None, :]
    assert match.any(-1)[vn].all(), "a numeric solution is not among the analytic branches"
    found = (match & vn[:, :, None]).any(1)  # (n, analytic branch)
    fraction = found[va].mean()
    print(f"{name}: numeric fallback finds {fraction:.3f} of the valid analytic branches "
          f"({vn.any(-1).mean():.3f} of the targets with at least one)")  # fmt: skip
    # measured 0.999 (UR5e) and 1.000 (UR10e-sized) on these 200 targets, 0.61 and 0.59 with the
    # 8 seeds before clustering; the bound leaves room for a target or two near a singularity
    assert fraction >= NUMERIC_COMPLETENESS
    assert len({tuple(np.round(b, 6)) for b in qn[0][vn[0]]}) == vn[0].sum()  # slots hold distinct branches


@pytest.mark.parametrize("name", ARMS)
def test_fk_matches_pytorch_kinematics(arms, name):
    robot = arms[name]
    rng = np.random.default_rng(0)
    q = rng.uniform(robot.lower, robot.upper, size=(1000, 6))
    chain = pk.build_serial_chain_from_urdf(Path(robot.source).read_bytes(), robot.flange_link)
    T_pk = chain.to(dtype=torch.float64).forward_kinematics(torch.tensor(q)).get_matrix().numpy()
    # pytorch-kinematics parses origins through float32: 1e-6 as in tests/test_robot.py
    assert np.abs(np.asarray(robot.fk(q)) - T_pk).max() < 1e-6
