"""Benchmark: the Panda family's IK candidates (`kinematics.panda`), jit + vmap, float32 and float64.

10^4 reachable poses (FK of random q inside the limits) × n_r = 16 samples of q7 × 8 branches: candidates/s
(= 8 · n_r · poses / s) of one warm run after compiling, and the fraction of poses with a valid candidate.
Run: ``python scripts/bench_panda_ik.py [--poses N] [--n-r N]``.
"""

from __future__ import annotations

import argparse
import functools
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from regrasp_jax.kinematics import panda  # noqa: E402
from regrasp_jax.kinematics.chain import chain_fk  # noqa: E402
from regrasp_jax.kinematics.urdf import read_chain  # noqa: E402
from regrasp_jax.resources import robots_dir  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--poses", type=int, default=10_000)
    ap.add_argument("--n-r", type=int, default=panda.DEFAULT_N_R)
    args = ap.parse_args()
    sc = read_chain(robots_dir() / "panda.urdf")
    P, why = panda.build_panda(sc.chain, sc.lower, sc.upper)
    assert P is not None, why
    q = np.random.default_rng(0).uniform(sc.lower, sc.upper, size=(args.poses, 7))
    T = np.asarray(chain_fk(sc.chain, jnp.asarray(q)))
    n_r = args.n_r
    fn = jax.jit(jax.vmap(lambda P, R, p: panda.panda_candidates(P, R, p, n_r), in_axes=(None, 0, 0)))
    print(f"device {jax.devices()[0]}, {args.poses} poses x {n_r} q7 samples x 8 branches")
    for dtype in (jnp.float32, jnp.float64):
        Pd = jax.tree_util.tree_map(functools.partial(jnp.asarray, dtype=dtype), P)
        R, p = jnp.asarray(T[:, :3, :3], dtype), jnp.asarray(T[:, :3, 3], dtype)
        t0 = time.perf_counter()
        jax.block_until_ready(fn(Pd, R, p))
        t_cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        _, valid, _ = jax.block_until_ready(fn(Pd, R, p))
        t_warm = time.perf_counter() - t0
        n_cand = args.poses * n_r * 8
        reach = float(np.mean(np.asarray(valid).any(axis=1)))
        print(
            f"{jnp.dtype(dtype).name}: warm {t_warm:.3f} s = {n_cand / t_warm:.3g} candidates/s "
            f"({args.poses / t_warm:.3g} poses/s; first call with compile {t_cold:.2f} s); "
            f"poses with a valid candidate {reach:.3f}, valid candidates per pose "
            f"{float(np.asarray(valid).sum(axis=1).mean()):.1f}"
        )


if __name__ == "__main__":
    main()
