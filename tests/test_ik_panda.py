"""IK of the Panda family (`kinematics.panda`) on the Franka Emika Panda and Panda-like arms of other numbers:
the URDF against Franka's DH table and pytorch-kinematics, FK(IK(T)) = T on every valid candidate (float64
and float32), completeness at sampled q7, unreachable targets, no NaN at singular configurations, detection
of the family, and the loaders: the Panda loads as a 7-joint `Robot` of the Panda family, a 7-joint arm of
another kind is refused naming the file."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import pytorch_kinematics as pk
import torch
from franka import FLANGE_D, FRANKA_DH
from hypothesis import given, settings
from hypothesis import strategies as st
from pk64 import pk_float64

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.kinematics import panda
from regrasp_jax.kinematics.chain import chain_fk, chain_fk_numpy
from regrasp_jax.kinematics.family import pose_error
from regrasp_jax.kinematics.robot import load_robot
from regrasp_jax.kinematics.urdf import read_arm, read_chain
from regrasp_jax.resources import robots_dir
from regrasp_jax.tolerances import IK_POS_TOL_F32, IK_ROT_TOL_F32

PANDA = robots_dir() / "panda.urdf"
# A Panda-like arm of other numbers: every length changed, an offset d4 = 0.02 m along axis 4 (the Panda
# has none: it makes |W − S| depend on q4 through an out-of-plane part) and a4 ≠ −a3 (the wrist point is
# not above the shoulder at q = 0)
VARIANT = (
    ('xyz="0 0 0.333"', 'xyz="0 0 0.36"'),
    ('xyz="0 -0.316 0"', 'xyz="0 -0.35 0"'),
    ('xyz="0.0825 0 0"', 'xyz="0.07 -0.02 0"'),
    ('xyz="-0.0825 0.384 0"', 'xyz="-0.095 0.41 0"'),
    ('xyz="0.088 0 0"', 'xyz="0.1 0 0"'),
    ('xyz="0 0 0.107"', 'xyz="0 0 0.12"'),
)
# FK(IK(T)) = T, float64 (m and rotation entries): the closed form is exact for the ideal arm, which these
# URDFs are to round-off (the builder measures ≤ 1e-15); 1e-9 leaves room for the ~1e-13 the 8 x 16
# branches reach near singular targets
ROUNDTRIP_TOL = 1e-9
# float32: the kernel accepts a branch whose float32 FK is within IK_POS_TOL_F32 / IK_ROT_TOL_F32; its
# float64 FK differs from that by float32 rounding of ~30 products (~1e-5), hence twice the tolerance
ROUNDTRIP_TOL_F32 = 2 * max(IK_POS_TOL_F32, IK_ROT_TOL_F32)
# "IK returned q itself": angle difference modulo 2π (rad)
SAME_Q_TOL = 1e-6
# pytorch-kinematics against our chain, float64 (see `pk_float64`): both compose the same 8 transforms in
# float64 (round-off ~1e-16 m), so anything above 1e-9 m is a different chain, not rounding
PK_TOL = 1e-9
N_R = 16
BATCH = 48


def _variant_text(pairs=VARIANT) -> str:
    text = PANDA.read_text()
    for old, new in pairs:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text.replace('name="panda"', 'name="panda_variant"')


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    """{name: (SerialChain, PandaParams float64)} for the Panda and the variant."""
    folder = tmp_path_factory.mktemp("panda")
    (folder / "variant.urdf").write_text(_variant_text())
    out = {}
    for name, path in (("panda", PANDA), ("variant", folder / "variant.urdf")):
        sc = read_chain(path)
        P, why = panda.build_panda(sc.chain, sc.lower, sc.upper)
        assert P is not None, why
        out[name] = (sc, P)
    return out


@functools.cache
def _candidates_fn(n_r: int):
    """jit(vmap(candidates)) over poses, compiled once per dtype and arm (the params are traced)."""
    return jax.jit(jax.vmap(lambda P, R, p: panda.panda_candidates(P, R, p, n_r), in_axes=(None, 0, 0)))


def _cast(P, dtype):
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), P)


def _fk_batch(sc, q: np.ndarray) -> np.ndarray:
    return np.stack([chain_fk_numpy(sc.chain, qi)[1] for qi in q])


def _random_q(sc, rng, n: int, q7_on_samples: bool = False) -> np.ndarray:
    q = rng.uniform(sc.lower, sc.upper, size=(n, 7))
    if q7_on_samples:
        lo, hi = sc.lower[6], sc.upper[6]
        q[:, 6] = lo + (rng.integers(0, N_R, size=n) + 0.5) / N_R * (hi - lo)
    return q


def _angle_diff(a, b):
    return np.abs((a - b + np.pi) % (2 * np.pi) - np.pi)


# --- the URDF ---------------------------------------------------------------------------------------------


def _mdh_fk(q: np.ndarray) -> np.ndarray:
    """Franka's table composed as Craig's modified DH, Rx(α) Tx(a) Rz(θ) Tz(d), then the flange."""

    def mdh(a, d, alpha, theta):
        ca, sa, ct, st_ = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
        return np.array(
            [
                [ct, -st_, 0, a],
                [st_ * ca, ct * ca, -sa, -d * sa],
                [st_ * sa, ct * sa, ca, d * ca],
                [0, 0, 0, 1],
            ]
        )

    T = np.eye(4)
    for (a, d, alpha), t in zip(FRANKA_DH, q, strict=True):
        T = T @ mdh(a, d, alpha, t)
    return T @ mdh(0.0, FLANGE_D, 0.0, 0.0)


def test_urdf_is_frankas_table():
    """panda_link8 of the URDF is where Franka's modified-DH table puts the flange, at random q; tool0 is
    the flange turned by −π/4 about its z; limits and speeds are the published ones."""
    sc = read_chain(PANDA)
    assert sc.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert sc.flange_link == "tool0" and sc.root_link == "panda_link0"
    np.testing.assert_array_equal(sc.lower, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
    np.testing.assert_array_equal(sc.upper, [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
    np.testing.assert_array_equal(sc.velocity, [2.175] * 4 + [2.61] * 3)
    c, s = math.cos(-math.pi / 4), math.sin(-math.pi / 4)
    T_flange_tool = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    rng = np.random.default_rng(3)
    for q in rng.uniform(sc.lower, sc.upper, size=(50, 7)):
        np.testing.assert_allclose(
            chain_fk_numpy(sc.chain, q)[1], _mdh_fk(q) @ T_flange_tool, rtol=0, atol=1e-12
        )


def test_fk_matches_pytorch_kinematics():
    """Our 7-joint chain (numpy and JAX) against pytorch-kinematics' FK on the Panda URDF, float64, 1e-9."""
    sc = read_chain(PANDA)
    with pk_float64():
        chain = pk.build_serial_chain_from_urdf(PANDA.read_bytes(), "tool0")
    assert list(chain.get_joint_parameter_names()) == list(sc.joint_names)
    q = np.random.default_rng(0).uniform(sc.lower, sc.upper, size=(100, 7))
    T_pk = chain.forward_kinematics(torch.tensor(q, dtype=torch.float64)).get_matrix().numpy()
    assert T_pk.dtype == np.float64
    np.testing.assert_allclose(_fk_batch(sc, q), T_pk, rtol=0, atol=PK_TOL)
    np.testing.assert_allclose(np.asarray(chain_fk(sc.chain, jnp.asarray(q))), T_pk, rtol=0, atol=PK_TOL)
    # the unpatched parser rounds the origins through float32: still the same chain to 1e-6
    T32 = pk.build_serial_chain_from_urdf(PANDA.read_bytes(), "tool0").to(dtype=torch.float64)
    T32m = T32.forward_kinematics(torch.tensor(q, dtype=torch.float64)).get_matrix().numpy()
    np.testing.assert_allclose(_fk_batch(sc, q), T32m, rtol=0, atol=1e-6)


