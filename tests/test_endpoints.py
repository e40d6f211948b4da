"""Interval endpoints to 1e-6 rad (`planning.endpoints`), against oracles, on the Figure 1 scene at 36 x 36.

(a) sampled refined endpoints of the map in float64 lie within 1e-6 rad of the boundary an independent
bisection finds on `maps.reference.cell_codes` (one cell, jitted here): feasible 1e-6 inside, infeasible
1e-6 outside; in the product's float32, each is feasible with an infeasible point within 1e-6 outside;
(b) refined rows rasterise back to the map's grid rows and to the exact rows, and the fused
`MapRowPredicate` is the map; (c) the product path: the plan from `solve` reports φ ranges whose ends
are refined (off the half-step lattice). Plus the lockstep bisection on synthetic predicates.
"""

from __future__ import annotations

import importlib.resources
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import jsonschema
import numpy as np
import pytest

from regrasp_jax.frames import TAU
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps import types as mtypes
from regrasp_jax.maps.grid import compute_map
from regrasp_jax.planning import endpoints
from regrasp_jax.planning.intervals import grid_to_intervals
from regrasp_jax.planning.pipeline import prepare, refined_phi_rows, solve
from regrasp_jax.resources import example_task
from regrasp_jax.task import load_task
from regrasp_jax.tolerances import close_call_band

N = 36  # ϑ and φ samples of the test map
TOL = endpoints.ENDPOINT_TOL
SAMPLED = 24  # endpoints checked against the independent bisection


@pytest.fixture(scope="module")
def prep(tmp_path_factory):
    """The Figure 1 task prepared at 36 x 36 (float32 map, refined φ intervals), no map cache."""
    task = load_task(example_task("l_bracket_fig1")).with_overrides(resolution=(N, N))
    prep = prepare(task, progress=False, object_dir=tmp_path_factory.mktemp("part"), plan_ahead=True)
    assert prep.phi_rows is None  # computed when the search first needs them
    refined_phi_rows(prep)
    return prep


def _oracle(mm, layout):
    """ONE cell of `maps.reference`, jitted: (i, j, ϑ, φ rad) → (feasible, deciding margin), in layout's dtype."""
    dtype = layout.table_point.dtype
    fn = jax.jit(
        lambda i, j, t, p: (
            ref.cell_codes(mm, layout, i, j, t, p)[0],
            ref.cell_margins(mm, layout, i, j, t, p),
        )
    )

    def cell(i: int, j: int, theta: float, phi: float) -> tuple[bool, float]:
        code, m = fn(jnp.int32(i), jnp.int32(j), jnp.asarray(theta, dtype), jnp.asarray(phi % TAU, dtype))
        per_branch = np.minimum(np.minimum(np.asarray(m["ik"]), np.asarray(m["arm_table"])), m["arm_part"])
        return int(code) == 0, float(min(float(m["hand_table"]), float(np.max(per_branch))))

    return cell


@pytest.fixture(scope="module")
def map64(prep):
    """The same map in float64 (margins with ~1e-15 round-off: boundaries sharp at 1e-6 rad) and its refinement."""
    with jax.enable_x64(True):
        layout = mtypes.layout_of(prep.model, jnp.float64)
        fmap = compute_map(prep.mm, layout, N, N, progress=False)
        return fmap, endpoints.refine_map_intervals(prep.mm, layout, fmap), _oracle(prep.mm, layout)


def _ends(ri, n: int):
    """Per partial interval: (index, flat row, first and last feasible sample) of half-step rows ``ri``."""
    rows = np.repeat(np.arange(ri.n_row), np.diff(ri.offsets))
    part = np.flatnonzero((ri.hi - ri.lo) < TAU)
    s = np.rint(ri.lo[part] * n / TAU + 0.5).astype(np.int64)
    e = np.rint(ri.hi[part] * n / TAU - 0.5).astype(np.int64)
    return part, rows[part], s, e


def _off_lattice(x: np.ndarray, n: int) -> np.ndarray:
    """True where an angle (rad) is not a half-step grid endpoint 2π(k + ½)/n (to 1e-9 rad)."""
    k = np.asarray(x) * n / TAU - 0.5
    return np.abs(k - np.rint(k)) * TAU / n > 1e-9


