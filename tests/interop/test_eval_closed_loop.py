"""Closed-loop evaluation through the CLI (issue 15): a state-based MlpPolicy trained briefly on
scripted-expert demos of lift_cube, evaluated by SimEvaluator in the built-in simulator.

Checked: rollouts are deterministic and identical for 1 or 2 workers and either sharding; the
summary's rates and Wilson intervals against scipy's binomtest; a crashed worker is reported with
its unfinished episodes and --resume completes the run to the same results; --resume refuses a
changed plan; videos decode with PyAV with one frame per step (plus the first); clear errors for
bad configs. The closed-loop success of a fully trained policy is a documented run (docs/eval.md),
not a test: it takes minutes.
"""
import json
import os
import subprocess

import av
import pytest
from scipy.stats import binomtest

from conftest import SOURCE_DIR

CONFIG = SOURCE_DIR / "configs" / "mlp" / "mlp_state_lift_cube.yaml"
TRIALS = 6


def run(cmd, check=True, env=None):
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, cwd=SOURCE_DIR,
                          env={**os.environ, **(env or {})})
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(map(str, cmd))} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return proc


@pytest.fixture(scope="module")
def artifact(fluxvla_bin, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("eval")
    datagen = tmp / "datagen.yaml"
    datagen.write_text(
        "datagen:\n"
        f"  tasks: [{SOURCE_DIR / 'configs' / 'sim' / 'tasks' / 'lift_cube.yaml'}]\n"
        "  episodes: 6\n  workers: 1\n  cameras: []\n  progress: false\n"
        f"  out: {tmp / 'demos'}\n")
    run([fluxvla_bin, "datagen", "sim", datagen])
    run([fluxvla_bin, "train", CONFIG, "--run-dir", tmp / "run", "--no-eval", "--set", f"dataset_root={tmp / 'demos'}",
         "--set", "train.max_steps=60", "--set", "train.checkpoint.every_steps=60", "--set", "train.log_every_steps=30"])
    return tmp / "run" / "artifact"


def evaluate(fluxvla_bin, artifact, out, *sets, extra=(), check=True, env=None):
    cmd = [fluxvla_bin, "eval", artifact, "--config", CONFIG, "--out", out, "--no-progress",
           "--set", f"eval.trials={TRIALS}", "--set", "eval.videos=0"]
    for s in sets:
        cmd += ["--set", s]
    return run(cmd + list(extra), check=check, env=env)


def outcomes(out):
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if k not in ("duration_s", "worker")} for r in rows]