def test_loaders_take_the_panda_and_refuse_other_7_joint_arms(tmp_path):
    """`read_arm` and `load_robot` read the Panda as a 7-joint arm of the Panda family (K = 8·n_r IK
    candidates); a 7-joint arm that is not Panda-like is refused by `load_robot` naming the file, and
    an ``ik_samples`` beyond the int8 branch array likewise."""
    arm = read_arm(PANDA)
    assert len(arm.joint_names) == 7 and arm.flange_link == "tool0" and len(arm.capsule_radii) > 0
    robot = load_robot("builtin:panda", ik_samples=4)
    assert (robot.n_joints, robot.ik_family, robot.ik_candidates) == (7, "panda", 32)
    T = np.asarray(robot.fk(np.array([0.1, -0.3, 0.2, -2.0, 0.1, 1.8, 0.7])))
    q, valid = robot.ik(T)
    assert q.shape == (32, 7) and valid.shape == (32,) and robot.ik_margins(T).shape == (32,)
    assert robot.link_frames(q[0]).shape == (8, 4, 4)
    with pytest.raises(RegraspInputError, match="ik_samples") as e:
        load_robot(PANDA, ik_samples=17)
    # axes 1 and 2 no longer orthogonal: no family takes it, and the numeric fallback is 6R
    bent = tmp_path / "bent_panda.urdf"
    bent.write_text(PANDA.read_text().replace('rpy="-1.5707963267948966 0 0"', 'rpy="-1.2 0 0"', 1))
    with pytest.raises(RegraspInputError, match="7 revolute joints but no IK family") as e:
        load_robot(bent)
    assert bent.name in str(e.value) and "only 6-joint arms" in str(e.value)