def _sampled_endpoints(fmap, refined, oracle, band: float, count: int):
    """Up to ``count`` refined endpoints, seeded: (i, j, ϑ, b, bracket samples x_in, x_out (rad), outward)."""
    half = grid_to_intervals(fmap.grid)
    part, rows, s, e = _ends(half, N)
    assert part.size and np.array_equal(refined.intervals.offsets, half.offsets)
    assert refined.disagreements == 0 and refined.unconverged == 0
    step = TAU / N
    out = []
    for k in np.random.default_rng(0).permutation(2 * part.size):
        q, lo_side = int(k % part.size), bool(k < part.size)
        i, j, a = (int(x) for x in np.unravel_index(rows[q], fmap.shape[:3]))
        theta = float(fmap.theta[a])
        if lo_side:
            b, s_in, s_out, outward = float(refined.intervals.lo[part[q]]), s[q], s[q] - 1, -1.0
        else:
            b, s_in, s_out, outward = float(refined.intervals.hi[part[q]]), e[q], e[q] + 1, 1.0
        x_in, x_out = step * s_in, step * s_out  # the bracketing samples, in b's frame (unwrapped)
        # an end may stay at its feasible sample (a probe within tol of it was infeasible), which the
        # refinement writes as 2π·k/n: an ulp (1e-15 rad) from (2π/n)·k
        assert min(x_in, x_out) - 1e-12 <= b <= max(x_in, x_out) + 1e-12
        # at the grid's own angles, bit for bit: the grid's verdicts
        ok_in, g_in = oracle(i, j, theta, TAU * (s_in % N) / N)
        ok_out, g_out = oracle(i, j, theta, TAU * (s_out % N) / N)
        if min(abs(g_in), abs(g_out)) < band:
            # a margin at its threshold on a side of the bracket (`RefinedRows.flat`: the demo's axis-
            # aligned grasps hold a link capsule exactly `clearance` above the table for every φ): the
            # verdict there flips with round-off, any of its flips is a boundary
            continue
        assert ok_in and not ok_out
        out.append((i, j, theta, b, x_in, x_out, outward))
        if len(out) >= count:
            break
    return out


# ------------------------------------------------------------------------------------------------ (a)


def test_endpoints_lie_within_tol_of_the_boundary_an_independent_bisection_finds(map64):
    fmap, refined, oracle = map64
    sampled = _sampled_endpoints(fmap, refined, oracle, close_call_band(np.float64), SAMPLED)
    assert len(sampled) >= SAMPLED // 2
    for i, j, theta, b, x_in, x_out, outward in sampled:
        lo_, hi_ = x_in, x_out
        for _ in range(48):  # to 1e-16 rad, on the oracle alone
            mid = 0.5 * (lo_ + hi_)
            lo_, hi_ = (mid, hi_) if oracle(i, j, theta, mid)[0] else (lo_, mid)
        assert abs(b - lo_) <= TOL, (i, j, theta, b, lo_)
        assert oracle(i, j, theta, b - outward * TOL)[0], (i, j, theta, b, "inside")
        assert not oracle(i, j, theta, b + outward * TOL)[0], (i, j, theta, b, "outside")


def float32_certificate(prep) -> int:
    """Each sampled end of a float32 map is feasible on the oracle, infeasible within tol outside; how many.

    (Its margins' round-off, ~1e-7 m or rad, blurs a shallow boundary over ~1e-6 rad: the end is within
    tol of a flip of the float32 predicate, which the strict float64 test above pins to the geometry.)
    """
    assert prep.layout.table_point.dtype == np.float32
    oracle = _oracle(prep.mm, prep.layout)
    refined = prep.phi_rows
    assert refined is not None and refined.method == "guided"
    sampled = _sampled_endpoints(prep.fmap, refined, oracle, close_call_band(np.float32), SAMPLED)
    assert len(sampled) >= SAMPLED // 2
    for i, j, theta, b, _x_in, _x_out, outward in sampled:
        assert oracle(i, j, theta, b)[0], (i, j, theta, b)
        comb = b + outward * TOL * np.linspace(0.05, 1.0, 20)
        assert not all(oracle(i, j, theta, float(x))[0] for x in comb), (i, j, theta, b)
    return len(sampled)


def test_float32_endpoints_are_certified_on_the_reference(prep):
    """`float32_certificate` in this process (float64 enabled, as every test has it)."""
    float32_certificate(prep)


