"""The environment bridge against a scene no one here wrote: gym-aloha 0.1.5's own
AlohaTransferCube-v0 (dm_control + MuJoCo 3.8.1, its own reward and success), served by
tools/envbridge/envbridge_server.py from its own venv (FLUXVLA_ENVBRIDGE_PYTHON; scripts/test's
envbridge stage creates build/venv-envbridge from tools/envbridge/requirements.txt).

- Our scripted bimanual expert's actions, recorded in our simulator, replayed open loop in
  gym-aloha's env from the same initial cube pose (set through gym-aloha's pose sampler): every
  episode reaches gym-aloha's success (reward 4) within a few steps of where ours did.
- A (briefly trained) state-based artifact acts closed loop in gym-aloha's env through
  EnvBridgeEvaluator: the run completes, is deterministic, and reports gym-aloha's rewards.
The closed-loop success rates of a fully trained policy in both simulators are in docs/eval.md.
"""
import glob
import io
import json
import os
import subprocess

import msgpack
import numpy as np
import pyarrow.parquet as pq
import pytest
import zmq

from conftest import SOURCE_DIR

PYTHON = os.environ.get("FLUXVLA_ENVBRIDGE_PYTHON")
SERVER = SOURCE_DIR / "tools" / "envbridge" / "envbridge_server.py"
TASK = SOURCE_DIR / "configs" / "sim" / "tasks" / "aloha_transfer_cube.yaml"
CONFIG = SOURCE_DIR / "configs" / "mlp" / "mlp_state_aloha_transfer_cube.yaml"

pytestmark = pytest.mark.skipif(not PYTHON, reason="FLUXVLA_ENVBRIDGE_PYTHON (a venv with gym-aloha) is not set")


def run(cmd, check=True):
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, cwd=SOURCE_DIR)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(map(str, cmd))} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return proc


