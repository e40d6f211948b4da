"""IK of the SRS family (`kinematics.srs`) on the KUKA LBR iiwa 14 R820 and an SRS arm of other numbers:
the URDF against KUKA's DH table and pytorch-kinematics, FK(IK(T)) = T on every valid candidate at the
arm-angle samples (float64 and float32), completeness at q's own arm angle (computed from the DH table,
not by the module), unreachable targets, no NaN at singular configurations, agreement with the numeric
fallback, detection of the family, and the loaders: the iiwa loads as a 7-joint `Robot` of the SRS
family, the Panda keeps its own."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import pytorch_kinematics as pk
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from kuka import (
    D_EW,
    D_SE,
    IIWA_RANGE_DEG,
    IIWA_SPEED_DEG,
    arm_angle,
    dh_frames,
    iiwa_stack_flange,
    shoulder_elbow_wrist,
)
from pk64 import pk_float64

from regrasp_jax.kinematics import numeric, srs
from regrasp_jax.kinematics.chain import Chain, chain_fk, chain_fk_numpy
from regrasp_jax.kinematics.ik import build_ik_params
from regrasp_jax.kinematics.robot import load_robot
from regrasp_jax.kinematics.urdf import read_arm, read_chain
from regrasp_jax.resources import robots_dir
from regrasp_jax.tolerances import IK_POS_TOL_F32, IK_ROT_TOL_F32

IIWA = robots_dir() / "iiwa14.urdf"
# An SRS arm of other numbers: every length changed, and an elbow offset, 0.015 m ⟂ axis 4 and 0.02 m
# along it (the iiwa has neither: S, E, W are then never collinear and |W − S| depends on q4 through an
# out-of-plane part), in joint 4's origin
VARIANT = (
    ("iiwa_joint_1", 'xyz="0 0 0.36"', 'xyz="0 0 0.34"'),
    ("iiwa_joint_3", 'xyz="0 -0.42 0"', 'xyz="0 -0.4 0"'),
    ("iiwa_joint_4", 'xyz="0 0 0"', 'xyz="0.015 0.02 0"'),
    ("iiwa_joint_5", 'xyz="0 0.4 0"', 'xyz="0 0.39 0"'),
    ("iiwa_joint_ee", 'xyz="0 0 0.126"', 'xyz="0 0 0.15"'),
)
# FK(IK(T)) = T, float64 (m and rotation entries): the closed form is exact for the ideal arm, which these
# URDFs are to round-off (the builder measures ≤ 1e-15); 1e-9 leaves room for the ~1e-12 the 8 x 16
# branches reach near singular targets
ROUNDTRIP_TOL = 1e-9
# float32: the kernel accepts a branch whose float32 FK is within IK_POS_TOL_F32 / IK_ROT_TOL_F32; its
# float64 FK differs from that by float32 rounding of ~30 products (~1e-5), hence twice the tolerance
ROUNDTRIP_TOL_F32 = 2 * max(IK_POS_TOL_F32, IK_ROT_TOL_F32)
# "IK returned q itself": angle difference modulo 2π (rad)
SAME_Q_TOL = 1e-6
# q back from a polished closed form (rad): the ideal arm's arm angle and the rounded chain's differ by
# its model error (≤ 1e-5 m) over the levers (≥ 0.1 m), and the polish's least-norm steps do not move q
# along the arm's self-motion, so q returns to ~1e-5 rad (measured 2.4e-6)
POLISHED_SAME_Q_TOL = 1e-4
AWAY = 0.3  # rad: q2, q4, q6 this far from 0 in the polished test
# pytorch-kinematics against our chain, float64 (`pk_float64`): both compose the same 9 transforms in
# float64 (round-off ~1e-16 m), so anything above 1e-9 m is a different chain, not rounding
PK_TOL = 1e-9
# URDF against KUKA's DH table, both float64 compositions of exact numbers
DH_TOL = 1e-12
# a numeric solution is "the same" as an analytic branch to this (rad): the numeric FK matches to
# IK_POS_TOL (1e-6 m), its joints are off by that over the Jacobian's smallest singular value
AGREE_TOL = 1e-4
N_R = 16
BATCH = 48


def _edited(pairs, name: str) -> str:
    """The iiwa file with each (joint, old, new): ``old`` replaced by ``new`` in that joint's element."""
    text = IIWA.read_text()
    for joint, old, new in pairs:
        i = text.index(f'<joint name="{joint}"')
        j = text.index("</joint>", i)
        assert text[i:j].count(old) == 1, (joint, old)
        text = text[:i] + text[i:j].replace(old, new) + text[j:]
    return text.replace('name="iiwa14"', f'name="{name}"')


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    """{name: (SerialChain, SRSParams float64)} for the iiwa and the variant."""
    folder = tmp_path_factory.mktemp("srs")
    (folder / "variant.urdf").write_text(_edited(VARIANT, "iiwa_variant"))
    out = {}
    for name, path in (("iiwa", IIWA), ("variant", folder / "variant.urdf")):
        sc = read_chain(path)
        P, why = srs.build_srs(sc.chain, sc.lower, sc.upper)
        assert P is not None, why
        out[name] = (sc, P)
    return out


