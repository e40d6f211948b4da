"""Benchmark: the SRS family's IK candidates (`kinematics.srs`, the iiwa 14) against the Panda family's
(`kinematics.panda`), in one run, jit + vmap, float32 and float64.

N reachable poses per arm (FK of random q inside its limits) × n_r samples (arm angle ψ / q7) × 8 branches:
candidates/s of the best of ``--rounds`` warm runs after compiling (the two arms interleaved, so that the
load of a shared machine hits both alike), the SRS/Panda time ratio, and the fraction of poses with a
valid candidate. Run: ``python scripts/bench_srs_ik.py [--poses N] [--n-r N] [--rounds N]``.
"""

from __future__ import annotations

import argparse
import functools
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from regrasp_jax.kinematics import panda, srs  # noqa: E402
from regrasp_jax.kinematics.chain import chain_fk  # noqa: E402
from regrasp_jax.kinematics.urdf import read_chain  # noqa: E402
from regrasp_jax.resources import robots_dir  # noqa: E402

ARMS = {
    "iiwa14 (srs)": ("iiwa14.urdf", srs.build_srs, srs.srs_candidates),
    "panda (panda)": ("panda.urdf", panda.build_panda, panda.panda_candidates),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--poses", type=int, default=2000)
    ap.add_argument("--n-r", type=int, default=srs.DEFAULT_N_R)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    n_r = args.n_r
    print(f"device {jax.devices()[0]}, {args.poses} poses x {n_r} samples x 8 branches per arm")
    setups = {}
    for name, (file, build, candidates) in ARMS.items():
        sc = read_chain(robots_dir() / file)
        P, why = build(sc.chain, sc.lower, sc.upper)
        assert P is not None, why
        q = np.random.default_rng(0).uniform(sc.lower, sc.upper, size=(args.poses, 7))
        T = np.asarray(chain_fk(sc.chain, jnp.asarray(q)))
        fn = jax.jit(jax.vmap(lambda P, R, p, c=candidates: c(P, R, p, n_r), in_axes=(None, 0, 0)))
        setups[name] = (P, T, fn)
    for dtype in (jnp.float32, jnp.float64):
        best: dict[str, float] = {}
        info: dict[str, str] = {}
        for name, (P, T, fn) in setups.items():
            Pd = jax.tree_util.tree_map(functools.partial(jnp.asarray, dtype=dtype), P)
            R, p = jnp.asarray(T[:, :3, :3], dtype), jnp.asarray(T[:, :3, 3], dtype)
            t0 = time.perf_counter()
            _, valid, _ = jax.block_until_ready(fn(Pd, R, p))
            v = np.asarray(valid)
            info[name] = (
                f"first call with compile {time.perf_counter() - t0:.2f} s, poses with a valid candidate "
                f"{v.any(axis=1).mean():.3f}, valid candidates per pose {v.sum(axis=1).mean():.1f}"
            )
            setups[name] = (P, T, fn)
            best[name] = float("inf")
        for _ in range(args.rounds):
            for name, (P, T, fn) in setups.items():
                Pd = jax.tree_util.tree_map(functools.partial(jnp.asarray, dtype=dtype), P)
                R, p = jnp.asarray(T[:, :3, :3], dtype), jnp.asarray(T[:, :3, 3], dtype)
                t0 = time.perf_counter()
                jax.block_until_ready(fn(Pd, R, p))
                best[name] = min(best[name], time.perf_counter() - t0)
        n_cand = args.poses * n_r * 8
        for name in setups:
            print(
                f"{jnp.dtype(dtype).name} {name}: warm {best[name]:.3f} s = {n_cand / best[name]:.3g} "
                f"candidates/s; {info[name]}"
            )
        a, b = list(best.values())
        print(f"{jnp.dtype(dtype).name}: SRS / Panda time per candidate {a / b:.2f}")


if __name__ == "__main__":
    main()
