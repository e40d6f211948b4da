"""Measure the UR kernel's float32 round-off over its gain: (cos, sin) pairs, joint-limit slacks, links.

The kernel's values in float32 against the same kernel's in float64, divided by the float32 kernel's own
gain (what `maps.fused.UR_ROUNDOFF`'s bound multiplies), the links' also by the arm's lever; over every
branch of random UR5e poses (some on the wrist and elbow singularities) and of the demo and conveyor
maps. Prints the worst ratios (the constants of `UR_ROUNDOFF` are a safety factor times these).

    python scripts/ur_roundoff.py [RES] [N_POSES]
"""

from __future__ import annotations

import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from regrasp_jax.kinematics import ur as UR  # noqa: E402
from regrasp_jax.kinematics.robot import load_robot  # noqa: E402
from regrasp_jax.maps import driver, fused, grid  # noqa: E402
from regrasp_jax.maps import types as mtypes  # noqa: E402
from regrasp_jax.model import load_model  # noqa: E402
from regrasp_jax.task import load_task  # noqa: E402

TASKS = Path(__file__).resolve().parent / "tasks"


def ratios(a, b, lever):
    """Worst (pairs, limit slacks, links) error over the float32 (b) gain, finite values only."""
    worst = np.zeros(3)
    for (p64, s64, _, e64, _), (p32, s32, g32, e32, ge32) in zip(a, b, strict=True):
        p64, s64, e64, p32, s32, g32, e32, ge32 = (
            np.asarray(x, np.float64) for x in (p64, s64, e64, p32, s32, g32, e32, ge32)
        )
        with np.errstate(invalid="ignore", over="ignore"):
            rp = np.abs(p64 - p32).max(axis=1) / g32
            rs = np.abs(s64 - s32) / g32
            re = np.abs(e64 - e32).max(axis=1) / (lever * ge32)
        for k, r in enumerate((rp, rs, re)):
            r = r[np.isfinite(r)]
            if r.size:
                worst[k] = max(worst[k], r.max())
    return worst


def poses(robot, rng, n):
    """(n, 4, 4) flange targets: random q, a sixth on the wrist singularity, a sixth near the elbow's."""
    P = robot.ik_params
    q = rng.uniform(robot.lower, robot.upper, size=(n, 6))
    m = n // 6
    q[:m, 4] = (
        float(P.offsets[5]) + rng.choice([0.0, np.pi], m) + rng.normal(0, 1e-4, m) * rng.choice([0, 1], m)
    )
    stretched = float(P.signs[2]) * (float(P.offsets[1]) - float(np.arctan2(P.a2, P.c3)))
    q[m : 2 * m, 2] = stretched + rng.normal(0, 1e-3, m) * rng.choice([0, 1e-3, 1], m)
    q[:, 2] = np.clip(q[:, 2], robot.lower[2], robot.upper[2])
    return np.array(robot.fk(jnp.asarray(q)))


def main(res: int, n_poses: int) -> None:
    robot = load_robot("builtin:ur5e")
    K = UR.URConstants.of(robot.ik_params)
    chain = robot.chain
    mm0 = mtypes.map_model(load_model(load_task(TASKS / "ur5e_demo.yaml")))
    caps = fused.ur_moving_ends(fused.fused_tables(mm0).capsules)
    P = robot.ik_params
    T = poses(robot, np.random.default_rng(5), n_poses)
    Rb, pb = np.asarray(P.R_root_base), np.asarray(P.p_root_base)
    Rt, pt = np.asarray(P.R_tool_flange), np.asarray(P.p_tool_flange)
    # the chain's root frame is the world here: T_root_base from the model's terms
    R_bt = np.einsum("ji,njk,lk->nil", Rb, T[:, :3, :3], Rt)
    p_bt = np.einsum("ji,nj->ni", Rb, T[:, :3, 3] - pb) - np.einsum("nij,j->ni", R_bt, pt)
    world64 = ([[jnp.ones(1) * float(r == c) for c in range(3)] for r in range(3)], [jnp.zeros(1)] * 3)

    def pose_vals(R, p, world):
        return fused.ur_branch_values(K, chain, caps, world, R, p)

    f = jax.jit(pose_vals)
    vals = {}
    for dt in (np.float64, np.float32):
        R = [[jnp.asarray(R_bt[:, r, c], dt) for c in range(3)] for r in range(3)]
        p = [jnp.asarray(p_bt[:, r], dt) for r in range(3)]
        world = jax.tree.map(lambda x, dt=dt: x.astype(dt), world64)
        vals[dt] = f(R, p, world)
    print(
        f"{n_poses} poses: worst err / gain (pairs, limit slacks, links / lever):",
        ratios(vals[np.float64], vals[np.float32], K.lever),
        flush=True,
    )

    for task, seed in (
        ("ur5e_demo.yaml", None),
        ("families/ur5e_conveyor/t_part.yaml", 31),
        ("families/ur5e_conveyor/t_part.yaml", 7),
    ):
        model = load_model(load_task(TASKS / task))
        mm = mtypes.map_model(model)
        lay64 = mtypes.layout_of(model, jnp.float64)
        if seed is not None:  # the part somewhere else on the table, at some height
            r = np.random.default_rng(seed)
            half = 0.5 * np.asarray(model.task.table.size) - 0.05
            H = np.asarray(model.task.table.point, dtype=np.float64).copy()
            H[:2] = np.asarray(model.task.table.center) + r.uniform(-half, half)
            H[2] = r.uniform(0.0, 0.3)
            lay64 = mtypes.Layout(jnp.asarray(H), lay64.table_center, lay64.T_world_root)
        tables = fused.fused_tables(mm)
        Km = tables.ur
        theta, phi = grid.grid_angles(res), grid.grid_angles(res)
        ii, jj, aa = np.meshgrid(np.arange(mm.n_grasp), np.arange(mm.n_place), np.arange(res), indexing="ij")
        i, j, th = ii.ravel().astype(np.int32), jj.ravel().astype(np.int32), theta[aa.ravel()]
        mcaps = fused.ur_moving_ends(tables.capsules)

        def cell_vals(i, j, t, lay, c, s, mm=mm, Km=Km, mcaps=mcaps):
            sc = fused.RowScene(mm, lay, i, j, t, c, s)
            R, p = sc.base_tool(Km.R_root_base, Km.p_root_base, Km.R_tool_flange, Km.p_tool_flange)
            return fused.ur_branch_values(Km, sc.robot.chain, mcaps, sc.world, R, p)

        g = jax.jit(cell_vals)
        lay32 = driver.layout_as(lay64, np.float32)
        worst = np.zeros(3)
        ch = 32
        for k in range(0, len(i), ch):
            sl = slice(k, k + ch)
            a = g(i[sl], j[sl], th[sl], lay64, np.cos(phi), np.sin(phi))
            b = g(
                i[sl],
                j[sl],
                th[sl].astype(np.float32),
                lay32,
                np.cos(phi).astype(np.float32),
                np.sin(phi).astype(np.float32),
            )
            worst = np.maximum(worst, ratios(a, b, Km.lever))
        print(
            task, seed, f"{res}²: worst err / gain (pairs, limit slacks, links / lever):", worst, flush=True
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 120, int(sys.argv[2]) if len(sys.argv) > 2 else 3000)