@functools.cache
def _candidates_fn(n_r: int):
    """jit(vmap(candidates)) over poses, compiled once per dtype and arm (the params are traced)."""
    return jax.jit(jax.vmap(lambda P, R, p: srs.srs_candidates(P, R, p, n_r), in_axes=(None, 0, 0)))


# one pose and one arm angle each, vmapped over both
_kernel_fn = jax.jit(jax.vmap(srs.srs_kernel, in_axes=(None, 0, 0, 0)))


def _cast(P, dtype):
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), P)


def _fk_batch(sc, q: np.ndarray) -> np.ndarray:
    """T_root_flange (..., 4, 4) of q (..., 7) rad: `chain_fk_numpy`'s products, vectorised over q."""
    q = np.asarray(q, dtype=np.float64)
    T = np.broadcast_to(np.eye(4), (*q.shape[:-1], 4, 4))
    for k, axis in enumerate(sc.chain.axes):
        u = np.asarray(axis)
        K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
        c, s = np.cos(q[..., k])[..., None, None], np.sin(q[..., k])[..., None, None]
        R = np.zeros((*q.shape[:-1], 4, 4))
        R[..., :3, :3] = np.eye(3) + s * K + (1 - c) * (K @ K)
        R[..., 3, 3] = 1.0
        T = T @ np.asarray(sc.chain.T_prev_joint[k]) @ R
    return T @ np.asarray(sc.chain.T_last_flange)


