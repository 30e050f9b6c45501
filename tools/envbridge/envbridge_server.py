#!/usr/bin/env python3
"""Environment-bridge server: one benchmark environment behind ZeroMQ REP + msgpack, for the
engine's EnvBridgeEvaluator (src/fluxvla/eval/env_bridge.h has the protocol; docs/eval.md the
usage). Values travel as the original FluxVLA encodes them: arrays {"__ndarray__": True, "data":
<npy bytes>}, strings and numbers as themselves.

    python tools/envbridge/envbridge_server.py --bind ipc:///tmp/env.sock --env toy_reach
    python tools/envbridge/envbridge_server.py --bind tcp://127.0.0.1:5600 --env gym_aloha:AlohaTransferCube-v0

Environments (--env):
  toy_reach                 a numpy point-reaching env in the built-in table-top layout (8-D state,
                            7-D delta action, cube pose as observation.privileged.object_poses, a
                            96x96 top-down image): no dependencies, for tests of the bridge itself
  gym_aloha:<gym id>        gym-aloha's MuJoCo ALOHA scenes (AlohaTransferCube-v0, AlohaInsertion-v0)
                            with their own reward; success = reward == the task's max_reward;
                            agent_pos -> observation.state, pixels.top -> observation.images.top,
                            the cube / peg+socket poses read from the env's physics as
                            observation.privileged.object_poses (privileged, for state policies);
                            --no-pixels skips its camera renders (for state-based policies)
  libero:<suite>            LIBERO (hf-libero and its downloaded assets; libero_adapter.py has the
                            conventions: horizons, no-op steps, 180-degree images, 8-D state)
Malformed requests get {"error": {"code", "message"}} and the server keeps serving.
Requires numpy, pyzmq and msgpack (and gym-aloha for its envs).
"""
import argparse
import io
import sys
import time

import msgpack
import numpy as np
import zmq

PROTOCOL = 1


class BadRequest(Exception):
    def __init__(self, code, message):
        super().__init__(message)
        self.code = code


def to_wire(value):
    if isinstance(value, np.ndarray):
        buf = io.BytesIO()
        np.save(buf, value, allow_pickle=False)
        return {"__ndarray__": True, "data": buf.getvalue()}
    if isinstance(value, dict):
        return {k: to_wire(v) for k, v in value.items()}
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def array_from_wire(value, what):
    if not isinstance(value, dict) or not value.get("__ndarray__") or not isinstance(value.get("data"), bytes):
        raise BadRequest("bad_value", f"{what}: expected {{__ndarray__: true, data: <npy bytes>}}")
    try:
        return np.load(io.BytesIO(value["data"]), allow_pickle=False)
    except Exception as e:  # noqa: BLE001 - any decoding failure is the client's
        raise BadRequest("bad_value", f"{what}: not an .npy payload ({e})") from e


class ToyReach:
    """A point gripper that must reach the cube: state [eef xyz, rotvec 0, fingers 2], action
    [dx dy dz (m, clipped to 1 cm per step) , rotation (ignored), gripper]; success when the eef is
    within 2 cm of the cube. Deterministic for a seed."""
    tasks = ["toy_reach"]
    control_hz = 20.0
    horizon = 60
    action_dim = 7
    suite = "toy"

    def spec_observation(self):
        return {"observation.state": {"shape": [8], "dtype": "float32"},
                "observation.privileged.object_poses": {"shape": [7], "dtype": "float32"},
                "observation.images.top": {"shape": [96, 96, 3], "dtype": "uint8"}}

    def reset(self, task, seed, object_poses=None):
        rng = np.random.default_rng(seed)
        self.eef = np.array([0.0, 0.0, 0.2]) + rng.uniform(-0.02, 0.02, 3)
        self.cube = np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.12, 0.12), 0.02])
        self.gripper = 0.04
        return self.observation(), "reach the red cube"

    def step(self, action):
        self.eef = self.eef + np.clip(action[:3], -0.01, 0.01)
        self.gripper = 0.04 if action[6] <= 0 else 0.0
        dist = float(np.linalg.norm(self.eef - self.cube))
        success = dist < 0.02
        return self.observation(), max(0.0, 1.0 - dist / 0.3), success, False

    def observation(self):
        state = np.concatenate([self.eef, np.zeros(3), [self.gripper, self.gripper]]).astype(np.float32)
        poses = np.concatenate([self.cube, [1.0, 0.0, 0.0, 0.0]]).astype(np.float32)
        img = np.full((96, 96, 3), 200, np.uint8)
        for p, colour in ((self.cube, (220, 30, 30)), (self.eef, (30, 30, 220))):
            u, v = int(48 + p[1] * 300), int(48 + p[0] * 300)
            img[max(0, v - 3):v + 3, max(0, u - 3):u + 3] = colour
        return {"observation.state": state, "observation.privileged.object_poses": poses,
                "observation.images.top": img}


