"""Robot loading, FK against pytorch-kinematics, link capsules, refusal of broken URDFs."""

from __future__ import annotations

import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import pytorch_kinematics as pk
import torch

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.kinematics.robot import load_robot

DATA = Path(__file__).parent / "data"
ARMS = ["builtin:puma560", "builtin:irb120"]
# pytorch-kinematics parses URDF origins through float32 (rpy -> quaternion, xyz), so its float64 FK
# carries ~1e-8 m / rad of rounding; ours is float64 from the text. 1e-6 leaves 30x headroom.
FK_PK_TOL = 1e-6


@pytest.fixture(scope="module", params=ARMS)
def robot(request):
    return load_robot(request.param)


def test_builtin_metadata(robot):
    assert robot.is_opw
    assert Path(robot.source).is_absolute() and Path(robot.source).is_file()
    assert robot.name in ("puma560", "irb120")
    assert robot.flange_link == "tool0"
    assert robot.lower.shape == robot.upper.shape == (6,)
    assert np.all(robot.lower < robot.upper)


def test_fk_matches_pytorch_kinematics_on_1e4_random_q(robot):
    rng = np.random.default_rng(0)
    q = rng.uniform(robot.lower, robot.upper, size=(10_000, 6))
    T_ours = np.asarray(robot.fk(q))
    chain = pk.build_serial_chain_from_urdf(Path(robot.source).read_text(), robot.flange_link)
    chain = chain.to(dtype=torch.float64)
    T_pk = chain.forward_kinematics(torch.tensor(q)).get_matrix().numpy()
    assert np.abs(T_ours - T_pk).max() < FK_PK_TOL


def test_fk_shapes_jit_and_gradient(robot):
    q0 = jnp.asarray(0.5 * (robot.lower + robot.upper) + 0.1)
    assert robot.fk(q0).shape == (4, 4)
    assert robot.fk(jnp.zeros((2, 3, 6))).shape == (2, 3, 4, 4)
    g = jax.grad(lambda q: robot.fk(q)[:3, 3].sum())(q0)
    assert g.shape == (6,) and bool(jnp.all(jnp.isfinite(g)))
    # gradient of the flange position equals finite differences (FK is smooth)
    h = 1e-6
    fd = np.array(
        [(robot.fk(q0 + h * e)[:3, 3].sum() - robot.fk(q0 - h * e)[:3, 3].sum()) / (2 * h) for e in np.eye(6)]
    )
    np.testing.assert_allclose(np.asarray(g), fd, atol=1e-7)


def test_link_frames_end_at_flange(robot):
    q = np.random.default_rng(1).uniform(robot.lower, robot.upper, size=(5, 6))
    frames = robot.link_frames(q)
    assert frames.shape == (5, 7, 4, 4)
    np.testing.assert_allclose(np.asarray(frames[:, -1]), np.asarray(robot.fk(q)), atol=1e-12)


def test_link_capsules(robot):
    q = jnp.asarray(np.random.default_rng(2).uniform(robot.lower, robot.upper))
    a, b = robot.link_capsules(q)
    n = robot.n_capsule
    assert n >= 5 and a.shape == b.shape == (n, 3) and robot.capsule_radii.shape == (n,)
    assert np.all(robot.capsule_radii > 0)
    # the wrist ball sits on the wrist centre, whatever q: c4 behind the flange along the approach axis
    T = np.asarray(robot.fk(q))
    c4 = float(robot.ik_params.c4)
    R_tf = np.asarray(robot.ik_params.R_tool_flange)
    approach = T[:3, :3] @ R_tf.T[:, 2]
    wrist = T[:3, 3] - T[:3, :3] @ R_tf.T @ np.asarray(robot.ik_params.p_tool_flange) - c4 * approach
    i = robot.capsule_links.index("link_5")
    np.testing.assert_allclose(np.asarray(a[i]), wrist, atol=1e-9)
    # the pedestal / base capsule is fixed to the root and reaches the floor
    base = [k for k, name in enumerate(robot.capsule_links) if name == "base_link"]
    assert base and min(float(a[base[0], 2]), float(b[base[0], 2])) == pytest.approx(0.0, abs=1e-12)


def test_puma_shoulder_height():
    robot = load_robot("builtin:puma560")
    assert float(robot.ik_params.c1) == pytest.approx(0.67183, abs=1e-9)
    assert float(robot.ik_params.b) == pytest.approx(0.15005, abs=1e-9)


