# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 04 — Planning a regrasp: the paper's Figure 1 scene
#
# The L-bracket lies on a conveyor among neighbouring parts: the arm can only pinch its base plate.
# The assembly fixture only admits a pinch of the upright. No grasp works at both, so the part must be
# put down on the table and grasped again. The planner finds the fewest such regrasps by backward
# chaining over the interval sets of the feasibility map, then picks concrete angles with the largest
# margins and verifies every step independently (FK, joint limits, collisions, stability).

# %%
import matplotlib.pyplot as plt
import numpy as np

import regrasp_jax as rj

task = rj.load_task(rj.example_task("l_bracket_fig1")).with_overrides(resolution=(72, 72))
solution = rj.solve(task, progress=False)
prep, result, plan, checks = solution.prepared, solution.search, solution.plan, solution.checks
print(
    plan.status,
    "with",
    plan.regrasps,
    "regrasp(s);",
    sum(c.ok for c in checks),
    "of",
    len(checks),
    "checks pass",
)

# %% [markdown]
# ## Why a regrasp is needed
# Grasp classes feasible at the pick and at the destination:

# %%
start_classes = np.flatnonzero(prep.start_situation.ok.any(axis=1)).tolist()
goal_classes = np.flatnonzero(prep.goal_situation.ok.any(axis=1)).tolist()
print("pick allows classes", start_classes, "; destination allows classes", goal_classes)

# %% [markdown]
# ## The plan

# %%
for s, g in enumerate(plan.grasps):
    print(f"grasp {s}: G{g.cls} ({g.kind}) at ϑ = {np.degrees(g.theta):.1f}°")
    if s < len(plan.placements):
        p = plan.placements[s]
        print(f"  put down in P{p.cls} at φ = {np.degrees(p.phi):.1f}°, q_place = {np.round(p.q_place, 2)}")
for c in checks[:6]:
    print(f"check {c.name}: {'ok' if c.ok else 'FAILED'} — {c.detail}")

# %%
fig = rj.plan_overview_figure(plan.to_json(), prep.model)
plt.show()
