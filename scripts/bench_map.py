"""Map benchmark: the demo map at 360 x 360 against a per-cell numpy predicate; memory check.

1. ``grid.compute_map`` on scripts/tasks/l_bracket_fig1.yaml (all pairs, 360 x 360, float32): cells/s,
   compile time, peak RSS (own subprocess);
2. the same predicate written straightforwardly in numpy, one cell at a time (hand-object SDF on the
   surface samples, pad area, hand-table box SAT, OPW IK, link capsules vs the table), on a random
   sample of cells, extrapolated; its verdicts against the map's;
3. memory: a 40-class x 12-placement x 720 x 720 map (the demo's classes replicated: 249 M cells) in a
   subprocess with ``driver.MEMORY_BUDGET``; its peak RSS must stay under 2 GB. ``--rows-fraction f`` runs
   only that fraction of the rows (same chunk shape) and extrapolates the time.
Run: ``python scripts/bench_map.py [--sample N] [--rows-fraction f]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import bench  # noqa: E402


def _sat_box_box(Ra, ta, ha, Rb, tb, hb) -> float:
    axes = [Ra[:, k] for k in range(3)] + [Rb[:, k] for k in range(3)]
    axes += [np.cross(Ra[:, m], Rb[:, n]) for m in range(3) for n in range(3)]
    best = -np.inf
    d = tb - ta
    for a in axes:
        nn = a @ a
        if nn <= 1e-24:
            continue
        a = a / np.sqrt(nn)
        best = max(best, abs(a @ d) - np.abs(a @ Ra) @ ha - np.abs(a @ Rb) @ hb)
    return best


def _sat_segment_aabb(a, b, center, half) -> float:
    m, h = 0.5 * (a + b) - center, 0.5 * (b - a)
    best = float(np.max(np.abs(m) - np.abs(h) - half))
    for k in range(3):
        c = np.cross(h, np.eye(3)[k])
        sq = c @ c
        if sq > 1e-18 * max(h @ h, 1e-30):
            n = c / np.sqrt(sq)
            best = max(best, abs(n @ m) - np.abs(n) @ half)
    return best


def numpy_cell(mm, layout, i, j, theta, phi) -> int:
    """The map's code of ONE cell, in plain numpy."""
    import _numpy_ik as NI

    from regrasp_jax.geometry.grasps import hand_frame
    from regrasp_jax.kinematics.chain import axis_angle, chain_fk_numpy
    from regrasp_jax.maps import types as mtypes

    T_of = hand_frame(np, mm.T_object_grasp[i], theta) @ mm.T_hand_flange
    w = mm.widths[i]
    # (1) hand vs part: box SDF of every surface sample, jaw closed
    worst = np.inf
    for b in range(len(mm.box_half)):
        T_fb = mm.T_flange_box[b].copy()
        T_fb[:3, 3] += 0.5 * w * mm.box_open_sign[b] * mm.hand_k
        T_ob = T_of @ T_fb
        q = np.abs((mm.object_points - T_ob[:3, 3]) @ T_ob[:3, :3]) - mm.box_half[b]
        sdf = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
        worst = min(worst, sdf.min())
    if worst + mm.contact_tol <= 0:
        return mtypes.HAND_OBJECT
    gc = mm.model.grasps
    if gc.contact_area(int(i), np.array([theta]))[0] < gc.min_contact_area:
        return mtypes.CONTACT_AREA
    # (3) hand vs table, three hand states
    H = np.asarray(layout.table_point, dtype=np.float64)
    c, s = np.cos(phi), np.sin(phi)
    T_wo = np.eye(4)
    T_wo[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ mm.R_rest[j]
    T_wo[:3, 3] = H - T_wo[:3, :3] @ mm.H_object[j]
    T_wf = T_wo @ T_of
    center = np.array([*np.asarray(layout.table_center, dtype=np.float64), 0.5 * H[2]])
    half = np.array([*(0.5 * mm.table_size), 0.5 * H[2]])
    opened = min(w + 2 * mm.retreat, mm.max_opening)
    for width, back in ((w, 0.0), (opened, 0.0), (opened, mm.retreat)):
        for b in range(len(mm.box_half)):
            T_fb = mm.T_flange_box[b].copy()
            T_fb[:3, 3] += 0.5 * width * mm.box_open_sign[b] * mm.hand_k - back * mm.hand_i
            T = T_wf @ T_fb
            if _sat_box_box(T[:3, :3], T[:3, 3], mm.box_half[b], np.eye(3), center, half) - mm.clearance <= 0:
                return mtypes.HAND_TABLE
    # (4) IK, (5) arm vs table
    robot = mm.model.robot
    T_wr = np.asarray(layout.T_world_root, dtype=np.float64)
    T_rf = np.linalg.inv(T_wr) @ T_wf
    qs, valid = NI.opw_solve(robot.ik_params, T_rf[None, :3, :3], T_rf[None, :3, 3])
    if not valid.any():
        return mtypes.IK
    for br in np.flatnonzero(valid[0]):
        q = qs[0, br]
        joint_frames, _ = chain_fk_numpy(robot.chain, q)
        frames = []
        for k, Jf in enumerate(joint_frames):
            Rk = np.eye(4)
            Rk[:3, :3] = axis_angle(robot.chain.axes[k], q[k])
            frames.append(T_wr @ Jf @ Rk)
        ok = True
        for cap in range(robot.n_capsule):
            k = int(robot.capsule_frame[cap])
            T = T_wr if k < 0 else frames[k]
            a = T[:3, :3] @ robot.capsule_a_local[cap] + T[:3, 3]
            b = T[:3, :3] @ robot.capsule_b_local[cap] + T[:3, 3]
            if _sat_segment_aabb(a, b, center, half) - robot.capsule_radii[cap] - mm.clearance <= 0:
                ok = False
                break
        if ok:
            return 0
    return mtypes.ARM_TABLE


class _ReplicatedGrasps:
    """Grasp classes of a model repeated: class i behaves as class i mod n (for the memory check)."""

    def __init__(self, grasps, n):
        self._g, self._n = grasps, n

    def __getattr__(self, name):
        return getattr(self._g, name)

    def contact_area(self, i, theta):
        return self._g.contact_area(int(i) % self._n, theta)


class _ReplicatedModel:
    def __init__(self, model, n):
        self._m = model
        self.grasps = _ReplicatedGrasps(model.grasps, n)

    def __getattr__(self, name):
        return getattr(self._m, name)


def memory_check(n_grasp: int, n_place: int, n: int, rows_fraction: float) -> dict:
    """Peak RSS and time of an n_grasp x n_place x n x n map built from the demo's classes (this process)."""
    from regrasp_jax import frames
    from regrasp_jax.maps import driver, grid

    model, mm, layout = bench._setup(False)
    gi = np.arange(n_grasp) % mm.n_grasp
    pj = np.arange(n_place) % mm.n_place
    big = dataclasses.replace(
        mm,
        model=_ReplicatedModel(model, mm.n_grasp),
        T_object_grasp=mm.T_object_grasp[gi],
        widths=mm.widths[gi],
        R_rest=mm.R_rest[pj],
        H_object=mm.H_object[pj],
        _cache={},
    )
    t0 = time.perf_counter()
    if rows_fraction >= 1.0:
        fmap = grid.compute_map(big, layout, n, n, progress=False)
        cells = fmap.rejected_by.size
    else:
        ii, jj, aa = (
            x.ravel()
            for x in np.meshgrid(np.arange(n_grasp), np.arange(n_place), np.arange(n), indexing="ij")
        )
        keep = np.random.default_rng(0).random(len(ii)) < rows_fraction
        _ = (
            np.zeros((n_grasp, n_place, n, n), dtype=np.uint8),
            np.zeros((n_grasp, n_place, n, n), dtype=np.int8),
        )
        _[0][...] = 1  # touch the full-size outputs, as compute_map holds them
        _[1][...] = 1
        driver.compute_rows(
            big,
            layout,
            ii[keep],
            jj[keep],
            frames.grid_angles(n)[aa[keep]],
            frames.grid_angles(n),
            progress=False,
        )
        cells = int(keep.sum()) * n
    t = time.perf_counter() - t0
    total = n_grasp * n_place * n * n
    return {"cells": cells, "total": total, "s": t, "s_full": t * total / cells, "rss": bench.peak_rss_mb()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sample", type=int, default=300, help="cells through the per-cell numpy predicate")
    ap.add_argument("--rows-fraction", type=float, default=1.0, help="of the memory check's rows")
    ap.add_argument("--memory", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--numpy", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.memory:
        print(json.dumps(memory_check(40, 12, 720, args.rows_fraction)))
        return
    if args.numpy:
        _, mm, layout = bench._setup(True)
        cells = bench._sample_cells(mm, args.sample, seed=1)
        t0 = time.perf_counter()
        got = [numpy_cell(mm, layout, *(x[k] for x in cells)) for k in range(args.sample)]
        per_cell = (time.perf_counter() - t0) / args.sample
        ref = np.load("/tmp/bench_fast32_codes.npy")
        grid = 2 * np.pi * np.arange(bench.N) / bench.N
        a = np.searchsorted(grid, cells[2])
        b = np.searchsorted(grid, cells[3])
        agree = float(np.mean(np.asarray(got) == ref[cells[0], cells[1], a, b]))
        print(json.dumps({"per_cell": per_cell, "agree": agree, "rss": bench.peak_rss_mb()}))
        return
    print(f"machine: {bench.machine()}")

    def child(*extra):
        out = subprocess.run([sys.executable, *extra], capture_output=True, text=True, check=False)
        if out.returncode != 0:
            raise SystemExit(out.stderr[-3000:])
        return json.loads(out.stdout.strip().splitlines()[-1])

    fast = child(str(HERE / "bench.py"), "--variant", "fast32")
    slow = child(__file__, "--numpy", "--sample", str(args.sample))
    total = fast["n"]
    numpy_s = slow["per_cell"] * total
    print(f"demo map {bench.N} x {bench.N}, {total} cells, float32:")
    print(
        f"  compute_map: {fast['cells_per_s']:.3g} cells/s ({fast['map_s']:.2f} s), compile {fast['compile_s']:.2f} s, peak RSS {fast['rss']:.0f} MB"
    )
    print(
        f"  per-cell numpy predicate: {1 / slow['per_cell']:.3g} cells/s on {args.sample} random cells (float64),"
    )
    print(f"    {numpy_s:.3g} s extrapolated to the map; verdicts agree with the map on {slow['agree']:.1%}")
    print(f"  ratio compute_map / numpy: {numpy_s / fast['map_s']:.3g}x")
    mem = child(__file__, "--memory", "--rows-fraction", str(args.rows_fraction))
    how = "" if args.rows_fraction >= 1 else f" ({mem['cells']} cells run, time extrapolated by cells)"
    print(f"memory check 40 x 12 x 720 x 720 = {mem['total']} cells, MEMORY_BUDGET default{how}:")
    print(
        f"  {mem['s_full']:.3g} s, {mem['total'] / mem['s_full']:.3g} cells/s, peak RSS {mem['rss']:.0f} MB "
        f"({'under' if mem['rss'] < 2048 else 'OVER'} 2 GB)"
    )


if __name__ == "__main__":
    main()