def test_a_6r_arm_has_8_candidates_of_6_joints(robot):
    """The n-joint interface on a 6R arm: 6 joints, its family's name, K = 8 branches, shapes (K, 6)."""
    assert robot.n_joints == 6 and robot.ik_candidates == 8
    assert robot.ik_family == robot.ik_params.family and robot.ik_family in ("opw", "ur", "numeric")
    T = np.asarray(robot.fk(np.full(6, 0.3)))
    q, valid = robot.ik(T)
    assert q.shape == (8, 6) and valid.shape == (8,) and robot.ik_margins(T).shape == (8,)
    assert robot.link_frames(q[0]).shape == (7, 4, 4)
    robot.require_six_joints()  # nothing to refuse


def test_ik_params_is_a_pytree(robot):
    leaves = jax.tree_util.tree_leaves(robot.ik_params)
    assert len(leaves) == 16 and all(isinstance(x, jax.Array) for x in leaves)
    rebuilt = jax.tree_util.tree_map(lambda x: x, robot.ik_params)
    assert rebuilt.is_opw == robot.ik_params.is_opw and rebuilt.chain == robot.ik_params.chain


BROKEN = {
    "urdf_malformed.urdf": "malformed XML",
    "urdf_missing_limits.urdf": "no <limit",
    "urdf_prismatic.urdf": "prismatic",
    "urdf_seven_joints.urdf": "7 revolute joints",
    "urdf_cycle.urdf": "cycle",
    "urdf_two_roots.urdf": "2 root links",
    "urdf_entity_bomb.urdf": "entities",
    "urdf_does_not_exist.urdf": "not found",
}


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_broken_urdfs_are_refused_naming_the_file(name):
    with pytest.raises(RegraspInputError) as info:
        load_robot(DATA / name)
    msg = str(info.value)
    assert name in msg and BROKEN[name] in msg
    assert info.value.file is not None and info.value.file.endswith(name)


def test_unknown_builtin_is_refused():
    with pytest.raises(RegraspInputError, match="unknown built-in robot"):
        load_robot("builtin:nonesuch")


def test_arm_without_closed_form_warns_and_falls_back():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_robot(DATA / "robot_skew_wrist.urdf")
    assert not robot.is_opw and robot.ik_params.family == "numeric"
    assert any(
        "numeric IK fallback" in str(w.message) and "robot_skew_wrist.urdf" in str(w.message) for w in caught
    )
    assert "spherical wrist" in robot.opw_reason and "not a UR-type arm" in robot.opw_reason


_CACHED_LOAD = """
import json, sys, warnings
from pathlib import Path
from regrasp_jax.kinematics.robot import load_robot
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    robot = load_robot(sys.argv[1], cache_dir=Path(sys.argv[2]))
print(json.dumps({
    "torch": "torch" in sys.modules,
    "chain": robot.chain.T_prev_joint, "axes": robot.chain.axes, "flange": robot.chain.T_last_flange,
    "lower": robot.lower.tolist(), "capsules": robot.capsule_a_local.tolist(), "radii": robot.capsule_radii.tolist(),
    "links": list(robot.capsule_links), "opw": robot.is_opw,
    "warnings": [str(w.message) for w in caught],
}))
"""


def test_a_parsed_urdf_is_read_back_without_torch_and_keeps_its_warnings(tmp_path):
    """With a cache folder the second load reads the parsed chain: the same robot, no torch, same warnings."""
    import json
    import subprocess
    import sys

    urdf = (DATA / "robot_skew_wrist.urdf").read_text()  # numeric IK: a warning at every load
    path = tmp_path / "arm.urdf"
    path.write_text(urdf)

    def load_in_a_fresh_process() -> dict:
        out = subprocess.run(
            [sys.executable, "-c", _CACHED_LOAD, str(path), str(tmp_path / "cache")],
            capture_output=True,
            text=True,
            check=True,
            timeout=300,
        )
        return json.loads(out.stdout.splitlines()[-1])

    first, second = load_in_a_fresh_process(), load_in_a_fresh_process()
    assert first["torch"] and not second["torch"]
    assert {k: v for k, v in first.items() if k != "torch"} == {
        k: v for k, v in second.items() if k != "torch"
    }
    assert any("numeric IK" in w for w in second["warnings"])
    path.write_text(urdf.replace('name="', 'name="x', 1))  # other bytes: parsed again
    assert load_in_a_fresh_process()["torch"]