def test_float32_endpoints_are_certified_with_float64_off(tmp_path):
    """`float32_certificate` in a process without float64, as `regrasp plan` runs.

    With float64 enabled (this suite) a float32 kernel's float64 constants promote its arithmetic;
    without it (the command line) the same kernel is float32 throughout. The certificate must hold in
    the arithmetic the product runs.
    """
    script = (
        "import sys, jax\n"
        f"sys.path.insert(0, {str(Path(__file__).resolve().parent)!r})\n"
        "import test_endpoints as te\n"
        "assert not jax.config.jax_enable_x64\n"
        f"task = te.load_task(te.example_task('l_bracket_fig1')).with_overrides(resolution=(te.N, te.N))\n"
        f"prep = te.prepare(task, progress=False, object_dir={str(tmp_path)!r}, plan_ahead=True)\n"
        "te.refined_phi_rows(prep)\n"
        "print('checked', te.float32_certificate(prep))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    env["REGRASP_CACHE_DIR"] = str(tmp_path / "cache")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stderr[-3000:]
    assert int(run.stdout.split()[-1]) >= SAMPLED // 2


# ------------------------------------------------------------------------------------------------ (b)


def test_refined_rows_rasterise_to_the_grid_and_moved_off_the_lattice(prep):
    refined = prep.phi_rows
    assert refined is not None and refined.extra is not None
    np.testing.assert_array_equal(refined.intervals.rasterise(), prep.fmap.grid)
    extra = (prep.extra.codes == 0).reshape((*refined.extra.shape, N))
    np.testing.assert_array_equal(refined.extra.rasterise(), extra)
    for ri in (refined.intervals, refined.extra):
        for r in range(0, ri.n_row, 7):  # canonical sets, row by row
            ri.row(np.unravel_index(r, ri.shape))
    part = (refined.intervals.hi - refined.intervals.lo) < TAU
    ends = np.concatenate([refined.intervals.lo[part], refined.intervals.hi[part]])
    assert ends.size == refined.endpoints
    assert np.mean(_off_lattice(ends, N)) > 0.99


def test_the_fused_predicate_is_the_map(prep):
    """`MapRowPredicate(kernel="fused")` equals the grid at its samples and the reference elsewhere."""
    fmap, mm = prep.fmap, prep.mm
    n_grasp, n_place, n_theta, n_phi = fmap.shape
    ii, jj, aa = np.meshgrid(np.arange(n_grasp), np.arange(n_place), np.arange(n_theta), indexing="ij")
    args = (mm, prep.layout, ii.ravel(), jj.ravel(), fmap.theta[aa.ravel()])
    alive = fmap.grid.reshape(-1, n_phi).any(axis=1)
    fused = endpoints.MapRowPredicate(*args, alive=alive, kernel="fused")
    reference = endpoints.MapRowPredicate(*args, alive=alive)
    rng = np.random.default_rng(1)
    rows = rng.choice(np.flatnonzero(alive), 1500)
    b = rng.integers(0, n_phi, rows.size)
    np.testing.assert_array_equal(fused(rows, fmap.phi[b]), fmap.grid.reshape(-1, n_phi)[rows, b])
    phi = rng.random(rows.size) * TAU
    np.testing.assert_array_equal(fused(rows, phi), reference(rows, phi))
    assert fused.reference_cells > 0  # some close calls went to the reference
    # a row that fails a part-only test is infeasible at every φ
    dead = np.flatnonzero(~alive)[:4]
    pred = endpoints.MapRowPredicate(*args)
    assert not pred(dead, np.zeros(dead.size)).any()


# ------------------------------------------------------------------------------------------------ (c)


def test_the_plan_reports_refined_phi_ranges(prep):
    solution = solve(prep)
    plan = solution.plan
    assert plan.status == "solved" and plan.regrasps == 1 and all(c.ok for c in solution.checks)
    assert solution.search is not None and solution.search.path is not None
    for step in solution.search.path[1::2]:  # the placements' φ sets the search found
        ends = np.concatenate([step.angles.lo, step.angles.hi])
        assert _off_lattice(ends, N).all()
    data = plan.to_json()
    for p, step in zip(data["placements"], plan.placements, strict=True):
        lo, hi = p["phi_range"]
        assert _off_lattice(np.array([lo, hi]), N).all()
        assert math.isclose(p["phi"], (0.5 * (lo + hi)) % TAU)
        assert step.phi_range == (lo, hi)
    assert data["info"]["phi_endpoints"] == {
        "tol": TOL,
        "refined": prep.phi_rows.endpoints,
        "kept_on_grid": 0,
    }
    for name in ("plan", "plan2"):
        schema = json.loads(
            importlib.resources.files("regrasp_jax")
            .joinpath("data", "schemas", f"{name}.schema.json")
            .read_text()
        )
        assert "phi_range" in json.dumps(schema)
    jsonschema.validate(
        data,
        json.loads(
            importlib.resources.files("regrasp_jax")
            .joinpath("data", "schemas", "plan.schema.json")
            .read_text()
        ),
    )
    back = type(plan).from_json(json.loads(plan.dumps()))
    assert back.placements[0].phi_range == plan.placements[0].phi_range


def test_the_half_step_search_is_still_there(prep, tmp_path):
    """``refine_phi=False``: the same count of regrasps, φ on a grid sample, no φ range."""
    task = prep.model.task
    plain = solve(task, progress=False, object_dir=tmp_path, refine_phi=False)
    assert plain.plan.status == "solved" and plain.plan.regrasps == 1
    assert plain.prepared.phi_rows is None
    for p in plain.plan.placements:
        assert p.phi_range is None
        assert abs(p.phi * N / TAU - round(p.phi * N / TAU)) < 1e-9
    assert "phi_range" not in json.dumps(plain.plan.to_json()["placements"])


# ------------------------------------------------------------------------------------ the bisection


class _Synthetic:
    """A predicate with known boundaries: feasible where the margin (root − x)·dir > 0, plus round-off."""

    chunk = 256  # probes a call: the reference kernel's batch for an arm of 8 IK candidates

    def __init__(self, root, direction, noise=0.0, kink=None):
        self.root, self.dir, self.noise, self.kink = root, direction, noise, kink
        self.queries = 0

    def probe(self, rows, phi):
        x = np.asarray(phi, dtype=np.float64)
        self.queries += x.size
        d = np.mod(x - self.root[rows] + math.pi, TAU) - math.pi  # signed distance past the root
        g = -self.dir[rows] * d
        if self.kink is not None:  # another constraint, slack: a plateau on the feasible side
            g = np.minimum(g, self.kink)
        g = g + self.noise * np.sin(1e7 * x)  # round-off: a deterministic function of the angle
        return g > 0, g


@pytest.mark.parametrize("noise,kink", [(0.0, None), (0.0, 2e-3), (3e-8, None)])
def test_guided_bisection_certifies_every_boundary(noise, kink):
    rng = np.random.default_rng(2)
    m, step = 400, TAU / 360
    a_in = step * rng.integers(0, 720, m)  # unwrapped: up to two turns
    direction = rng.choice([-1.0, 1.0], m)  # the boundary above or below the feasible sample
    root = a_in + direction * step * rng.random(m)
    pred = _Synthetic(root, direction, noise=noise, kink=kink)
    rows = np.arange(m)
    b, wide, rounds = endpoints.guided_bisection(pred, rows, a_in, a_in + direction * step)
    probes = pred.queries / m
    assert not wide.any() and 0 < rounds < endpoints.MAX_ROUNDS
    assert pred.probe(rows, np.mod(b, TAU))[0].all()  # always a point seen feasible ...
    assert not pred.probe(rows, np.mod(b + direction * TOL, TAU))[0].any() or noise  # ... tol from one not
    assert np.all(direction * (b - a_in) >= 0) and np.all(direction * (b - a_in) < step)
    assert np.all(np.abs(b - root) <= TOL + 1e-5 * noise / 3e-8)  # noise 3e-8: flips within 1e-5 rad
    if noise == 0.0 and kink is None:
        assert probes <= 6  # the ends, the root, three around it; plain bisection: 2 + 15


class _Flat:
    """A margin at its threshold all along the bracket: round-off of ~1e-16 that flips the verdict."""

    chunk = 256

    def __init__(self):
        self.queries = 0

    def probe(self, rows, phi):
        x = np.asarray(phi, dtype=np.float64)
        self.queries += x.size
        g = 1e-16 * np.sin(3.7e6 * x + rows)  # deterministic "round-off", ~1e-6 rad correlation length
        return g > 0, g


def _flat_brackets(pred, m: int, step: float):
    """Brackets (a_in feasible, a_out infeasible) of ``pred`` one grid step wide, in either direction."""
    rng = np.random.default_rng(5)
    rows = np.arange(m)
    a_in, a_out = np.empty(m), np.empty(m)
    for q in range(m):
        while True:
            a = step * rng.integers(0, 720)
            d = rng.choice([-1.0, 1.0])
            ok, _ = pred.probe(np.array([q, q]), np.mod(np.array([a, a + d * step]), TAU))
            if ok[0] and not ok[1]:
                a_in[q], a_out[q] = a, a + d * step
                break
    return rows, a_in, a_out


def test_flat_brackets_start_with_a_comb_and_still_certify():
    """`flat` brackets: the comb from the feasible end finds a flip of the round-off in fewer rounds."""
    m, step = 200, TAU / 360
    results = {}
    for flat in (False, True):
        pred = _Flat()
        rows, a_in, a_out = _flat_brackets(pred, m, step)
        pred.queries = 0
        b, wide, rounds = endpoints.guided_bisection(pred, rows, a_in, a_out, flat=np.full(m, flat), tol=TOL)
        assert not wide.any()
        d = np.sign(a_out - a_in)
        assert pred.probe(rows, np.mod(b, TAU))[0].all()  # a point seen feasible ...
        # ... within tol of one seen infeasible: some probe in (b, b + tol] is infeasible
        comb = b[:, None] + d[:, None] * TOL * np.linspace(1e-3, 1.0, 400)[None, :]
        assert (
            (~pred.probe(np.repeat(rows, 400), np.mod(comb.ravel(), TAU))[0].reshape(m, 400))
            .any(axis=1)
            .all()
        )
        assert np.all(d * (b - a_in) >= 0) and np.all(d * (b - a_in) < step)
        results[flat] = rounds
    assert results[True] < results[False]
