"""LIBERO conventions for the environment bridge (envbridge_server.py --env libero:<suite>).

LIBERO cannot run on the machines this project is built on (hf-libero downloads its scene assets
from a model hub at first use), so this adapter is written from LIBERO's and openpi's / FluxVLA's
evaluation conventions and its conversions are tested on observation dictionaries laid out as
LIBERO returns them (tests/interop/test_envbridge_libero.py); nothing here claims a success rate.

Conventions (LIBERO's evaluation scripts, openpi's examples/libero, the original FluxVLA):
- horizons per suite: libero_spatial 220, libero_object 280, libero_goal 300, libero_10 520,
  libero_90 400 control steps (20 Hz);
- 10 no-op steps after reset (objects settle): action [0, 0, 0, 0, 0, 0, -1] -- the engine takes
  them (EnvBridgeEvaluator settle_steps: 10, noop_action: [0, 0, 0, 0, 0, 0, -1]);
- images rotated 180 degrees (LIBERO renders them upside down): agentview_image ->
  observation.images.agentview, robot0_eye_in_hand_image -> observation.images.wrist;
- 8-D state: robot0_eef_pos (3), the axis-angle of robot0_eef_quat (x, y, z, w; 3),
  robot0_gripper_qpos (2);
- 7-D action: delta end-effector position and axis-angle rotation, gripper -1 (open) .. 1 (close);
- 50 fixed initial states per task (benchmark.get_task_init_states), trial i uses state i mod 50;
- success: the env's `done` (all goal predicates of the task's BDDL hold).
"""
import numpy as np

SUITE_HORIZONS = {"libero_spatial": 220, "libero_object": 280, "libero_goal": 300, "libero_10": 520, "libero_90": 400}
NOOP_STEPS = 10
NOOP_ACTION = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]
CONTROL_HZ = 20.0
INIT_STATES_PER_TASK = 50


def quat2axisangle(quat):
    """Axis-angle (rotation vector) of a unit quaternion in (x, y, z, w) order, robosuite's
    convention: angle 2 acos(w) in [0, 2 pi]; the identity maps to zeros."""
    q = np.asarray(quat, np.float64).copy()
    q[3] = np.clip(q[3], -1.0, 1.0)
    den = np.sqrt(1.0 - q[3] * q[3])
    if np.isclose(den, 0.0):
        return np.zeros(3)
    return q[:3] * 2.0 * np.arccos(q[3]) / den


def convert_observation(obs):
    """A LIBERO observation dict -> the engine's keys (see the module docstring)."""
    state = np.concatenate([np.asarray(obs["robot0_eef_pos"], np.float64), quat2axisangle(obs["robot0_eef_quat"]),
                            np.asarray(obs["robot0_gripper_qpos"], np.float64)]).astype(np.float32)
    return {"observation.images.agentview": np.ascontiguousarray(obs["agentview_image"][::-1, ::-1]),
            "observation.images.wrist": np.ascontiguousarray(obs["robot0_eye_in_hand_image"][::-1, ::-1]),
            "observation.state": state}


class Libero:
    """A LIBERO suite behind the bridge (needs hf-libero and its downloaded assets)."""
    control_hz = CONTROL_HZ
    action_dim = 7

    def __init__(self, suite, resolution=256):
        try:
            from libero.libero import benchmark, get_libero_path
            from libero.libero.envs import OffScreenRenderEnv
        except ImportError as e:
            raise SystemExit(f"envbridge_server: --env libero:{suite} needs hf-libero and its assets ({e})")
        if suite not in SUITE_HORIZONS:
            raise SystemExit(f"envbridge_server: unknown LIBERO suite '{suite}' ({', '.join(SUITE_HORIZONS)})")
        import os
        self.suite = suite
        self.horizon = SUITE_HORIZONS[suite]
        self.benchmark = benchmark.get_benchmark_dict()[suite]()
        self.tasks = [t.name for t in self.benchmark.tasks]
        self._bddl = {t.name: os.path.join(get_libero_path("bddl_files"), t.problem_folder, t.bddl_file)
                      for t in self.benchmark.tasks}
        self._language = {t.name: t.language for t in self.benchmark.tasks}
        self._make = lambda task: OffScreenRenderEnv(bddl_file_name=self._bddl[task], camera_heights=resolution,
                                                     camera_widths=resolution)
        self._task, self.env = None, None

    def spec_observation(self):
        return {"observation.images.agentview": {"shape": [256, 256, 3], "dtype": "uint8"},
                "observation.images.wrist": {"shape": [256, 256, 3], "dtype": "uint8"},
                "observation.state": {"shape": [8], "dtype": "float32"}}

    def reset(self, task, seed, object_poses=None):
        if task != self._task:
            self.env, self._task = self._make(task), task
        index = self.tasks.index(task)
        states = self.benchmark.get_task_init_states(index)
        self.env.seed(int(seed))
        self.env.reset()
        obs = self.env.set_init_state(states[int(seed) % INIT_STATES_PER_TASK])
        return convert_observation(obs), self._language[task]

    def step(self, action):
        obs, reward, done, _ = self.env.step(np.asarray(action, np.float64))
        return convert_observation(obs), float(reward), bool(done), bool(done)