def _fk_errors(sc, qs: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Largest |FK(q) − T| entry (m and rotation entries) of candidates qs (n, K, 7) against T (n, 4, 4)."""
    return np.abs(_fk_batch(sc, qs) - T[:, None]).max(axis=(-1, -2))


def _angle_diff(a, b):
    return np.abs((a - b + np.pi) % (2 * np.pi) - np.pi)


def _psi(name: str, sc, q: np.ndarray) -> float:
    """q's arm angle (rad): for the iiwa from KUKA's DH table (S, E, W its frames 1, 3, 5), for the
    variant from the URDF's joint frames (S and W where joints 1 and 5 sit, E the foot of S on axis 4)."""
    if name == "iiwa":
        return arm_angle(*shoulder_elbow_wrist(q), np.array([0.0, 0.0, 1.0]))
    frames, _ = chain_fk_numpy(sc.chain, q)
    S, W, P4 = frames[0][:3, 3], frames[4][:3, 3], frames[3][:3, 3]
    u4 = frames[3][:3, :3] @ np.asarray(sc.chain.axes[3])
    E = P4 + ((S - P4) @ u4) * u4
    return arm_angle(S, E, W, frames[0][:3, :3] @ np.asarray(sc.chain.axes[0]))


def _at_own_arm_angle(name, sc, P, q: np.ndarray):
    """The kernel at each q's own arm angle: the targets (n, 4, 4) and q, valid, margin (n, 8, ...)."""
    T = _fk_batch(sc, q)
    psi = np.array([_psi(name, sc, qi) for qi in q])
    out = _kernel_fn(P, jnp.asarray(T[:, :3, :3]), jnp.asarray(T[:, :3, 3]), jnp.asarray(psi))
    return T, *(np.asarray(x) for x in out)


# --- the URDF ---------------------------------------------------------------------------------------------


def test_urdf_is_kukas_table():
    """tool0 of the URDF is where KUKA's standard DH table puts the flange, and where iiwa_stack's
    iiwa14.xacro puts its iiwa_link_ee, at random q; limits and speeds are the published degrees in rad."""
    sc = read_chain(IIWA)
    assert sc.joint_names == tuple(f"iiwa_joint_{i}" for i in range(1, 8))
    assert sc.flange_link == "tool0" and sc.root_link == "iiwa_link_0"
    limits = np.radians(IIWA_RANGE_DEG)
    np.testing.assert_array_equal(sc.lower, -limits)
    np.testing.assert_array_equal(sc.upper, limits)
    np.testing.assert_array_equal(sc.velocity, np.radians(IIWA_SPEED_DEG))
    rng = np.random.default_rng(3)
    for q in rng.uniform(sc.lower, sc.upper, size=(50, 7)):
        np.testing.assert_allclose(chain_fk_numpy(sc.chain, q)[1], dh_frames(q)[1], rtol=0, atol=DH_TOL)
        # the ROS description's flange: the same joint directions and zero, other link frames
        np.testing.assert_allclose(dh_frames(q)[1], iiwa_stack_flange(q), rtol=0, atol=DH_TOL)
    # the zero pose: straight up, the flange 1.306 m above the base
    np.testing.assert_allclose(chain_fk_numpy(sc.chain, np.zeros(7))[1][:3, 3], [0, 0, 1.306], atol=DH_TOL)


def test_fk_matches_pytorch_kinematics():
    """Our 7-joint chain (numpy and JAX) against pytorch-kinematics' FK on the iiwa URDF, float64, 1e-9."""
    sc = read_chain(IIWA)
    with pk_float64():
        chain = pk.build_serial_chain_from_urdf(IIWA.read_bytes(), "tool0")
    assert list(chain.get_joint_parameter_names()) == list(sc.joint_names)
    q = np.random.default_rng(0).uniform(sc.lower, sc.upper, size=(100, 7))
    T_pk = chain.forward_kinematics(torch.tensor(q, dtype=torch.float64)).get_matrix().numpy()
    assert T_pk.dtype == np.float64
    np.testing.assert_allclose(_fk_batch(sc, q), T_pk, rtol=0, atol=PK_TOL)
    np.testing.assert_allclose(np.asarray(chain_fk(sc.chain, jnp.asarray(q))), T_pk, rtol=0, atol=PK_TOL)


def test_loaders_take_the_iiwa_as_srs_and_keep_the_panda():
    """`read_arm` and `load_robot` read the iiwa as a 7-joint arm of the SRS family (K = 8·n_r IK
    candidates, one at its own pose); the Panda, whose axes 5-7 do not meet, stays of the Panda family."""
    arm = read_arm(IIWA)
    assert len(arm.joint_names) == 7 and arm.flange_link == "tool0" and len(arm.capsule_radii) > 0
    robot = load_robot("builtin:iiwa14", ik_samples=4)
    assert (robot.n_joints, robot.ik_family, robot.ik_candidates) == (7, "srs", 32)
    q0 = np.array([0.1, -0.3, 0.2, -1.2, 0.1, 0.8, 0.7])
    T = np.asarray(robot.fk(q0))
    q, valid = robot.ik(T)
    assert q.shape == (32, 7) and valid.shape == (32,) and robot.ik_margins(T).shape == (32,)
    assert np.asarray(valid).any() and robot.link_frames(q[0]).shape == (8, 4, 4)
    panda = load_robot("builtin:panda", ik_samples=4)
    assert (panda.ik_family, panda.ik_candidates) == ("panda", 32)
    assert "no spherical wrist" in panda.opw_reason


# --- detection --------------------------------------------------------------------------------------------


def test_detection(arms, tmp_path):
    """The iiwa and the variant are of the family, exactly (no polish); a 6R chain, an iiwa whose axis 7
    misses the wrist point (which the Panda family then takes) and one whose shoulder axes do not meet are
    not, and the reasons say why in numbers."""
    for name in ("iiwa", "variant"):
        assert arms[name][1].polish == 0 and arms[name][1].model_error == 0.0
    P = arms["iiwa"][1]
    # S, E, W collinear at q = 0: |S→W| ranges over [d_se − d_ew, d_se + d_ew]
    assert float(P.d_min) == pytest.approx(D_SE - D_EW, abs=1e-12)
    assert float(P.d_max) == pytest.approx(D_SE + D_EW, abs=1e-12)
    np.testing.assert_allclose(np.asarray(P.S), [0, 0, 0.36], atol=1e-15)
    np.testing.assert_allclose(np.asarray(P.W), [0, 0, 1.18], atol=1e-15)
    ur = read_arm(robots_dir() / "ur5e.urdf")
    assert srs.build_srs(ur.chain, ur.lower, ur.upper) == (
        None,
        "not an SRS arm: the chain has 6 joints, not 7",
    )
    for joint, why, family in (
        ("iiwa_joint_7", "joint axes 5, 6, 7 (no spherical wrist) do not meet", "panda"),
        ("iiwa_joint_2", "joint axes 1, 2, 3 (no spherical shoulder) do not meet", None),
    ):
        (tmp_path / "bad.urdf").write_text(_edited([(joint, 'xyz="0 0 0"', 'xyz="0.01 0 0"')], "bad"))
        bad = read_chain(tmp_path / "bad.urdf")
        P_bad, reason = srs.build_srs(bad.chain, bad.lower, bad.upper)
        assert P_bad is None and why in reason and "off by 0.00" in reason, reason  # a least-squares miss
        params, _ = build_ik_params(bad.chain, bad.lower, bad.upper)
        assert (None if params is None else params.family) == family


def test_rounded_urdf_is_polished(tmp_path):
    """A URDF whose π/2 rolls are rounded to 1.5708 (3.7e-6 rad off) keeps its family; the closed form of
    the ideal arm, polished on the URDF's chain, meets FK(q) = T on the URDF to 1e-9 and gives q back at
    its arm angle (to POLISHED_SAME_Q_TOL)."""
    (tmp_path / "rounded.urdf").write_text(IIWA.read_text().replace(repr(math.pi / 2), "1.5708"))
    sc = read_chain(tmp_path / "rounded.urdf")
    P, why = srs.build_srs(sc.chain, sc.lower, sc.upper)
    assert P is not None and P.polish > 0 and 1e-9 < P.model_error < 1e-4, (why, P and P.model_error)
    rng = np.random.default_rng(5)
    q = rng.uniform(sc.lower, sc.upper, size=(8, 7))
    # away from the singularities (q2, q4, q6 = 0), where the arm angle and the aligned joints move by the
    # model error over the distance to them
    q[:, 1::2] = rng.choice([-1.0, 1.0], size=(8, 3)) * rng.uniform(AWAY, sc.upper[1::2], size=(8, 3))
    # the arm angle of the rounded chain's own frames: the DH table is the unrounded arm's
    T, qs, valid, _ = _at_own_arm_angle("variant", sc, P, q)
    for i in range(len(q)):
        idx = np.nonzero(valid[i])[0]
        assert len(idx) > 0
        assert _angle_diff(qs[i, idx], q[i][None]).max(axis=1).min() < POLISHED_SAME_Q_TOL
        for j in idx:
            assert np.abs(chain_fk_numpy(sc.chain, qs[i, j])[1] - T[i]).max() < ROUNDTRIP_TOL


# --- round trips and completeness --------------------------------------------------------------------------


def test_psi_samples(arms):
    """n_r arm angles 2π i / n_r in [−π, π), sample 0 at ψ = 0."""
    P = arms["iiwa"][1]
    for n_r in (1, 3, 16):
        psi = np.asarray(srs.psi_samples(P, n_r))
        assert psi.shape == (n_r,) and psi[0] == 0.0 and np.all((psi >= -np.pi) & (psi < np.pi))
        np.testing.assert_allclose(
            np.sort(np.mod(psi, 2 * np.pi)), 2 * np.pi * np.arange(n_r) / n_r, atol=1e-15
        )


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), name=st.sampled_from(["iiwa", "variant"]))
def test_roundtrip_float64(arms, seed, name):
    """At the 16 arm-angle samples: FK(IK(T)) = T (1e-9) on every valid candidate, inside the limits;
    margin > 0 exactly where valid; all finite; nearly every target keeps a valid candidate."""
    sc, P = arms[name]
    q = np.random.default_rng(seed).uniform(sc.lower, sc.upper, size=(BATCH, 7))
    T = _fk_batch(sc, q)
    qs, valid, margin = (
        np.asarray(x) for x in _candidates_fn(N_R)(P, jnp.asarray(T[:, :3, :3]), jnp.asarray(T[:, :3, 3]))
    )
    assert qs.shape == (BATCH, 8 * N_R, 7) and valid.shape == margin.shape == (BATCH, 8 * N_R)
    assert np.all(np.isfinite(qs)) and np.all(np.isfinite(margin))
    np.testing.assert_array_equal(valid, margin > 0)
    assert np.all(qs[valid] >= sc.lower) and np.all(qs[valid] <= sc.upper)
    err = _fk_errors(sc, qs, T)
    assert err[valid].max(initial=0.0) < ROUNDTRIP_TOL, err[valid].max()
    found = valid.any(axis=1).sum()
    # q's own arm angle is rarely a sample: a target near the limits may have its valid ψ between two
    assert found >= 0.9 * BATCH


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), name=st.sampled_from(["iiwa", "variant"]))
def test_completeness_at_own_arm_angle(arms, seed, name):
    """For random q inside the limits, the kernel at q's own arm angle (from the DH table for the iiwa)
    returns q itself (1e-6 rad, mod 2π) as a valid branch, and every valid branch reaches T (1e-9)."""
    sc, P = arms[name]
    q = np.random.default_rng(seed).uniform(sc.lower, sc.upper, size=(BATCH, 7))
    T, qs, valid, margin = _at_own_arm_angle(name, sc, P, q)
    np.testing.assert_array_equal(valid, margin > 0)
    same = _angle_diff(qs, q[:, None]).max(axis=-1) < SAME_Q_TOL  # (n, 8)
    assert (same & valid).any(axis=1).all(), q[~(same & valid).any(axis=1)]
    assert _fk_errors(sc, qs, T)[valid].max() < ROUNDTRIP_TOL


