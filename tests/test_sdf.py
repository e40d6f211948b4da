"""Signed distances against independent references: trimesh meshes, dense sampling, an LP, analytic cases."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation
from shapely.geometry import Polygon

from regrasp_jax.geometry.sdf import (
    GOLDEN,
    box_aabb_separation,
    box_box_separation,
    points_in_boxes_min_sdf,
    sdf_box,
    sdf_box_posed,
    sdf_capsule,
    sdf_halfspace,
    segment_box_distance,
)

#: Exact kernels vs exact references: float64 rounding only.
EXACT_TOL = 1e-12
#: Central differences with step 1e-6: truncation ~h²·f''' plus rounding ~1e-16/h.
FD_STEP = 1e-6
FD_TOL = 1e-6
#: A verdict is only checked when the LP's depth is clear of 0 by this (m): touching boxes are a tie.
VERDICT_MARGIN = 1e-6

SETTINGS = settings(max_examples=50, deadline=None)

# Jitted once per module: eager dispatch of small kernels would dominate the run time.
box_posed_many = jax.jit(jax.vmap(sdf_box_posed, in_axes=(0, None, None)))
segment_box_jit = jax.jit(segment_box_distance, static_argnames="iters")
capsule_jit = jax.jit(sdf_capsule)
separation_jit = jax.jit(box_box_separation)


def pose(rotvec: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


def check_grad(f, x: np.ndarray, *args, tol: float = FD_TOL) -> None:
    """jacfwd == jacrev == central differences for f(x, *args) at x; f is jitted once per call site."""
    x = jnp.asarray(x, dtype=jnp.float64)
    g_fwd = np.asarray(_jit_jacfwd(f)(x, *args))
    g_rev = np.asarray(_jit_jacrev(f)(x, *args))
    np.testing.assert_allclose(g_fwd, g_rev, atol=1e-12)
    steps = FD_STEP * jnp.eye(x.size, dtype=x.dtype)
    fd = _jit_fd(f)(x, steps, *args) / (2.0 * FD_STEP)
    np.testing.assert_allclose(g_fwd, np.asarray(fd), atol=tol)


_CACHE: dict = {}


def _cached(kind: str, f, make):
    key = (kind, f)
    if key not in _CACHE:
        _CACHE[key] = jax.jit(make(f))
    return _CACHE[key]


def _jit_jacfwd(f):
    return _cached("fwd", f, lambda f: jax.jacfwd(f))


def _jit_jacrev(f):
    return _cached("rev", f, lambda f: jax.jacrev(f))


def _jit_fd(f):
    return _cached(
        "fd",
        f,
        lambda f: lambda x, steps, *args: jax.vmap(lambda e: f(x + e, *args) - f(x - e, *args))(steps),
    )


def assert_finite_grads(f, x, *args) -> None:
    x = jnp.asarray(x, dtype=jnp.float64)
    assert np.all(np.isfinite(np.asarray(f(x, *args))))
    assert np.all(np.isfinite(np.asarray(_jit_jacfwd(f)(x, *args))))
    assert np.all(np.isfinite(np.asarray(_jit_jacrev(f)(x, *args))))


vec3 = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array)
half3 = st.lists(st.floats(0.05, 0.5), min_size=3, max_size=3).map(np.array)


# ---------------------------------------------------------------- primitives


def test_box_matches_trimesh_closest_point():
    rng = np.random.default_rng(0)
    half = np.array([0.1, 0.2, 0.05])
    box = trimesh.creation.box(extents=2 * half)
    pts = rng.uniform(-0.4, 0.4, (500, 3))
    _, unsigned, _ = trimesh.proximity.closest_point(box, pts)
    inside = np.all(np.abs(pts) < half, axis=1)
    ref = np.where(inside, -unsigned, unsigned)
    got = np.asarray(jax.vmap(sdf_box, in_axes=(0, None))(jnp.asarray(pts), jnp.asarray(half)))
    np.testing.assert_allclose(got, ref, atol=1e-9)  # trimesh's closest point is exact to ~1e-12


def test_box_analytic_values():
    half = jnp.array([1.0, 2.0, 3.0])
    assert float(sdf_box(jnp.zeros(3), half)) == pytest.approx(-1.0, abs=EXACT_TOL)
    assert float(sdf_box(jnp.array([2.0, 3.0, 3.0]), half)) == pytest.approx(np.sqrt(2.0), abs=EXACT_TOL)
    assert float(sdf_box(jnp.array([1.0, 2.0, 3.0]), half)) == pytest.approx(0.0, abs=EXACT_TOL)


def test_box_posed_is_box_in_its_frame():
    rng = np.random.default_rng(1)
    T = pose(rng.normal(size=3), rng.normal(size=3))
    half = np.array([0.3, 0.1, 0.2])
    p_box = rng.uniform(-0.5, 0.5, (50, 3))
    p_world = p_box @ T[:3, :3].T + T[:3, 3]
    got = jax.vmap(sdf_box_posed, in_axes=(0, None, None))(jnp.asarray(p_world), jnp.asarray(T), half)
    ref = jax.vmap(sdf_box, in_axes=(0, None))(jnp.asarray(p_box), jnp.asarray(half))
    np.testing.assert_allclose(np.asarray(got), np.asarray(ref), atol=EXACT_TOL)
    assert float(points_in_boxes_min_sdf(jnp.asarray(p_world), jnp.asarray(T), half)) == pytest.approx(
        float(np.min(np.asarray(ref))), abs=EXACT_TOL
    )


@SETTINGS
@given(p=vec3, a=vec3, b=vec3, r=st.floats(0.0, 0.3))
def test_capsule_matches_dense_segment_sampling(p, a, b, r):
    t = np.linspace(0.0, 1.0, 20001)
    ref = np.min(np.linalg.norm(p - (a + t[:, None] * (b - a)), axis=1)) - r
    got = float(capsule_jit(jnp.asarray(p), jnp.asarray(a), jnp.asarray(b), r))
    # Sampling every 1/20000 of the segment overestimates the min by at most |b - a| / 40000.
    assert ref - np.linalg.norm(b - a) / 40000 - 1e-12 <= got <= ref + 1e-12


def test_capsule_and_halfspace_analytic():
    a, b = jnp.array([0.0, 0.0, 0.0]), jnp.array([1.0, 0.0, 0.0])
    assert float(sdf_capsule(jnp.array([0.5, 0.3, 0.4]), a, b, 0.1)) == pytest.approx(0.4, abs=EXACT_TOL)
    assert float(sdf_capsule(jnp.array([-3.0, 4.0, 0.0]), a, b, 1.0)) == pytest.approx(4.0, abs=EXACT_TOL)
    assert float(sdf_capsule(jnp.array([0.5, 0.0, 0.0]), a, b, 0.2)) == pytest.approx(-0.2, abs=EXACT_TOL)
    n = jnp.array([0.0, 0.0, 1.0])
    assert float(sdf_halfspace(jnp.array([3.0, 1.0, 0.75]), n, 0.5)) == pytest.approx(0.25, abs=EXACT_TOL)


# ---------------------------------------------------------------- box vs box


def box_halfspaces(T: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows n (unit) and offsets c with box = {x: n·x <= c}."""
    R, t = T[:3, :3], T[:3, 3]
    normals = np.concatenate([R.T, -R.T])
    offsets = normals @ t + np.concatenate([half, half])
    return normals, offsets