class GymAloha:
    """gym-aloha's env with its own reward; privileged object poses from its physics."""
    suite = "gym_aloha"
    control_hz = 50.0
    action_dim = 14

    def __init__(self, gym_id, pixels=True):
        import os
        os.environ.setdefault("MUJOCO_GL", "egl")  # headless (dm_control reads it at import)
        import gymnasium as gym
        import gym_aloha  # noqa: F401 - registers the envs
        self.gym_id = gym_id
        self.pixels = pixels
        self.env = gym.make(f"gym_aloha/{gym_id}", obs_type="pixels_agent_pos")
        if not pixels:
            # The task's own observation without its three 640x480 renders (~0.25 s a step on a
            # CPU renderer): physics, reward and success stay gym-aloha's.
            task = self.env.unwrapped._env.task
            original = task.get_observation

            def without_images(physics):
                render = physics.render
                physics.render = lambda *a, **k: np.zeros((1, 1, 3), np.uint8)
                try:
                    return original(physics)
                finally:
                    physics.render = render
            task.get_observation = without_images
        self.tasks = [gym_id]
        self.horizon = int(self.env.spec.max_episode_steps or 400)
        self.max_reward = self.env.unwrapped._env.task.max_reward
        self.bodies = ["box"] if "Transfer" in gym_id else ["peg", "socket"]

    def spec_observation(self):
        physics = self.env.unwrapped._env.physics
        spec = {"agent_pos": {"shape": [14], "dtype": "float32"},
                "observation.privileged.object_poses": {"shape": [7 * len(self.bodies)], "dtype": "float32"},
                "observation.privileged.qpos": {"shape": [int(physics.model.nq)], "dtype": "float64"},
                "observation.privileged.qvel": {"shape": [int(physics.model.nv)], "dtype": "float64"}}
        if self.pixels:
            spec["pixels.top"] = {"shape": [480, 640, 3], "dtype": "uint8"}
        return spec

    def reset(self, task, seed, object_poses=None):
        import gym_aloha.env as aloha_env
        sample = aloha_env.sample_box_pose if "Transfer" in self.gym_id else aloha_env.sample_insertion_pose
        if object_poses is not None:
            # gym-aloha's own hook: it reads the initial object pose(s) from what its sampler returns.
            poses = np.asarray(object_poses, np.float64).reshape(len(self.bodies), 7)
            fixed = poses[0] if len(self.bodies) == 1 else (poses[0], poses[1])
            name = "sample_box_pose" if "Transfer" in self.gym_id else "sample_insertion_pose"
            setattr(aloha_env, name, lambda seed=None: fixed)
        try:
            obs, _ = self.env.reset(seed=int(seed) % (2 ** 32))
        finally:
            setattr(aloha_env, "sample_box_pose" if "Transfer" in self.gym_id else "sample_insertion_pose", sample)
        return self.observation(obs), "transfer the cube" if "Transfer" in self.gym_id else "insert the peg"

    def step(self, action):
        obs, reward, terminated, truncated, _ = self.env.step(action.astype(np.float64))
        return self.observation(obs), float(reward), reward >= self.max_reward, bool(terminated or truncated)

    def observation(self, obs):
        physics = self.env.unwrapped._env.physics
        poses = []
        for b in self.bodies:
            poses += list(physics.named.data.xpos[b]) + list(physics.named.data.xquat[b])
        out = {"agent_pos": np.asarray(obs["agent_pos"], np.float32),
               "observation.privileged.object_poses": np.asarray(poses, np.float32),
               # The whole physics state (privileged): lets the engine mirror it (eval.expert).
               "observation.privileged.qpos": np.array(physics.data.qpos, np.float64),
               "observation.privileged.qvel": np.array(physics.data.qvel, np.float64)}
        if self.pixels:
            out["pixels.top"] = np.asarray(obs["pixels"]["top"], np.uint8)
        return out