# --- detection --------------------------------------------------------------------------------------------


def test_detection(arms, tmp_path):
    """The Panda and the variant are of the family, exactly (no polish); a 6R chain, an arm whose axes 5 and
    6 miss each other and one whose shoulder axes do not meet are not, and the reasons say why in numbers."""
    _sc, P = arms["panda"]
    assert P.polish == 0 and P.model_error == 0.0
    # Panda numbers: |S→W| ranges over [|r_s| − |r_w|, |r_s| + |r_w|], r_s = (0.0825, 0.316), r_w = (−0.0825, 0.384)
    rs, rw = math.hypot(0.0825, 0.316), math.hypot(0.0825, 0.384)
    assert float(P.d_min) == pytest.approx(rw - rs, abs=1e-12)
    assert float(P.d_max) == pytest.approx(rw + rs, abs=1e-12)
    ur = read_arm(robots_dir() / "ur5e.urdf")
    assert panda.build_panda(ur.chain, ur.lower, ur.upper) == (
        None,
        "not a Panda-type arm: the chain has 6 joints, not 7",
    )
    for pairs, why in (
        (
            (('xyz="0 0 0"', 'xyz="0.01 0 0"'),),
            "joint axes 5 and 6 do not meet",
        ),  # joint 6 off the wrist point
        (
            (('xyz="0 -0.316 0"', 'xyz="0.01 -0.316 0"'),),
            "joint axes 1, 2, 3 (no spherical shoulder) do not meet",
        ),
    ):
        text = PANDA.read_text()
        old, new = pairs[0]
        if old == 'xyz="0 0 0"':  # joint 6's origin: the second joint with a zero offset
            i = text.index('<joint name="panda_joint6"')
            text = text[:i] + text[i:].replace(old, new, 1)
        else:
            text = text.replace(old, new)
        (tmp_path / "bad.urdf").write_text(text)
        bad = read_chain(tmp_path / "bad.urdf")
        P_bad, reason = panda.build_panda(bad.chain, bad.lower, bad.upper)
        assert P_bad is None and why in reason, reason


def test_rounded_urdf_is_polished(tmp_path):
    """A URDF whose π/2 rolls are rounded to 1.5708 (3.7e-6 rad off) keeps its family; the closed form of
    the ideal arm, polished on the URDF's chain, meets FK(q) = T on the URDF to 1e-9."""
    text = PANDA.read_text().replace(repr(math.pi / 2), "1.5708")
    (tmp_path / "rounded.urdf").write_text(text)
    sc = read_chain(tmp_path / "rounded.urdf")
    P, why = panda.build_panda(sc.chain, sc.lower, sc.upper)
    assert P is not None and P.polish > 0 and 1e-9 < P.model_error < 1e-4, (why, P and P.model_error)
    q = _random_q(sc, np.random.default_rng(5), 8, q7_on_samples=True)
    T = _fk_batch(sc, q)
    qs, valid, _ = _candidates_fn(N_R)(P, jnp.asarray(T[:, :3, :3]), jnp.asarray(T[:, :3, 3]))
    qs, valid = np.asarray(qs), np.asarray(valid)
    for i in range(len(q)):
        assert valid[i].any()
        assert min(_angle_diff(qs[i][j], q[i]).max() for j in np.nonzero(valid[i])[0]) < SAME_Q_TOL
        for j in np.nonzero(valid[i])[0]:
            assert np.abs(chain_fk_numpy(sc.chain, qs[i, j])[1] - T[i]).max() < ROUNDTRIP_TOL