def lp_depth(T_a, half_a, T_b, half_b) -> float:
    """max s such that a point lies s deep inside both boxes: > 0 iff their interiors meet (LP)."""
    na, ca = box_halfspaces(T_a, half_a)
    nb, cb = box_halfspaces(T_b, half_b)
    A = np.concatenate([np.concatenate([na, nb]), np.ones((12, 1))], axis=1)
    res = linprog(c=[0, 0, 0, -1], A_ub=A, b_ub=np.concatenate([ca, cb]), bounds=[(None, None)] * 4)
    assert res.status == 0
    return float(res.x[3])


@SETTINGS
@given(
    ra=vec3,
    rb=vec3,
    t=st.lists(st.floats(-0.8, 0.8), min_size=3, max_size=3).map(np.array),
    ha=half3,
    hb=half3,
)
def test_box_box_verdict_matches_lp(ra, rb, t, ha, hb):
    T_a, T_b = pose(3 * ra, np.zeros(3)), pose(3 * rb, t)
    depth = lp_depth(T_a, ha, T_b, hb)
    sep = float(separation_jit(jnp.asarray(T_a), ha, jnp.asarray(T_b), hb))
    if abs(depth) > VERDICT_MARGIN:
        assert (sep > 0) == (depth < 0)


@SETTINGS
@given(ang=st.floats(-np.pi, np.pi), gap=st.floats(0.0, 0.5), ha=half3, hb=half3, yz=vec3)
def test_box_box_value_is_distance_for_face_separation(ang, gap, ha, hb, yz):
    # B turned about x and shifted off the x axis by less than both boxes' yz half extents: the closest
    # features are the two x faces, whose projections overlap, so the distance is exactly the gap.
    off = 0.04 * yz[1:]
    T_b = pose(np.array([ang, 0.0, 0.0]), np.array([ha[0] + hb[0] + gap, off[0], off[1]]))
    sep = float(separation_jit(jnp.eye(4), ha, jnp.asarray(T_b), hb))
    assert sep == pytest.approx(gap, abs=1e-12)