@pytest.fixture(scope="module")
def reference(fluxvla_bin, artifact, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "eval"
    evaluate(fluxvla_bin, artifact, out, extra=["--workers", "1"])
    return out


def test_rollouts_are_identical_for_any_worker_count_and_sharding(fluxvla_bin, artifact, reference, tmp_path):
    ref = outcomes(reference)
    assert [r["index"] for r in ref] == list(range(TRIALS))
    assert [r["seed"] for r in ref] == [1000000 + k for k in range(TRIALS)]
    assert len({r["state_digest"] for r in ref}) == TRIALS  # the episodes really differ
    for workers, shard in [(2, "episode"), (2, "task"), (1, "episode")]:
        out = tmp_path / f"w{workers}-{shard}"
        evaluate(fluxvla_bin, artifact, out, f"eval.shard_by={shard}", extra=["--workers", str(workers)])
        assert outcomes(out) == ref, (workers, shard)
        workers_used = {json.loads(line)["worker"] for line in (out / "episodes.jsonl").read_text().splitlines()}
        assert workers_used == ({0, 1} if workers == 2 and shard == "episode" else {0})


def test_summary_counts_and_wilson_interval_match_scipy(reference):
    summary = json.loads((reference / "summary.json").read_text())
    rows = outcomes(reference)
    k = sum(r["success"] for r in rows)
    assert summary["status"] == "complete"
    assert summary["episodes"] == TRIALS and summary["successes"] == k
    ci = binomtest(k, TRIALS).proportion_ci(confidence_level=0.95, method="wilson")
    assert summary["wilson95"] == pytest.approx([ci.low, ci.high], abs=1e-9)
    tasks = json.loads((reference / "tasks.json").read_text())
    assert [t["task"] for t in tasks] == ["lift_cube"] and tasks[0]["successes"] == k
    assert summary["suites"]["spatial"]["episodes"] == TRIALS
    assert tasks[0]["mean_steps"] == pytest.approx(sum(r["steps"] for r in rows) / TRIALS)
    for r in rows:
        assert r["success"] == (r["failure"] == "")
        assert r["steps"] <= 120  # lift_cube's horizon
        assert r["chunks"] == -(-r["steps"] // 5)  # K = 5 actions per chunk (ceil)


def test_crashed_worker_is_reported_and_resume_completes(fluxvla_bin, artifact, reference, tmp_path):
    out = tmp_path / "crash"
    proc = evaluate(fluxvla_bin, artifact, out, extra=["--workers", "2"], check=False,
                    env={"FLUXVLA_EVAL_FAULT": "abort:3"})
    assert proc.returncode == 1, proc.stderr
    assert "worker 1 killed by signal 6" in proc.stderr
    assert "lift_cube#3, lift_cube#5" in proc.stderr and "--resume" in proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "incomplete" and summary["unfinished_episodes"] == 2
    assert [e["trial"] for e in summary["crashed"][0]["unfinished"]] == [3, 5]
    assert "aborting before episode 3" in summary["crashed"][0]["error"]
    assert summary["episodes"] == TRIALS - 2  # finished ones are kept, not dropped
    resumed = evaluate(fluxvla_bin, artifact, out, extra=["--workers", "2", "--resume"])
    assert "resuming: 4 of 6 episodes already recorded" in resumed.stderr
    assert outcomes(out) == outcomes(reference)
    assert json.loads((out / "summary.json").read_text())["status"] == "complete"


def test_resume_refuses_a_different_plan(fluxvla_bin, artifact, reference, tmp_path):
    out = tmp_path / "plan"
    evaluate(fluxvla_bin, artifact, out)
    proc = evaluate(fluxvla_bin, artifact, out, "eval.execute_steps=3", extra=["--resume"], check=False)
    assert proc.returncode != 0
    assert "different `execute_steps`" in proc.stderr and "plan.json" in proc.stderr


def test_videos_decode_with_one_frame_per_step(fluxvla_bin, artifact, tmp_path):
    out = tmp_path / "video"
    evaluate(fluxvla_bin, artifact, out, "eval.trials=2", extra=["--video", "1"])
    rows = outcomes(out)
    assert rows[0]["video"] == "videos/lift_cube/trial_000.mp4" and rows[1]["video"] == ""
    with av.open(str(out / rows[0]["video"])) as f:
        frames = [fr.to_ndarray(format="rgb24") for fr in f.decode(video=0)]
    assert len(frames) == rows[0]["steps"] + 1  # the reset state, then one per step
    assert frames[0].shape == (224, 224, 3) and frames[0].std() > 5  # a rendered scene, not a blank
    html = (out / "report.html").read_text()
    assert '<video src="videos/lift_cube/trial_000.mp4"' in html
    assert html.count('class="bar"') == 1


@pytest.mark.parametrize("sets, needles", [
    (["eval.execute_steps=50"], ["execute_steps 50 exceeds the policy's action horizon 10"]),
    (["eval.tasks=[lift_cub]"], ["no task config 'lift_cub'", "did you mean 'lift_cube'"]),
    (["eval.suite=nosuch", "eval.tasks=[]"], ["no task of suite 'nosuch'", "spatial"]),
    (["eval.trials=0"], ["trials: must be >= 1"]),
    (["eval.embodiment={env: gr2, policy: panda_eef}"], ["unknown embodiment convention 'gr2'"]),
    (["eval.embodiment={env: [{eef_pos: 3}], policy: panda_eef}"], ["part 'eef_rotvec'", "missing"]),
    (["eval.shard_by=random"], ["shard_by: 'random' is not episode | task"]),
    (["eval.trial=3"], ["trial"]),  # unknown key
])
def test_bad_configs_fail_clearly(fluxvla_bin, artifact, tmp_path, sets, needles):
    proc = evaluate(fluxvla_bin, artifact, tmp_path / "bad", *sets, check=False)
    assert proc.returncode != 0
    for n in needles:
        assert n in proc.stderr, proc.stderr


def test_policy_without_the_tasks_camera_is_refused(fluxvla_bin, artifact, tmp_path):
    # A camera policy evaluated on a task that lacks its camera names the camera.
    resolved = (artifact / "config.resolved.yaml").read_text()
    assert "observation.images" not in resolved  # this artifact is state-only: no camera needed
    proc = evaluate(fluxvla_bin, artifact, tmp_path / "cam", "eval.video_camera=nosuch", extra=["--video", "1"],
                    check=False)
    assert proc.returncode != 0 and "nosuch" in proc.stderr


# ---- the environment bridge (EnvBridgeEvaluator + tools/envbridge/envbridge_server.py) ----------

import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402

import msgpack  # noqa: E402
import numpy as np  # noqa: E402
import zmq  # noqa: E402

SERVER = SOURCE_DIR / "tools" / "envbridge" / "envbridge_server.py"


def bridge_sets(*extra):
    server = f'[{sys.executable}, {SERVER}, --bind, "{{endpoint}}", --env, toy_reach]'
    return ["eval.type=EnvBridgeEvaluator", f"eval.server={server}", "eval.tasks=[toy_reach]",
            "eval.startup_timeout_ms=30000", *extra]


def bridge_eval(fluxvla_bin, artifact, out, *sets, extra=(), check=True):
    cmd = [fluxvla_bin, "eval", artifact, "--config", CONFIG, "--out", out, "--no-progress",
           "--set", f"eval.trials={TRIALS}", "--set", "eval.videos=0"]
    for s in bridge_sets(*sets):
        cmd += ["--set", s]
    return run(cmd + list(extra), check=check)


def test_bridge_rollouts_are_deterministic_over_workers(fluxvla_bin, artifact, tmp_path):
    runs = []
    for workers in (1, 2):
        out = tmp_path / f"bridge{workers}"
        bridge_eval(fluxvla_bin, artifact, out, extra=["--workers", str(workers)])
        runs.append(outcomes(out))
        summary = json.loads((out / "summary.json").read_text())
        assert summary["evaluator"] == "EnvBridgeEvaluator" and summary["status"] == "complete"
        assert summary["suites"]["toy"]["episodes"] == TRIALS
    assert runs[0] == runs[1]
    assert len({r["state_digest"] for r in runs[0]}) == TRIALS
    for r in runs[0]:
        assert r["steps"] <= 60  # the toy env's horizon from its spec
        assert r["instruction"] == "reach the red cube"
        assert r["success"] == (r["failure"] == "")


def test_bridge_videos_come_from_the_observation_images(fluxvla_bin, artifact, tmp_path):
    out = tmp_path / "bridge-video"
    bridge_eval(fluxvla_bin, artifact, out, "eval.trials=1", extra=["--video", "1"])
    row = outcomes(out)[0]
    with av.open(str(out / row["video"])) as f:
        frames = [fr.to_ndarray(format="rgb24") for fr in f.decode(video=0)]
    assert len(frames) == row["steps"] + 1 and frames[0].shape == (96, 96, 3)


def test_bridge_errors_name_the_task_and_the_server(fluxvla_bin, artifact, tmp_path):
    proc = bridge_eval(fluxvla_bin, artifact, tmp_path / "b1", "eval.tasks=[toy_reac]", check=False)
    assert proc.returncode != 0
    assert "offers no task 'toy_reac'" in proc.stderr and "did you mean 'toy_reach'" in proc.stderr
    bad = '[/nonexistent/python, x, "{endpoint}"]'
    proc = bridge_eval(fluxvla_bin, artifact, tmp_path / "b2", f"eval.server={bad}", check=False)
    assert proc.returncode != 0 and "/nonexistent/python" in proc.stderr
    proc = bridge_eval(fluxvla_bin, artifact, tmp_path / "b3", "eval.server=[python, x]", check=False)
    assert proc.returncode != 0 and 'must contain "{endpoint}"' in proc.stderr


def fake_server(endpoint, replies):
    """A REP server answering each request with the next raw bytes of `replies`."""
    ctx = zmq.Context()
    sock = ctx.socket(zmq.REP)
    sock.bind(endpoint)

    def loop():
        for reply in replies:
            if not sock.poll(20000):
                break
            sock.recv()
            sock.send(reply)
        sock.close()
    t = threading.Thread(target=loop, daemon=True)
    t.start()
    return t


def test_malformed_replies_are_named_errors(fluxvla_bin, artifact, tmp_path):
    spec = msgpack.packb({"protocol": 1, "tasks": ["t"], "action_dim": 7, "control_hz": 20.0, "horizon": 5,
                          "observation": {}}, use_bin_type=True)
    cases = [
        ([b"\xc1garbage"], "malformed msgpack"),
        ([msgpack.packb([1, 2])], "expected a msgpack map"),
        ([msgpack.packb({"protocol": 2})], "protocol 2"),
        ([spec, spec, msgpack.packb({"observation": {"observation.state": {"__ndarray__": True, "data": b"xx"}}},
                                    use_bin_type=True)], "observation.state"),
        ([spec, spec, msgpack.packb({"error": {"code": "env_error", "message": "boom"}})], "env_error: boom"),
    ]
    for k, (replies, needle) in enumerate(cases):
        endpoint = f"ipc://{tmp_path}/fake{k}.sock"
        t = fake_server(endpoint, replies)
        proc = run([fluxvla_bin, "eval", artifact, "--config", CONFIG, "--out", tmp_path / f"m{k}", "--no-progress",
                    "--set", "eval.type=EnvBridgeEvaluator", "--set", f"eval.endpoint={endpoint}",
                    "--set", "eval.tasks=[t]", "--set", "eval.trials=1", "--set", "eval.workers=1",
                    "--set", "eval.videos=0", "--set", "eval.timeout_ms=5000",
                    "--set", "eval.startup_timeout_ms=5000"], check=False)
        assert proc.returncode != 0, needle
        assert needle in proc.stderr, (needle, proc.stderr[-2000:])
        assert endpoint in proc.stderr or "observation.state" in proc.stderr
        t.join(timeout=10)


def test_bridge_server_answers_malformed_requests_and_keeps_serving(tmp_path):
    endpoint = f"ipc://{tmp_path}/srv.sock"
    proc = subprocess.Popen([sys.executable, str(SERVER), "--bind", endpoint, "--env", "toy_reach"])
    sock = zmq.Context().socket(zmq.REQ)
    sock.setsockopt(zmq.RCVTIMEO, 20000)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(endpoint)

    def call(raw):
        sock.send(raw)
        return msgpack.unpackb(sock.recv(), raw=False)
    try:
        bad_npy = {"__ndarray__": True, "data": b"\x93NUMPY garbage"}
        for raw, code in [
            (b"\xc1\x00", "bad_request"),
            (msgpack.packb([1]), "bad_request"),
            (msgpack.packb({"endpoint": "fly"}), "unknown_endpoint"),
            (msgpack.packb({"endpoint": "step", "data": {"action": [0] * 7}}), "no_episode"),
            (msgpack.packb({"endpoint": "reset", "data": {"task": "nope", "seed": 1}}), "unknown_task"),
            (msgpack.packb({"endpoint": "reset", "data": {"task": "toy_reach", "seed": "x"}}), "bad_request"),
        ]:
            assert call(raw)["error"]["code"] == code, raw
        reply = call(msgpack.packb({"endpoint": "reset", "data": {"task": "toy_reach", "seed": 3}}))
        state = np.load(__import__("io").BytesIO(reply["observation"]["observation.state"]["data"]))
        assert state.shape == (8,) and state.dtype == np.float32
        for action, code in [(bad_npy, "bad_value"), ([0.0] * 7, "bad_value")]:
            assert call(msgpack.packb({"endpoint": "step", "data": {"action": action}},
                                      use_bin_type=True))["error"]["code"] == code
        buf = __import__("io").BytesIO()
        np.save(buf, np.zeros(6))
        wrong = {"__ndarray__": True, "data": buf.getvalue()}
        assert call(msgpack.packb({"endpoint": "step", "data": {"action": wrong}},
                                  use_bin_type=True))["error"]["code"] == "bad_action"
        assert call(msgpack.packb({"endpoint": "ping"}))["ok"] is True  # still serving
        assert call(msgpack.packb({"endpoint": "close"}))["ok"] is True
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()


def test_an_env_failure_ends_its_episode_not_the_evaluation(fluxvla_bin, artifact, tmp_path):
    server = f'[{sys.executable}, {SERVER}, --bind, "{{endpoint}}", --env, toy_reach, --fail-at-step, "3"]'
    out = tmp_path / "envfail"
    bridge_eval(fluxvla_bin, artifact, out, f"eval.server={server}", extra=["--workers", "2"])
    rows = outcomes(out)
    assert len(rows) == TRIALS
    for r in rows:
        assert not r["success"] and r["steps"] == 3
        assert r["failure"].startswith("env error at step 3") and "injected env failure" in r["failure"]
    assert json.loads((out / "summary.json").read_text())["status"] == "complete"


def test_a_mirrored_expert_needs_the_envs_physics_state(fluxvla_bin, tmp_path):
    cmd = [fluxvla_bin, "eval", "--config", CONFIG, "--out", tmp_path / "x", "--no-progress", "--set",
           "eval.trials=1", "--set", "eval.expert=lift_cube", "--set", "eval.workers=1"]
    for s in bridge_sets():
        cmd += ["--set", s]
    proc = run(cmd, check=False)
    assert proc.returncode != 0 and "reports no 'observation.privileged.qpos'" in proc.stderr, proc.stderr[-1500:]
    proc = run([fluxvla_bin, "eval", "--config", CONFIG, "--no-progress"], check=False)
    assert proc.returncode != 0 and "name an ARTIFACT, or set eval.expert" in proc.stderr


# ---- the same policy on the runtime (issue 16) -------------------------------------------------
RUNTIME_CONFIG = SOURCE_DIR / "configs" / "runtime" / "sim_lift_cube.yaml"


def test_delayed_asynchronous_rollouts_are_identical_for_any_worker_count(fluxvla_bin, artifact, tmp_path):
    sets = ["eval.inference_delay_steps=2", "eval.asynchronous=true", "eval.execute_steps=4"]
    evaluate(fluxvla_bin, artifact, tmp_path / "w1", *sets, extra=["--workers", "1"])
    evaluate(fluxvla_bin, artifact, tmp_path / "w2", *sets, extra=["--workers", "2"])
    one, two = outcomes(tmp_path / "w1"), outcomes(tmp_path / "w2")
    assert one == two
    assert all(r["stale_rows"] == 2 * r["chunks"] or r["stale_rows"] == 2 * (r["chunks"] - 1) for r in one)
    assert all(r["holds"] >= 2 for r in one)


def test_infer_runs_a_deployment_against_the_realtime_simulator(fluxvla_bin, artifact, tmp_path):
    run([fluxvla_bin, "infer", RUNTIME_CONFIG, "--artifact", artifact, "--duration", "3", "--out", tmp_path])
    p = json.loads((tmp_path / "profile.json").read_text())
    assert p["stop_reason"] == "duration"
    assert 55 <= p["ticks"] <= 62  # 3 s at 20 Hz
    assert p["stale_commands_executed"] == 0
    assert p["schedule"]["chunks"] >= 10 and p["schedule"]["executed"] > 40
    for stage in ("observe", "preprocess", "predict", "denormalize", "postprocess", "execute", "delay", "tick_jitter"):
        assert p["stages"][stage]["count"] > 0, stage
        assert p["stages"][stage]["p99_ms"] >= p["stages"][stage]["p50_ms"] >= 0, stage
    ticks = json.loads((tmp_path / "trajectory.json").read_text())
    assert len(ticks) == p["ticks"] - 1  # the last tick ends the run
    sent = [t for t in ticks if t["row"] >= 0]
    assert sent and all(len(t["command"]) == 7 and t["command"] == t["raw"] for t in sent)  # no post-processing
    import xml.etree.ElementTree as ET
    svg = ET.parse(tmp_path / "trajectory.svg").getroot()
    assert svg.tag.endswith("svg") and len(list(svg.iter("{http://www.w3.org/2000/svg}path"))) + len(
        list(svg.iter("{http://www.w3.org/2000/svg}polyline"))) >= 4


@pytest.mark.parametrize("sets,needles", [
    (["runtime.rtc.route=guidance_vjp"], ["runtime.rtc.route", "denoising loop"]),
    (["runtime.bogus=1"], ["runtime.bogus"]),
    (["runtime.execute_steps=99"], ["runtime.execute_steps", "horizon"]),
    (["operator.task=no_such_task"], ["operator.task", "no_such_task"]),
    (["operator.sim.camera_dropout=2"], ["operator.sim.camera_dropout"]),
])
def test_infer_bad_configs_fail_clearly(fluxvla_bin, artifact, tmp_path, sets, needles):
    cmd = [fluxvla_bin, "infer", RUNTIME_CONFIG, "--artifact", artifact, "--duration", "1", "--out", tmp_path]
    for s in sets:
        cmd += ["--set", s]
    proc = run(cmd, check=False)
    assert proc.returncode == 1, proc.stderr
    for n in needles:
        assert n in proc.stderr, proc.stderr
    assert not (tmp_path / "profile.json").exists()


def test_infer_stops_on_sensor_loss_when_configured(fluxvla_bin, artifact, tmp_path):
    run([fluxvla_bin, "infer", RUNTIME_CONFIG, "--artifact", artifact, "--duration", "20", "--out", tmp_path,
         "--set", "runtime.on_sensor_loss=stop", "--set", "operator.sim.dropout_from_s=1",
         "--set", "operator.sim.dropout_to_s=30"])
    p = json.loads((tmp_path / "profile.json").read_text())
    assert p["stop_reason"].startswith("sensor loss") and "observation.state" in p["stop_reason"]
    assert p["wall_s"] < 3
    assert p["stale_commands_executed"] == 0