# --- round trips and completeness --------------------------------------------------------------------------


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), name=st.sampled_from(["panda", "variant"]))
def test_roundtrip_float64(arms, seed, name):
    """FK(IK(T)) = T (1e-9) on every valid candidate; margin > 0 exactly where valid; all finite; and
    completeness: for q whose q7 is a sample, some valid candidate is q (1e-6 rad, mod 2π)."""
    sc, P = arms[name]
    q = _random_q(sc, np.random.default_rng(seed), BATCH, q7_on_samples=True)
    T = _fk_batch(sc, q)
    qs, valid, margin = (
        np.asarray(x) for x in _candidates_fn(N_R)(P, jnp.asarray(T[:, :3, :3]), jnp.asarray(T[:, :3, 3]))
    )
    assert qs.shape == (BATCH, 8 * N_R, 7) and valid.shape == margin.shape == (BATCH, 8 * N_R)
    assert np.all(np.isfinite(qs)) and np.all(np.isfinite(margin))
    np.testing.assert_array_equal(valid, margin > 0)
    for i in range(BATCH):
        idx = np.nonzero(valid[i])[0]
        assert len(idx) > 0
        assert np.all(qs[i, idx] >= sc.lower) and np.all(qs[i, idx] <= sc.upper)
        err = max(np.abs(chain_fk_numpy(sc.chain, qs[i, j])[1] - T[i]).max() for j in idx)
        assert err < ROUNDTRIP_TOL, (i, err)
        assert _angle_diff(qs[i, idx], q[i][None]).max(axis=1).min() < SAME_Q_TOL, (i, q[i])


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), name=st.sampled_from(["panda", "variant"]))
def test_roundtrip_float32(arms, seed, name):
    """The kernel in float32 (params and targets): every valid candidate's FK (float64) is within
    ROUNDTRIP_TOL_F32 of T, and most targets whose q7 is a sample keep a valid candidate."""
    sc, P = arms[name]
    q = _random_q(sc, np.random.default_rng(seed), BATCH, q7_on_samples=True)
    T = _fk_batch(sc, q)
    T32 = jnp.asarray(T, jnp.float32)
    qs, valid, margin = _candidates_fn(N_R)(_cast(P, jnp.float32), T32[:, :3, :3], T32[:, :3, 3])
    assert qs.dtype == jnp.float32 and margin.dtype == jnp.float32
    qs, valid, margin = (np.asarray(x) for x in (qs, valid, margin))
    assert np.all(np.isfinite(qs)) and np.all(np.isfinite(margin))
    np.testing.assert_array_equal(valid, margin > 0)
    found = 0
    for i in range(BATCH):
        idx = np.nonzero(valid[i])[0]
        for j in idx:
            err = np.abs(chain_fk_numpy(sc.chain, qs[i, j].astype(np.float64))[1] - T[i]).max()
            assert err < ROUNDTRIP_TOL_F32, (i, j, err)
        found += len(idx) > 0
    # a target near a singularity or a limit may lose its branch to float32 rounding; rarely
    assert found >= 0.9 * BATCH


