# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 05 — Optimising the cell layout: where should the table point H be?
#
# The metric a cell designer wants: **one-regrasp connectivity**, the fraction of ordered pairs
# (start grasp class, goal grasp class) that a single put-down on the table joins. A layout scoring 1
# turns any grasp the part arrives in into any grasp the assembly needs with one regrasp.
#
# The optimiser climbs a smooth version of it (sigmoids of the cell margins, smooth max over IK branches,
# ϑ and (placement, φ)) with forward-mode gradients and projected Adam, annealing the temperature; the
# grid search scores the exact metric on a regular grid of the table. This notebook runs both on the
# L-bracket task on coarse maps (so it runs in about a minute; `scripts/bench_layout.py` runs 36 × 36
# maps and a 15 × 15 grid; here 16 × 16 maps, a 6 × 6 grid and 2 starts of 4 steps).

# %%
import jax

jax.config.update("jax_enable_x64", True)

import matplotlib

matplotlib.use("Agg")
import json

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import regrasp_jax as rj

task = rj.load_task(rj.example_task("l_bracket_grasp"))
model = rj.load_model(task)
print(
    "H =",
    task.table.point,
    "| grasp classes:",
    model.grasps.n_grasp,
    "| placements:",
    model.placements.n_place,
)

# %% [markdown]
# ## The smooth objective and its gradient at the task's H
#
# One evaluation = one map (here 16 × 16 in (ϑ, φ)) with its forward-mode gradient. Lower τ tracks the
# exact metric more closely; higher τ gives gradients where no pair is close to feasible yet.

# %%
RES = (16, 16)
mm = rj.map_model(model)
params = rj.layout_params(model, ("x", "y"))
obj = rj.objective(mm, params, RES)
x0 = params.initial()
print("bounds:", dict(zip(params.names, zip(params.lower, params.upper, strict=True), strict=True)))
print("exact metric at H:", obj.exact(x0))
for tau in (0.05, 0.02, 0.005):
    val, grad = obj.value_and_grad(x0, tau)
    print(f"tau={tau}: smooth {val:.4f}, gradient {np.round(grad, 4)} per m")

# %% [markdown]
# ## Optimiser vs grid search (exact metric, evaluation counts)

# %%
report = rj.optimise_layout(task, ("x", "y"), RES, model=model, grid=6, n_starts=2, steps=4)
print(
    json.dumps(
        {k: report[k] for k in ("schema", "parameters", "initial", "optimised", "grid_search")}, indent=1
    )
)
opt, grid = report["optimised"], report["grid_search"]
print(
    f"optimised / grid best = {opt['metric'] / grid['metric']:.3f}; "
    f"evaluations {opt['evaluations']} vs {grid['evaluations']}"
)

# %% [markdown]
# ## The exact metric over the table, with the optimiser's paths

# %%
figs = rj.layout_figures(report, title="L-bracket: one-regrasp connectivity over H (16×16 maps)")
figs["heatmap"]

# %% [markdown]
# ## Which class pairs the optimised H joins, before and after

# %%
fig, axes = plt.subplots(1, 2, figsize=(9, 4))
for ax, key in zip(axes, ("initial", "optimised"), strict=True):
    fmap = obj.exact_map(params.vector(report[key]["values"]))
    ax.imshow(rj.pair_connectivity(fmap.grid), cmap="Greens", vmin=0, vmax=1)
    ax.set_title(
        f"{key}: H = {np.round(report[key]['table_point'], 3).tolist()}\nmetric {report[key]['metric']:.3f}"
    )
    ax.set_xlabel("goal class b")
    ax.set_ylabel("start class a")
fig.tight_layout()

# %% [markdown]
# The exact metric at the reported H is what `compute_map` gives for the task with that table point
# (`task.with_overrides(table_point=...)`): the check below recomputes it from scratch.

# %%
t = task.with_overrides(table_point=opt["table_point"])
m = rj.load_model(t)
with jax.numpy_rank_promotion("allow"):
    fresh = rj.compute_map(rj.map_model(m), rj.layout_of(m, jnp.float64), *RES, progress=False)
assert rj.exact_metric_of_grid(fresh.grid) == opt["metric"]
print("reproduced:", rj.exact_metric_of_grid(fresh.grid))
