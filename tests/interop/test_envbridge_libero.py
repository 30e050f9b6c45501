"""LIBERO's conventions in the bridge adapter (tools/envbridge/libero_adapter.py), tested on
observation dictionaries laid out as LIBERO's OffScreenRenderEnv returns them (LIBERO itself
cannot run here: hf-libero downloads its scene assets at first use). References: scipy's Rotation
for the quaternion -> axis-angle state, numpy for the 180-degree image rotation.
"""
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import SOURCE_DIR

sys.path.insert(0, str(SOURCE_DIR / "tools" / "envbridge"))
import libero_adapter as la  # noqa: E402


def libero_obs(rng, quat):
    return {"agentview_image": rng.integers(0, 256, (256, 256, 3), dtype=np.uint8),
            "robot0_eye_in_hand_image": rng.integers(0, 256, (256, 256, 3), dtype=np.uint8),
            "robot0_eef_pos": rng.normal(size=3), "robot0_eef_quat": quat,
            "robot0_gripper_qpos": np.array([0.039, -0.039]), "robot0_joint_pos": rng.normal(size=7)}


def test_state_is_eef_pos_axis_angle_and_fingers(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        q = Rotation.random(random_state=int(rng.integers(1 << 31))).as_quat()  # x, y, z, w
        obs = libero_obs(rng, q)
        out = la.convert_observation(obs)
        state = out["observation.state"]
        assert state.shape == (8,) and state.dtype == np.float32
        np.testing.assert_allclose(state[:3], obs["robot0_eef_pos"], atol=1e-6)
        np.testing.assert_allclose(state[6:], obs["robot0_gripper_qpos"], atol=1e-6)
        # The same rotation as the quaternion; for w >= 0 exactly scipy's (shortest) rotation vector.
        np.testing.assert_allclose(Rotation.from_rotvec(state[3:6]).as_matrix(), Rotation.from_quat(q).as_matrix(),
                                   atol=1e-5)
        if q[3] >= 0:
            np.testing.assert_allclose(state[3:6], Rotation.from_quat(q).as_rotvec(), atol=1e-5)
    assert np.all(la.quat2axisangle([0, 0, 0, 1]) == 0)
    np.testing.assert_allclose(la.quat2axisangle([0, 0, 1, 0]), [0, 0, np.pi])  # 180 degrees about z


def test_images_are_rotated_180_degrees_and_renamed(seed):
    rng = np.random.default_rng(seed)
    obs = libero_obs(rng, [0, 0, 0, 1])
    out = la.convert_observation(obs)
    np.testing.assert_array_equal(out["observation.images.agentview"], np.rot90(obs["agentview_image"], 2))
    np.testing.assert_array_equal(out["observation.images.wrist"], np.rot90(obs["robot0_eye_in_hand_image"], 2))
    assert out["observation.images.agentview"].flags["C_CONTIGUOUS"]
    assert set(out) == {"observation.images.agentview", "observation.images.wrist", "observation.state"}


def test_suite_conventions():
    assert la.SUITE_HORIZONS == {"libero_spatial": 220, "libero_object": 280, "libero_goal": 300, "libero_10": 520,
                                 "libero_90": 400}
    assert la.NOOP_STEPS == 10 and la.NOOP_ACTION == [0, 0, 0, 0, 0, 0, -1]
    assert la.INIT_STATES_PER_TASK == 50 and la.CONTROL_HZ == 20


def test_the_server_refuses_libero_without_its_package(tmp_path):
    proc = subprocess.run([sys.executable, str(SOURCE_DIR / "tools" / "envbridge" / "envbridge_server.py"), "--bind",
                           f"ipc://{tmp_path}/l.sock", "--env", "libero:libero_spatial"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0
    assert "needs hf-libero and its assets" in proc.stderr