def make_env(name, pixels):
    if name == "toy_reach":
        return ToyReach()
    if name.startswith("gym_aloha:"):
        return GymAloha(name.split(":", 1)[1], pixels)
    if name.startswith("libero:"):
        from libero_adapter import Libero
        return Libero(name.split(":", 1)[1])
    raise SystemExit(f"envbridge_server: unknown --env '{name}' (toy_reach, gym_aloha:<id>, libero:<suite>)")


class Server:
    def __init__(self, env, fail_at_step=None):
        self.env = env
        self.started = False
        self.fail_at_step = fail_at_step
        self.steps = 0

    def handle(self, raw):
        try:
            request = msgpack.unpackb(raw, raw=False)
        except Exception as e:  # noqa: BLE001
            raise BadRequest("bad_request", f"not a msgpack message ({len(raw)} bytes): {e}") from e
        if not isinstance(request, dict) or not isinstance(request.get("endpoint"), str):
            raise BadRequest("bad_request", "expected a map with a string 'endpoint'")
        endpoint, data = request["endpoint"], request.get("data") or {}
        if not isinstance(data, dict):
            raise BadRequest("bad_request", "'data' must be a map")
        if endpoint == "spec":
            return {"protocol": PROTOCOL, "env": type(self.env).__name__, "suite": self.env.suite,
                    "tasks": self.env.tasks, "action_dim": self.env.action_dim, "control_hz": self.env.control_hz,
                    "horizon": self.env.horizon, "observation": self.env.spec_observation()}
        if endpoint == "ping":
            return {"ok": True}
        if endpoint == "reset":
            task, seed = data.get("task"), data.get("seed")
            if task not in self.env.tasks:
                raise BadRequest("unknown_task", f"task {task!r} is not one of {self.env.tasks}")
            if not isinstance(seed, int):
                raise BadRequest("bad_request", "reset: 'seed' must be an integer")
            poses = data.get("object_poses")
            if poses is not None:
                poses = array_from_wire(poses, "reset: 'object_poses'").astype(np.float64).ravel()
            obs, instruction = self.env.reset(task, seed, poses)
            self.started = True
            self.steps = 0
            return {"observation": to_wire(obs), "instruction": instruction}
        if endpoint == "step":
            if not self.started:
                raise BadRequest("no_episode", "step before reset")
            action = array_from_wire(data.get("action"), "step: 'action'")
            if action.shape != (self.env.action_dim,) or not np.all(np.isfinite(action)):
                raise BadRequest("bad_action", f"action must be {self.env.action_dim} finite values, got shape "
                                               f"{list(action.shape)}")
            if self.steps == self.fail_at_step:
                raise RuntimeError(f"injected env failure at step {self.steps} (--fail-at-step)")
            obs, reward, success, done = self.env.step(action)
            self.steps += 1
            return {"observation": to_wire(obs), "reward": reward, "success": bool(success), "done": bool(done)}
        if endpoint == "close":
            return {"ok": True}
        raise BadRequest("unknown_endpoint", f"unknown endpoint {endpoint!r} (spec, ping, reset, step, close)")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bind", required=True, help="ZeroMQ endpoint to bind (ipc://PATH or tcp://127.0.0.1:PORT)")
    ap.add_argument("--env", required=True, help="toy_reach | gym_aloha:<gym id>")
    ap.add_argument("--no-pixels", action="store_true",
                    help="gym_aloha: skip the camera renders (state-based policies; dynamics, reward, success unchanged)")
    ap.add_argument("--fail-at-step", type=int, default=None,
                    help="tests: answer the N-th step of every episode with an env_error")
    args = ap.parse_args()
    server = Server(make_env(args.env, not args.no_pixels), args.fail_at_step)
    sock = zmq.Context().socket(zmq.REP)
    sock.setsockopt(zmq.LINGER, 0)
    sock.bind(args.bind)
    while True:
        raw = sock.recv()
        try:
            reply = server.handle(raw)
        except BadRequest as e:
            reply = {"error": {"code": e.code, "message": str(e)}}
        except Exception as e:  # noqa: BLE001 - an env failure is reported, not fatal
            reply = {"error": {"code": "env_error", "message": f"{type(e).__name__}: {e}"}}
        sock.send(msgpack.packb(reply, use_bin_type=True))
        if reply.get("ok") and raw and msgpack.unpackb(raw, raw=False).get("endpoint") == "close":
            break
    sock.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