def test_unreachable(arms):
    """Targets beyond the reach (the flange farther from the shoulder than |S→W|max + the wrist's lever):
    no valid candidate, every margin < 0, nothing NaN."""
    rng = np.random.default_rng(7)
    for name in ("panda", "variant"):
        _sc, P = arms[name]
        lever = 0.3  # m: more than W → flange on either arm (0.088/0.107 and 0.1/0.12)
        d = rng.normal(size=(BATCH, 3))
        p = np.asarray(P.S) + d / np.linalg.norm(d, axis=1, keepdims=True) * (
            float(P.d_max) + lever
        ) * rng.uniform(1, 2, (BATCH, 1))
        R = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(BATCH)])
        R *= np.sign(np.linalg.det(R))[:, None, None]
        qs, valid, margin = _candidates_fn(N_R)(P, jnp.asarray(R), jnp.asarray(p))
        assert not np.asarray(valid).any()
        assert np.all(np.asarray(margin) < 0) and np.all(np.isfinite(np.asarray(qs)))


# --- singular configurations ------------------------------------------------------------------------------


def _singular_qs(P) -> tuple[np.ndarray, np.ndarray]:
    """Configurations at the family's singular points (some outside the Panda's limits, on purpose), each
    joint's angle taken nearest the centre of its range; and whether a valid candidate must reproduce each
    (inside the limits, not on the reach boundary, whose slack is 0)."""
    lo, hi = np.asarray(P.lower), np.asarray(P.upper)
    q7 = float(panda.q7_samples(P, N_R)[5])
    # q4 of the stretched and the folded elbow: cos(q4 − φ) = ∓1
    rs, rw, u4 = np.asarray(P.r_s), np.asarray(P.r_w), np.asarray(P.axes[3])
    phi = math.atan2(rs @ np.cross(u4, rw), rs @ rw)
    rows = [
        ([0.0] * 6 + [q7], False),  # q = 0: axes 1 and 3 aligned, q4 = 0 (outside the Panda's limits)
        ([0.4, 0.0, -0.3, -1.5, 0.2, 1.8, q7], True),  # shoulder: q2 = 0
        ([0.4, 1e-9, -0.3, -1.5, 0.2, 1.8, q7], True),  # next to it
        ([0.4, 1e-5, -0.3, -1.5, 0.2, 1.8, q7], True),
        ([0.4, 0.7, -0.3, phi + math.pi, 0.2, 1.8, q7], False),  # elbow stretched: reach slack 0
        ([0.4, 0.7, -0.3, phi + math.pi - 1e-6, 0.2, 1.8, q7], True),  # next to it
        ([0.4, 0.7, -0.3, phi, 0.2, 1.8, q7], False),  # elbow folded (outside the Panda's limits)
        ([0.4, 0.7, -0.3, -1.5, 0.2, 0.0, q7], True),  # q6 = 0: axis 7 parallel to axis 5
        ([0.4, 0.7, -0.3, -1.5, 0.2, math.pi, q7], True),
        ([0.0, 0.0, 0.0, -1.5, 0.0, 0.0, q7], True),  # several at once
        ([0.0, 0.0, 0.0, -1.5, 0.0, 1.5, q7], True),
        ([*list(0.5 * (lo + hi)[:6]), q7], True),
    ]
    q = np.asarray([r[0] for r in rows])
    c = 0.5 * (lo + hi)
    q = c + (q - c) - 2 * np.pi * np.round((q - c) / (2 * np.pi))
    must = np.array([r[1] for r in rows]) & np.all((q > lo) & (q < hi), axis=1)
    return q, must


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_no_nan_at_singularities(arms, dtype):
    """At singular configurations (and the degenerate target W = S) nothing is NaN, with jax_debug_nans on;
    where the configuration is inside the limits, a valid candidate reproduces its pose (float64)."""
    sc, P = arms["panda"]
    q, must = _singular_qs(P)
    T = _fk_batch(sc, q)
    # a target whose wrist point is the shoulder itself (|S→W| = 0 < d_min)
    T_deg = T[0].copy()
    T_deg[:3, 3] += np.asarray(P.S) - (
        T_deg[:3, :3] @ np.asarray(P.R_M).T @ (np.asarray(P.W) - np.asarray(P.p_M)) + T_deg[:3, 3]
    )
    T = np.concatenate([T, T_deg[None]])
    Tj = jnp.asarray(T, dtype)
    with jax.debug_nans(True):
        qs, valid, margin = _candidates_fn(N_R)(_cast(P, dtype), Tj[:, :3, :3], Tj[:, :3, 3])
        qs, valid, margin = (np.asarray(x) for x in (qs, valid, margin))
    assert not np.isnan(qs).any() and not np.isnan(margin).any()
    np.testing.assert_array_equal(valid, margin > 0)
    if dtype == jnp.float64:
        assert must.sum() >= 8
        for i in np.nonzero(must)[0]:
            assert valid[i].any(), i
            for j in np.nonzero(valid[i])[0]:
                assert np.abs(chain_fk_numpy(sc.chain, qs[i, j])[1] - T[i]).max() < ROUNDTRIP_TOL