@pytest.fixture(scope="module")
def demos(fluxvla_bin, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("aloha")
    cfg = tmp / "datagen.yaml"
    cfg.write_text(f"datagen:\n  tasks: [{TASK}]\n  episodes: 4\n  workers: 1\n  cameras: []\n"
                   f"  progress: false\n  out: {tmp / 'demos'}\n")
    run([fluxvla_bin, "datagen", "sim", cfg])
    return tmp / "demos"


def npy(a):
    buf = io.BytesIO()
    np.save(buf, np.asarray(a))
    return {"__ndarray__": True, "data": buf.getvalue()}


class Bridge:
    def __init__(self, endpoint):
        self.proc = subprocess.Popen([PYTHON, str(SERVER), "--bind", endpoint, "--env",
                                      "gym_aloha:AlohaTransferCube-v0", "--no-pixels"], stderr=subprocess.DEVNULL)
        self.sock = zmq.Context().socket(zmq.REQ)
        self.sock.setsockopt(zmq.RCVTIMEO, 120000)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.connect(endpoint)

    def call(self, endpoint, **data):
        self.sock.send(msgpack.packb({"endpoint": endpoint, "data": data}, use_bin_type=True))
        reply = msgpack.unpackb(self.sock.recv(), raw=False)
        assert "error" not in reply, reply
        return reply

    def close(self):
        self.call("close")
        assert self.proc.wait(timeout=30) == 0


def test_our_expert_replayed_in_gym_aloha_succeeds(demos, tmp_path):
    table = pq.read_table(glob.glob(str(demos / "data" / "*" / "*.parquet"))[0]).to_pydict()
    episode = np.array(table["episode_index"])
    actions = np.array(table["action"], np.float64)
    poses = np.array(table["observation.privileged.object_poses"], np.float32)
    states = np.array(table["observation.state"], np.float32)
    bridge = Bridge(f"ipc://{tmp_path}/aloha.sock")
    spec = bridge.call("spec")
    assert spec["action_dim"] == 14 and spec["tasks"] == ["AlohaTransferCube-v0"]
    try:
        for e in sorted(set(episode.tolist())):
            rows = np.where(episode == e)[0]
            reply = bridge.call("reset", task="AlohaTransferCube-v0", seed=e, object_poses=npy(poses[rows[0]]))
            obs = reply["observation"]
            start = np.load(io.BytesIO(obs["agent_pos"]["data"]))
            cube = np.load(io.BytesIO(obs["observation.privileged.object_poses"]["data"]))
            # Same start pose (gripper normalization differs by < 0.01) and the cube where ours was.
            assert np.abs(start - states[rows[0]]).max() < 0.02, e
            assert np.abs(cube[:3] - poses[rows[0]][:3]).max() < 0.01, e
            success_at = None
            for k, r in enumerate(rows):
                reply = bridge.call("step", action=npy(actions[r]))
                if reply["success"]:
                    success_at = k
                    break
            for k in range(len(rows), len(rows) + 10):  # ours succeeded at its last step; allow settling
                if success_at is not None:
                    break
                reply = bridge.call("step", action=npy(actions[rows[-1]]))
                success_at = k if reply["success"] else None
            assert success_at is not None, f"episode {e}: our expert's actions did not succeed in gym-aloha"
            assert reply["reward"] == 4
            assert abs(success_at - (len(rows) - 1)) <= 8, (e, success_at, len(rows))
    finally:
        bridge.close()


def test_a_trained_artifact_acts_in_gym_aloha_through_the_bridge(fluxvla_bin, demos, tmp_path):
    run([fluxvla_bin, "train", CONFIG, "--run-dir", tmp_path / "run", "--no-eval", "--set", f"dataset_root={demos}",
         "--set", "train.max_steps=40", "--set", "train.checkpoint.every_steps=40"])
    server = f'[{PYTHON}, {SERVER}, --bind, "{{endpoint}}", --env, "gym_aloha:AlohaTransferCube-v0", --no-pixels]'
    outs = []
    for k in range(2):
        out = tmp_path / f"eval{k}"
        run([fluxvla_bin, "eval", tmp_path / "run" / "artifact", "--config",
             SOURCE_DIR / "configs" / "eval" / "gym_aloha_transfer_cube.yaml", "--out", out, "--no-progress",
             "--set", f"eval.server={server}", "--set", "eval.trials=2", "--set", "eval.horizon=30",
             "--workers", str(k + 1)])
        outs.append([{k2: v for k2, v in json.loads(line).items() if k2 not in ("duration_s", "worker")}
                     for line in (out / "episodes.jsonl").read_text().splitlines()])
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "complete" and summary["evaluator"] == "EnvBridgeEvaluator"
    assert outs[0] == outs[1]  # deterministic, and the same over 1 and 2 workers (one server each)
    for r in outs[0]:
        assert r["steps"] == 30 or r["success"]
        assert 0 <= r["reward"] <= 4


def test_our_expert_closed_loop_in_gym_aloha(fluxvla_bin, tmp_path):
    # No artifact: eval.expert runs our scripted expert on a mirror of gym-aloha's physics.
    server = f'[{PYTHON}, {SERVER}, --bind, "{{endpoint}}", --env, "gym_aloha:AlohaTransferCube-v0", --no-pixels]'
    out = tmp_path / "expert"
    run([fluxvla_bin, "eval", "--config", SOURCE_DIR / "configs" / "eval" / "gym_aloha_transfer_cube.yaml", "--out",
         out, "--no-progress", "--set", f"eval.server={server}", "--set", "eval.expert=aloha_transfer_cube",
         "--set", "eval.trials=4", "--workers", "2"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["policy"].startswith("scripted expert of aloha_transfer_cube")
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert [r["success"] for r in rows] == [True] * 4, rows  # gym-aloha's own success (reward 4)
    assert all(r["reward"] == 4 and r["chunks"] == r["steps"] for r in rows)