def test_box_box_lipschitz_and_parallel_edges():
    half = jnp.array([0.1, 0.2, 0.3])
    # Identical orientations: all 9 cross axes are parallel-edge axes, masked without NaN.
    T_b = jnp.asarray(pose(np.zeros(3), np.array([0.5, 0.0, 0.0])))
    assert float(box_box_separation(jnp.eye(4), half, T_b, half)) == pytest.approx(0.3, abs=EXACT_TOL)
    rng = np.random.default_rng(3)
    Ts = np.stack([pose(rng.normal(size=3), rng.normal(size=3) * 0.3) for _ in range(200)])
    dt = rng.normal(size=(200, 3)) * 0.01
    Ts2 = Ts.copy()
    Ts2[:, :3, 3] += dt
    sep = jax.jit(jax.vmap(box_box_separation, in_axes=(None, None, 0, None)))
    s0 = np.asarray(sep(jnp.eye(4), half, jnp.asarray(Ts), half))
    s1 = np.asarray(sep(jnp.eye(4), half, jnp.asarray(Ts2), half))
    assert np.all(np.abs(s1 - s0) <= np.linalg.norm(dt, axis=1) + 1e-12)


# ---------------------------------------------------------------- segment vs box


@SETTINGS
@given(a=vec3, b=vec3, r=vec3, ha=half3)
def test_segment_box_matches_dense_sampling(a, b, r, ha):
    T = pose(2 * r, 0.1 * r)
    t = np.linspace(0.0, 1.0, 20001)
    pts = a + t[:, None] * (b - a)
    ref = float(np.min(np.asarray(box_posed_many(pts, T, ha))))
    got = float(segment_box_jit(jnp.asarray(a), jnp.asarray(b), jnp.asarray(T), ha))
    length = np.linalg.norm(b - a)
    # Golden section: never below the true min, at most length·GOLDEN**24 above it; the sampled
    # reference is at most length/40000 above the true min.
    assert got <= ref + length * GOLDEN**24 + 1e-12
    assert got >= ref - length / 40000 - 1e-12


def test_capsule_vs_box_is_segment_distance_minus_radius():
    half = jnp.array([0.1, 0.1, 0.1])
    a, b = jnp.array([-1.0, 0.0, 0.5]), jnp.array([1.0, 0.0, 0.5])
    assert float(segment_box_distance(a, b, jnp.eye(4), half)) - 0.05 == pytest.approx(0.35, abs=1e-9)


# ---------------------------------------------------------------- gradients


def f_box(p, half):
    return sdf_box(p, half)


def f_box_posed(p, T, half):
    return sdf_box_posed(p, T, half)


def f_capsule(x, r):
    return sdf_capsule(x[:3], x[3:6], x[6:], r)


def f_halfspace(p, n, c):
    return sdf_halfspace(p, n, c)


def f_box_box(t, T_a, T_b, half):
    return box_box_separation(T_a, half, T_b.at[:3, 3].set(t), half)


def f_segment(x, T, half):
    # Many iterations so the found t sits on the minimiser and the FD sees no bracket jumps.
    return segment_box_distance(x[:3], x[3:], T, half, iters=60)


def f_segment24(x, T, half):
    return segment_box_distance(x[:3], x[3:], T, half)


def f_min_points(p, T, half):
    return points_in_boxes_min_sdf(jnp.stack([p, -p]), T, half)


