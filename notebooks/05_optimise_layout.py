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

# %% [markdown]
# ## A product family: several tasks of one cell, scored by the real planner
#
# Three parts of one product go through the same PUMA 560 cell (`scripts/tasks/families/puma_far_corner/`:
# the table stands fixed and H starts near its far corner). The family's exact metric is the mean over
# its tasks of 1/(1 + regrasps) of the plan `solve` finds at the layout (0 for an infeasible task); the
# surrogate follows the plan's structure softly (a start and a goal grasp joined through 0, 1 or 2
# put-downs, `regrasp_jax/layout/family.py`). Here two of the parts, 8 × 8 maps, so it runs quickly.

# %%
from regrasp_jax.layout import family as fam

family_dir = rj.example_task("l_bracket_grasp").parent / "families" / "puma_far_corner"
family = [rj.load_task(family_dir / f"{name}.yaml") for name in ("l_bracket", "t_part")]
fo = fam.family_objective(family, ("x", "y"), (8, 8))
fp = fo.params
f0 = fp.project(fp.initial())
print("regrasps per task at the starting H:", fo.regrasps(f0), "-> metric", fo.exact(f0))

# %% [markdown]
# ### Optimiser vs grid search on the family (metric against evaluations)

# %%
frep = fam.family_report(family, ("x", "y"), (8, 8), objective=fo, grid=3, n_starts=1, steps=2)
print(json.dumps(frep["tasks"], indent=1))
assert frep["optimised"]["metric"] >= frep["initial"]["metric"]
ffigs = rj.layout_figures(frep)
ffigs["history"]

# %% [markdown]
# ### Exact metric and surrogate on a 1-D slice
#
# From the starting H (t = 0) towards the table's centre (t = 1): the exact metric steps through
# 0, 1/3, 1/2 … as tasks become feasible and need fewer put-downs; the surrogate, at the optimiser's
# first and last temperatures, rises with it. `family_slice` runs after the report and leaves the
# objective as it was, so the report's evaluation counts are the optimiser's and the grid's alone.

# %%
from regrasp_jax.layout.optimise import slice_figure

f1 = fp.project(np.asarray(family[0].table.center, dtype=float))
rows = fam.family_slice(fo, f0, f1, 5)
fig = slice_figure(rows, "two tasks, 8×8 maps: starting H (t = 0) to the table centre (t = 1)")
print("t, exact, surrogate at tau =", ", ".join(rows["surrogate"]))
print(np.round(np.column_stack([rows["t"], rows["exact"], *rows["surrogate"].values()]), 3))
