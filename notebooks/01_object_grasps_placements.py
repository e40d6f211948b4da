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
# # 01 — A part, its grasp classes and its placements
#
# The first two steps of the regrasping method (Tournassoud, Lozano-Pérez & Mazer 1987): find the
# stable parallel-jaw **grasp classes** G_i of a polyhedral part (two parallel faces, a face and a
# parallel edge, a face and a vertex) and its stable **placement classes** P_j (convex-hull facets on
# which the centre of mass projects inside).

# %%
import matplotlib.pyplot as plt
import numpy as np

import regrasp_jax as rj

part = rj.load_object("builtin:l_bracket")
gripper = rj.load_gripper("builtin:parallel_jaw")
print(f"volume {part.volume * 1e6:.1f} cm³, centre of mass {np.round(part.center_of_mass * 1000, 1)} mm")
print(f"{len(part.facets)} planar facets, {len(part.hull_facets)} hull facets")

# %% [markdown]
# ## Grasp classes
# Each class is a grasp plane with frame (C_i, u_i, v_i, w_i); w_i is the hand's closing axis. The
# jaw opening must fit the width, and the pad must cover the gripper's minimum contact area.

# %%
grasps = rj.grasp_classes(part, gripper)
for k in range(grasps.n_grasp):
    print(
        f"G{k}: {grasps.kinds[k]:<11} width {grasps.widths[k] * 1000:5.1f} mm, "
        f"w = {np.round(grasps.normals[k], 2)}, pad ≤ {grasps.max_contact_area[k] * 1e4:.1f} cm², "
        f"usable over {grasps.theta_coverage[k]:.0%} of ϑ"
    )
fig = rj.grasp_classes_figure(part, grasps)
plt.show()

# %% [markdown]
# ## Placement classes
# Each placement puts a hull facet on the table, H_j (the centre of mass projected on the facet) on
# the table point H; then only the rotation φ about the vertical remains.

# %%
placements = rj.placement_classes(part)
for j in range(placements.n_place):
    print(
        f"P{j}: normal {np.round(placements.normals[j], 3)}, "
        f"stability margin {placements.stability_margin[j] * 1000:.1f} mm"
    )
fig = rj.placements_figure(part, placements)
plt.show()

# %% [markdown]
# ## Other parts
# The wedge has face+edge grasps (its ridge is parallel to its base); the U-channel's slot is
# narrower than a finger, so no class puts a finger inside it.

# %%
for name in ["wedge", "u_channel", "hex_prism", "t_part"]:
    g = rj.grasp_classes(rj.load_object(f"builtin:{name}"), gripper)
    kinds = {k: g.kinds.count(k) for k in sorted(set(g.kinds))}
    print(f"{name:10s}: {g.n_grasp} grasp classes {kinds}")