def test_gradients_match_finite_differences():
    rng = np.random.default_rng(4)
    half = jnp.array([0.2, 0.3, 0.4])
    T = jnp.asarray(pose(rng.normal(size=3), rng.normal(size=3) * 0.1))
    for _ in range(5):
        # Random points: kinks (box faces' medial planes, edges) have measure zero.
        p = rng.normal(size=3)
        check_grad(f_box, p, half)
        check_grad(f_box_posed, p, T, half)
        check_grad(f_capsule, np.concatenate([p, rng.normal(size=3), rng.normal(size=3)]), 0.1)
        check_grad(f_halfspace, p, jnp.array([0.6, 0.0, 0.8]), 0.3)
        T_b = jnp.asarray(pose(rng.normal(size=3), 2.0 * rng.normal(size=3)))
        check_grad(f_box_box, T_b[:3, 3], T, T_b, half)
        check_grad(f_segment, 2.0 * rng.normal(size=6), T, half)


def test_gradients_finite_at_kinks():
    half = jnp.array([0.1, 0.2, 0.3])
    eye = jnp.eye(4)
    assert_finite_grads(f_box, half, half)  # corner
    assert_finite_grads(f_box, jnp.array([0.1, 0.2, 0.0]), half)  # edge
    assert_finite_grads(f_box, jnp.zeros(3), half)  # centre, where the inside faces tie
    assert_finite_grads(f_box, jnp.array([0.1, 0.0, 0.0]), half)  # on a face
    a = jnp.array([0.3, 0.0, 0.0])
    assert_finite_grads(f_capsule, jnp.concatenate([a, a, a]), 0.1)  # p on a degenerate axis
    assert_finite_grads(f_segment24, jnp.concatenate([a, a]), eye, half)  # a == b
    assert_finite_grads(f_segment24, jnp.concatenate([half, -half]), eye, half)  # through the box
    assert_finite_grads(f_min_points, half, eye, half)
    # Identical orientations: all 9 cross axes are parallel-edge axes, masked.
    T_b = jnp.asarray(pose(np.zeros(3), np.array([0.5, 0.0, 0.0])))
    assert_finite_grads(f_box_box, T_b[:3, 3], eye, T_b, half)


# ---------------------------------------------------------------- mesh grid


def l_prism() -> trimesh.Trimesh:
    """A non-convex L-shaped prism, 80 x 60 x 30 mm, 20 mm thick arms."""
    poly = Polygon([(0, 0), (0.08, 0), (0.08, 0.02), (0.02, 0.02), (0.02, 0.06), (0, 0.06)])
    return trimesh.creation.extrude_polygon(poly, 0.03)


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.sampled_from([np.float32, np.float64]),
    st.booleans(),
)
def test_box_against_an_axis_aligned_box_equals_the_general_test_bit_for_bit(seed, dtype, aligned) -> None:
    """`box_aabb_separation` is `box_box_separation` with the identity rotation, exactly (the map's
    hand-table test uses it), for random and for axis-parallel first boxes (masked cross axes)."""
    rng = np.random.default_rng(seed)
    n = 64
    T_a = np.tile(np.eye(4), (n, 1, 1))
    T_a[:, :3, :3] = np.eye(3) if aligned else Rotation.random(n, random_state=seed).as_matrix()
    T_a[:, :3, 3] = rng.normal(scale=0.3, size=(n, 3))
    half_a = rng.uniform(0.005, 0.2, (n, 3))
    center, half_b = rng.normal(scale=0.2, size=3), rng.uniform(0.05, 0.5, 3)
    T_b = np.eye(4)
    T_b[:3, 3] = center
    general = jax.vmap(box_box_separation, in_axes=(0, 0, None, None))(
        jnp.asarray(T_a, dtype),
        jnp.asarray(half_a, dtype),
        jnp.asarray(T_b, dtype),
        jnp.asarray(half_b, dtype),
    )
    special = jax.vmap(box_aabb_separation, in_axes=(0, 0, None, None))(
        jnp.asarray(T_a, dtype),
        jnp.asarray(half_a, dtype),
        jnp.asarray(center, dtype),
        jnp.asarray(half_b, dtype),
    )
    np.testing.assert_array_equal(np.asarray(special), np.asarray(general))