def test_single_kernel_shapes(arms):
    """`panda_kernel`: one pose and one q7 → (8, 7), (8,), (8,); jit-able with q7 traced."""
    sc, P = arms["panda"]
    q = np.array([0.1, -0.5, 0.3, -2.0, 0.4, 1.6, 0.7])
    T = chain_fk_numpy(sc.chain, q)[1]
    qs, valid, margin = jax.jit(panda.panda_kernel)(P, T[:3, :3], T[:3, 3], 0.7)
    assert qs.shape == (8, 7) and valid.shape == margin.shape == (8,)
    assert np.asarray(valid).sum() >= 1
    assert _angle_diff(np.asarray(qs)[np.asarray(valid)], q[None]).max(axis=1).min() < SAME_Q_TOL


def test_file_is_listed_in_readme():
    readme = (robots_dir() / "README.md").read_text()
    assert "## `panda.urdf`" in readme


@functools.cache
def _newton_fn(chain, steps: int = 40):
    """Damped Gauss-Newton on joints 1-6 (q7 fixed) from many seeds, vmapped: a numeric IK to compare with."""

    def one(x, q7, R_t, p_t):
        err = lambda y: pose_error(chain, jnp.concatenate([y, q7[None]]), R_t, p_t)  # noqa: E731

        def step(_, y):
            e, J = err(y), jax.jacfwd(err)(y)
            return y - jnp.linalg.solve(J.T @ J + 1e-9 * jnp.eye(6), J.T @ e)

        x = jax.lax.fori_loop(0, steps, step, x)  # a loop, not unrolled: one step to compile
        return x, jnp.max(jnp.abs(err(x)))

    return jax.jit(jax.vmap(one, in_axes=(0, None, None, None)))


@pytest.mark.parametrize("name", ["panda", "variant"])
def test_every_solution_is_a_branch(arms, name):
    """All mathematically distinct solutions: with the limits opened to a full turn, every solution a
    numeric IK finds from 128 random seeds (joints 1-6, q7 fixed) is one of the 8 valid branches."""
    sc = arms[name][0]
    lo, hi = np.full(7, -np.pi), np.full(7, np.pi)
    P_open, _ = panda.build_panda(sc.chain, lo, hi)
    assert P_open is not None
    rng = np.random.default_rng(11)
    kernel = jax.jit(panda.panda_kernel)
    newton = _newton_fn(sc.chain)
    n_found = 0
    for q in _random_q(sc, rng, 4):
        T = chain_fk_numpy(sc.chain, q)[1]
        qs, valid, _ = (np.asarray(x) for x in kernel(P_open, T[:3, :3], T[:3, 3], q[6]))
        seeds = jnp.asarray(rng.uniform(-np.pi, np.pi, size=(128, 6)))
        x, res = (
            np.asarray(v)
            for v in newton(seeds, jnp.asarray(q[6]), jnp.asarray(T[:3, :3]), jnp.asarray(T[:3, 3]))
        )
        sols = x[res < 1e-12]
        assert len(sols) > 0
        for s in sols:
            d = _angle_diff(qs[valid][:, :6], s[None]).max(axis=1)
            assert d.min() < 1e-6, (q, s, qs[valid])
        # and each valid branch is a distinct solution
        vq = qs[valid]
        for i in range(len(vq)):
            for j in range(i):
                assert _angle_diff(vq[i], vq[j]).max() > 1e-6
        n_found += len({tuple(np.round(np.mod(s, 2 * np.pi), 4)) for s in sols})
    assert n_found >= 4 * 2  # the numeric IK finds more than one solution per pose