def test_the_arm_angles_of_the_branches_are_the_sample(arms):
    """Every valid branch at a sample ψ has arm angle ψ (DH table), whichever its elbow, shoulder and
    wrist signs: ψ names a posture of the triangle S, E, W, not of a branch."""
    sc, P = arms["iiwa"]
    # BATCH targets: the shape `test_roundtrip_float64` compiles for
    q = np.random.default_rng(8).uniform(sc.lower, sc.upper, size=(BATCH, 7))
    T = _fk_batch(sc, q)
    qs, valid, _ = (
        np.asarray(x) for x in _candidates_fn(N_R)(P, jnp.asarray(T[:, :3, :3]), jnp.asarray(T[:, :3, 3]))
    )
    psi = np.repeat(np.asarray(srs.psi_samples(P, N_R)), 8)
    checked = 0
    for i, k in zip(*np.nonzero(valid), strict=True):
        assert _angle_diff(_psi("iiwa", sc, qs[i, k]), psi[k]) < 1e-9, (i, k)
        checked += 1
    assert checked >= 8 * BATCH


@settings(max_examples=3, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_roundtrip_float32(arms, seed):
    """The kernel in float32 (params and targets) at q's own arm angle, on the iiwa (the variant runs the
    same code on other numbers, and would add a compile): every valid candidate's FK (float64) is within
    ROUNDTRIP_TOL_F32 of T, and most targets keep a valid candidate."""
    name = "iiwa"
    sc, P = arms[name]
    q = np.random.default_rng(seed).uniform(sc.lower, sc.upper, size=(BATCH, 7))
    T = _fk_batch(sc, q)
    psi = np.array([_psi(name, sc, qi) for qi in q])
    T32 = jnp.asarray(T, jnp.float32)
    qs, valid, margin = _kernel_fn(
        _cast(P, jnp.float32), T32[:, :3, :3], T32[:, :3, 3], jnp.asarray(psi, jnp.float32)
    )
    assert qs.dtype == jnp.float32 and margin.dtype == jnp.float32
    qs, valid, margin = (np.asarray(x) for x in (qs, valid, margin))
    assert np.all(np.isfinite(qs)) and np.all(np.isfinite(margin))
    np.testing.assert_array_equal(valid, margin > 0)
    err = _fk_errors(sc, qs.astype(np.float64), T)
    assert err[valid].max(initial=0.0) < ROUNDTRIP_TOL_F32, err[valid].max()
    found = valid.any(axis=1).sum()
    # a target near a singularity or a limit may lose its branch to float32 rounding; rarely
    assert found >= 0.9 * BATCH


def test_unreachable(arms):
    """Targets beyond the reach (the flange farther from the shoulder than |S→W|max + the wrist's lever):
    no valid candidate, every margin < 0, nothing NaN."""
    rng = np.random.default_rng(7)
    for name in ("iiwa", "variant"):
        _sc, P = arms[name]
        lever = 0.3  # m: more than W → flange on either arm (0.126 and 0.15)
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


def _wrist_over_shoulder_q4(q2: float) -> float:
    """q4 (rad) that puts W on axis 1 with q3 = 0 (by the DH table): the arm angle's reference undefined."""
    best = None
    for sign in (1.0, -1.0):
        q4 = sign * (q2 + math.asin(D_SE * math.sin(q2) / D_EW))
        _S, _E, W = shoulder_elbow_wrist(np.array([0.3, q2, 0.0, q4, 0.2, 0.7, 0.1]))
        if best is None or math.hypot(W[0], W[1]) < best[0]:
            best = (math.hypot(W[0], W[1]), q4)
    assert best is not None and best[0] < 1e-12
    return best[1]


def _singular_qs() -> tuple[np.ndarray, np.ndarray]:
    """Configurations of the iiwa at the family's singular points, and whether a valid candidate must
    reproduce each pose (inside the limits, not on the reach boundary, whose slack is 0)."""
    q4_over = _wrist_over_shoulder_q4(0.6)
    rows = [
        ([0.0] * 7, False),  # q = 0: straight up, axes 1, 3 and 5, 7 aligned, the elbow stretched
        ([0.4, 0.0, -0.3, -1.5, 0.2, 1.0, 0.3], True),  # shoulder: q2 = 0
        ([0.4, 1e-9, -0.3, -1.5, 0.2, 1.0, 0.3], True),  # next to it
        ([0.4, 1e-5, -0.3, -1.5, 0.2, 1.0, 0.3], True),
        ([0.4, 0.7, -0.3, -1.5, 0.2, 0.0, 0.3], True),  # wrist: q6 = 0
        ([0.4, 0.7, -0.3, -1.5, 0.2, 1e-9, 0.3], True),
        ([0.4, 0.7, -0.3, 0.0, 0.2, 1.0, 0.3], False),  # elbow stretched: reach slack 0
        ([0.4, 0.7, -0.3, 1e-6, 0.2, 1.0, 0.3], True),  # next to it
        ([0.4, 0.0, -0.3, -1.5, 0.2, 0.0, 0.3], True),  # shoulder and wrist at once
        ([0.3, 0.6, 0.0, q4_over, 0.2, 0.7, 0.1], True),  # W on axis 1: the arm angle's reference undefined
        ([0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0], True),  # W on axis 1 and the shoulder aligned
    ]
    return np.asarray([r[0] for r in rows]), np.array([r[1] for r in rows])


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_no_nan_at_singularities(arms, dtype):
    """At singular configurations (and the degenerate target W = S) nothing is NaN, with jax_debug_nans on;
    where the configuration is inside the limits, a valid candidate reproduces its pose (float64)."""
    sc, P = arms["iiwa"]
    q, must = _singular_qs()
    T = _fk_batch(sc, q)
    # a target whose wrist point is the shoulder itself (|S→W| = 0 < d_min): the flange 0.126 m from S
    # along its own z
    T_deg = T[1].copy()
    T_deg[:3, 3] = np.asarray(P.S) + 0.126 * T_deg[:3, 2]
    T = np.concatenate([T, T_deg[None]])
    Tj = jnp.asarray(T, dtype)
    with jax.debug_nans(True):
        qs, valid, margin = _candidates_fn(N_R)(_cast(P, dtype), Tj[:, :3, :3], Tj[:, :3, 3])
        qs, valid, margin = (np.asarray(x) for x in (qs, valid, margin))
    assert not np.isnan(qs).any() and not np.isnan(margin).any()
    np.testing.assert_array_equal(valid, margin > 0)
    assert not valid[-1].any()
    if dtype == jnp.float64:
        assert must.sum() >= 8
        for i in np.nonzero(must)[0]:
            assert valid[i].any(), i
            for j in np.nonzero(valid[i])[0]:
                assert np.abs(chain_fk_numpy(sc.chain, qs[i, j])[1] - T[i]).max() < ROUNDTRIP_TOL


def test_single_kernel_shapes(arms):
    """`srs_kernel`: one pose and one ψ → (8, 7), (8,), (8,); jit-able with ψ traced."""
    sc, P = arms["iiwa"]
    q = np.array([0.1, -0.5, 0.3, -1.2, 0.4, 1.1, 0.7])
    T = chain_fk_numpy(sc.chain, q)[1]
    qs, valid, margin = jax.jit(srs.srs_kernel)(P, T[:3, :3], T[:3, 3], _psi("iiwa", sc, q))
    assert qs.shape == (8, 7) and valid.shape == margin.shape == (8,)
    assert _angle_diff(np.asarray(qs)[np.asarray(valid)], q[None]).max(axis=1).min() < SAME_Q_TOL


def test_file_is_listed_in_readme():
    readme = (robots_dir() / "README.md").read_text()
    assert "## `iiwa14.urdf`" in readme


# --- the numeric fallback ---------------------------------------------------------------------------------


def _frozen_last_joint(sc) -> tuple[Chain, np.ndarray]:
    """The 6R chain of joints 1-6 with joint 7 at 0, and B = joint 7's frame → flange (4, 4): at any q7,
    FK7(q1..6, q7) = FK6(q1..6) B⁻¹ Rot7(q7) B, so a q7 enters the 6R problem through its target only."""
    c = sc.chain
    A, B = np.asarray(c.T_prev_joint[6]), np.asarray(c.T_last_flange)
    return Chain.from_arrays(
        [np.asarray(t) for t in c.T_prev_joint[:6]], [np.asarray(a) for a in c.axes[:6]], A @ B
    ), B


def test_numeric_fallback_agrees(arms):
    """Where both exist: with q7 fixed at an analytic branch's, the iiwa's joints 1-6 are a 6R arm the
    numeric fallback takes. Every valid numeric solution is a solution of the 7R arm that the closed
    form returns at its arm angle, and the numeric finds most of the closed form's valid branches."""
    sc, P = arms["iiwa"]
    chain6, B = _frozen_last_joint(sc)
    P6, _ = numeric.build_numeric(chain6, sc.lower[:6], sc.upper[:6])
    # BATCH poses, as other tests compile for; the first 3, at every 4th arm-angle sample, are compared
    q = np.random.default_rng(12).uniform(sc.lower, sc.upper, size=(BATCH, 7))
    T = _fk_batch(sc, q)
    qa, va, _ = (
        np.asarray(x) for x in _candidates_fn(N_R)(P, jnp.asarray(T[:, :3, :3]), jnp.asarray(T[:, :3, 3]))
    )
    va = va[:3] & (np.arange(8 * N_R) // 8 % 4 == 0)[None, :]
    pose, branch = np.nonzero(va)
    targets = []
    u7 = np.asarray(sc.chain.axes[6])
    for i, k in zip(pose, branch, strict=True):
        R7 = np.eye(4)
        t = qa[i, k, 6]
        K = np.array([[0, -u7[2], u7[1]], [u7[2], 0, -u7[0]], [-u7[1], u7[0], 0]])
        R7[:3, :3] = np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K
        targets.append(T[i] @ np.linalg.inv(B) @ R7.T @ B)
    targets = np.asarray(targets)
    qn, vn, _ = (
        np.asarray(x)
        for x in jax.jit(jax.vmap(numeric.numeric_kernel, in_axes=(None, 0, 0)))(
            P6, jnp.asarray(targets[:, :3, :3]), jnp.asarray(targets[:, :3, 3])
        )
    )
    # the closed form's branch among the numeric's solutions of its own 6R problem
    d = _angle_diff(qn, qa[pose, branch][:, None, :6]).max(-1)  # (targets, numeric slot)
    found = (vn & (d < AGREE_TOL)).any(-1)
    fraction = found.mean()
    # each numeric solution, with its q7, at its own arm angle: one of the closed form's branches
    sols = [
        (i, np.concatenate([qn[b, s], [qa[i, k, 6]]]))
        for b, (i, k) in enumerate(zip(pose, branch, strict=True))
        for s in np.nonzero(vn[b])[0]
    ]
    q_sol = np.asarray([s for _, s in sols])
    T_sol = T[[i for i, _ in sols]]
    psi = np.array([_psi("iiwa", sc, s) for s in q_sol])
    # in chunks of BATCH (the last one padded by its first row): the kernel compiled for BATCH targets
    pad = -len(q_sol) % BATCH
    rows = np.concatenate([np.arange(len(q_sol)), np.zeros(pad, dtype=int)])
    qk, vk = [], []
    for c in range(0, len(rows), BATCH):
        r = rows[c : c + BATCH]
        out = _kernel_fn(P, jnp.asarray(T_sol[r, :3, :3]), jnp.asarray(T_sol[r, :3, 3]), jnp.asarray(psi[r]))
        qk.append(np.asarray(out[0]))
        vk.append(np.asarray(out[1]))
    qk, vk = np.concatenate(qk)[: len(q_sol)], np.concatenate(vk)[: len(q_sol)]
    for s in range(len(q_sol)):
        assert np.abs(chain_fk_numpy(sc.chain, q_sol[s])[1] - T_sol[s]).max() < 1e-6
        assert vk[s].any() and (_angle_diff(qk[s][vk[s]], q_sol[s][None]).max(-1) < AGREE_TOL).any(), s
    print(
        f"iiwa: the numeric fallback (q7 fixed) finds {fraction:.3f} of {len(found)} valid analytic branches; "
        f"all its {len(q_sol)} solutions are analytic branches at their arm angles"
    )
    assert len(found) >= 3 * 8 and len(q_sol) >= len(found)
    assert fraction >= 0.9
