#!/usr/bin/env python3
"""Simulation benchmarks (issue 14): our sim layer against independent Python references, in one run.

  datagen  Scripted-expert dataset generation (`fluxvla datagen sim`, two 224x224 cameras, AV1)
           against a Python baseline doing the same work with the `mujoco` 4.0.0 Python package
           (from the `mujoco-core==4.0.0` wheel: the wheel whose libmujoco.so.4.0.0 our build
           links, so both sides run the same binary), mujoco.Renderer (MUJOCO_GL=egl), PyAV 18.1.1
           and pyarrow 26, plus physics-only, render-only and encoder-only comparisons and our
           datagen's 1- vs 2-worker scaling. JSON: bench/results/sim_datagen.json
           (--codec h264: the same with H.264 on both sides, bench/results/sim_datagen_h264.json).
  aloha    Control-step time of our AlohaTask env (bench/sim/sim_step_bench) against gym-aloha
           0.1.5's own `gym.make("gym_aloha/AlohaTransferCube-v0")` env.step on the same scene and
           camera, with and without rendering. JSON: bench/results/sim_aloha_step.json.

Setup (once): bash bench/sim/setup_venvs.sh  (build/venv-sim-py: requirements-sim-py.txt;
              build/venv-sim-bench: requirements-gym-aloha.txt; all == pinned)
Build:  flock /tmp/fluxvla-build.lock ninja -C build -j2 fluxvla sim_physics_bench sim_step_bench
        (one invocation, so the CLI and the bench tools link the same fluxvla::sim)
Run (bench/sim/README.md has the exact commands of the recorded results):
        flock /tmp/fluxvla-build.lock build/venv-sim-py/bin/python bench/sim/sim_bench.py datagen
        flock /tmp/fluxvla-build.lock build/venv-sim-py/bin/python bench/sim/sim_bench.py aloha
Options: --episodes N (datagen, default 4), --codec av1|h264, --steps N (aloha, default 50),
         --repeats R (default 2), --cpu C (the CPU pinned runs use, default 1), --lp-threads T
         (LP_NUM_THREADS for both sides, default 0: llvmpipe rasterizes on the calling thread),
         --plant-disagreement (perturbs the reference side's values before each value comparison
         — states, final qpos, rendered images — to show that those checks fail the run; the
         count checks are not perturbed), --keep (keep the work folder), --out FILE.

Timing. Every timed run is its own process, for both sides, started the same way; --repeats runs
per side alternate ABBA (even repeats ours first, odd repeats the reference first). Per run: the
side's own timer (ours: datagen_report.json's `seconds`, run_datagen from loading the task to the
renamed dataset; Python: from loading the scene to the last file written; both exclude process
start-up and imports), plus the process's wall and CPU seconds (getrusage of the child).
Reported: the median run with min-max; ratios of medians with the paired per-repeat range.
Threads: MuJoCo single-threaded on both sides; llvmpipe's rasterizer threads LP_NUM_THREADS (the
same value on both sides); the encoder asked for one thread on both sides (our datagen's
num_threads 1; PyAV codec_context.thread_count 1) — but SVT-AV1 keeps worker threads either way
(1.4.1 logs "logical cores available: 2", 4.3.0 "level of parallelism: 2"), so "1 thread" still
uses ~1.4 cores. Hence two modes:
  pinned    the process and all its threads confined to one CPU (sched_setaffinity): per-core
            throughput, the ratio of record (the goal is per core);
  unpinned  the scheduler's choice on the 2-core VM (labelled; frames per CPU-second beside it).

datagen: what the sides do (the JSON's `setup` says it per side)
  ours    `fluxvla datagen sim bench/sim/datagen_cube_on_plate.yaml --episodes N --workers 1`:
          task cube_on_plate, cameras agentview + robot/wrist at 224x224, 20 Hz, 25 physics steps
          of 2 ms per frame; per frame the expert (IK on a scratch mjData), env.step (ctrl, 25
          mj_step, mj_forward, goal predicates), two renders, state / joints / poses; per episode
          two mp4s (libsvtav1 crf 30 g 2 yuv420p; the datagen sets no preset, so SVT-AV1 1.4.1's
          default, 10, read from its log) and LeRobot statistics (exact quantiles); then the v3.0
          dataset (one data parquet, mp4s appended by stream copy, meta). The datagen schedules
          a margin: for N episodes it rolls out ceil(1.1 N) + 1 seeds (N = 4: 6) and renders and
          encodes every success, keeping the first N; so it does more work than it keeps
          (`rollouts`, `rollout_frames`). Dataset frames/s (what the CLI prints) is the figure of
          record; the per-rollout-frame rate is reported beside it.
  python  the same work without the expert: the scene exported by `fluxvla sim export` (MJCF,
          6 significant digits) loaded by mujoco.MjModel.from_xml_path; per episode the model
          fields our reset() sets (fixture placement, appearance) and the initial mjData state
          (mj_setState, mjSTATE_INTEGRATION) restored; per frame two renders, the same
          observation vectors computed from mjData, ctrl := the recorded servo targets of that
          frame, mj_step(nstep=25), mj_forward; per episode two PyAV mp4s with the same encoder
          options and preset (SVT-AV1 4.3.0 at preset 10) and LeRobot statistics (numpy, the
          same frame sample, np.quantile); then the data parquet with the same columns (pyarrow),
          tasks / episodes parquet, info.json, stats.json, and one mp4 per camera per episode
          (no stream-copy concatenation). Action, next.reward, next.success and task strings
          come from our dataset: the Python side has no expert / IK and evaluates no goal
          predicate. The ctrl sequence and the initial states come from `sim_physics_bench
          episodes` (the same expert rollouts, untimed, before the timed runs; checked equal to
          the dataset's joint states bit for bit), since a dataset holds joint positions, not
          the servo targets. It replays only the N kept episodes.
          Renderer settings matched to ours: offsamples 0, shadows / reflections / skybox off,
          readDepthMap mjDEPTH_ZERONEAR (mjr_defaultContext's; mujoco.Renderer sets ZEROFAR).
  Libraries that differ: ours encodes through Debian's FFmpeg 5.1 with SVT-AV1 1.4.1; PyAV
  bundles FFmpeg 8 with SVT-AV1 4.3.0. The encoder-only comparison (the same raw frames, the
  same options) measures that alone: at the same preset, at each library's default preset, and
  at PyAV's default (8) on both. Physics and rendering run the same libmujoco.so.4.0.0 and the
  same Mesa llvmpipe on both sides (ours: EGL surfaceless; Python: EGL device platform).

Agreement (each failure is recorded in the JSON; the run exits 1 after writing it). The
tolerances below the imports give the measured differences they were set from:
  - every ours run (1 and 2 workers, pinned or not) keeps the same seeds and frames as the replay
    source (the datagen is deterministic), and the replay source's observation.joint_state
    equals our dataset's bit for bit;
  - the Python dataset: pyarrow reads it with our row count, columns and episode lengths; each of
    its mp4s holds that episode's frames;
  - Python's joint_state / state / object poses within JOINT_TOLERANCE of our dataset's;
  - physics only: Python's final qpos after replaying every episode equals ours on the same MJCF
    exactly, and ours on the task's compiled model within PHYSICS_TOLERANCE;
  - render only: the same states rendered by both sides: pixel-identical on the same MJCF, within
    RENDER_TOLERANCE against our task's compiled model.

aloha: variants (camera 'top' at 640x480 unless said)
  gym_aloha_as_shipped      env.step as gym-aloha 0.1.5 ships it: dm_control Physics (MuJoCo
                            3.8.1, what its dependencies resolve to), task.before_step, 10
                            substeps, get_reward (a Python scan of contact names), and
                            get_observation, which renders three 640x480 cameras (top, angle,
                            front_close) and returns only top, with dm_control's defaults
                            (shadows, reflections, skybox on) and the scene's offsamples 4 (4x
                            MSAA); each render builds and frees an MjvScene.
  gym_aloha_top_only        the same, the angle / front_close renders skipped.
  gym_aloha_top_our_render  'top' only, with our settings (offsamples 0, shadow / reflection /
                            skybox off): like for like with ours_top.
  gym_aloha_no_render       the renders replaced by a preallocated blank image.
  ours_top                  AlohaTask env (registry-built): env.step + env.observe, our settings.
  ours_three_cameras        the same rendering top, angle and front_close (gym-aloha's camera work).
  ours_top_gym_render       'top' with dm_control's settings (shadows, reflections, 4x MSAA; the
                            ALOHA scene has no skybox): like for like with gym_aloha_top_only.
  ours_three_cameras_gym_render  the three cameras with dm_control's settings: like for like
                            with gym_aloha_as_shipped.
  ours_no_render            env.step + env.observe without cameras.
  Both sides hold the same fixed action (gym-aloha's START_ARM_POSE, grippers normalized with its
  own constants) for WARMUP + STEPS control steps from reset, pinned to one CPU; ms per control
  step = the median step of a run. Ratio of record: gym_aloha_top_our_render / ours_top (same
  camera, size and render settings); the others are labelled. What still differs: MuJoCo 3.8.1 vs
  4.0.0, dm_control's per-step Python and its contact-name reward vs our C++ predicates, the
  cube's start (gym-aloha's sample_box_pose vs our Rng, the same ranges).
  Agreement: our reset state (qpos, qvel, ctrl) copied into gym-aloha's physics renders the same
  'top' image (with our settings vs ours_top's first frame, with dm_control's vs
  ours_top_gym_render's), and after the same steps of the same action from that state the arm
  joints agree within ALOHA_QPOS_TOLERANCE.
"""
import argparse
import json
import math
import os
import pathlib
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[2]
TASK = REPO / "configs" / "sim" / "tasks" / "cube_on_plate.yaml"
DATAGEN_CONFIG = REPO / "bench" / "sim" / "datagen_cube_on_plate.yaml"
ALOHA_TASK = REPO / "configs" / "sim" / "tasks" / "aloha_transfer_cube.yaml"
CAMERAS = ["agentview", "robot/wrist"]  # model names; observation names drop the prefix
WIDTH = HEIGHT = 224
FPS, SUBSTEPS, CRF, GOP = 20, 25, 30, 2
ALOHA_WIDTH, ALOHA_HEIGHT = 640, 480

# Tolerances (see the docstring), each set from the difference measured on this VM (2026-12-17,
# every run of the datagen / aloha benchmarks so far).
# Python's replay on the exported MJCF vs our dataset, float32 values: measured up to 2.4e-7 for
# the joints (one float32 ulp at 2-4 rad: the ~3e-10 physics difference of the MJCF's rounding
# flips a rounding), 6.0e-8 for the state vector, 1.5e-8 for the object poses. Tolerance: 8 ulps
# at 4 rad; a wrong frame offset or a wrong ctrl moves them by >= 1e-3.
JOINT_TOLERANCE = 2e-6
# Final qpos after replaying every episode, Python vs ours: on the same MJCF model measured 0.0
# (the same libmujoco binary, the same operations: bit-identical); Python on the MJCF vs ours on the
# task's compiled model measured up to 3.5e-10 (the MJCF's 6 significant digits).
PHYSICS_SAME_MODEL_TOLERANCE = 0.0
PHYSICS_TOLERANCE = 1e-6
# Rendered frames of the same states (uint8 levels): on the same MJCF model measured 0 (every pixel
# equal; EGL device platform vs surfaceless, both llvmpipe); Python (MJCF) vs ours (task model):
# a few edge pixels flip (max 191 levels at up to 3.7e-6 of the pixels) from the MJCF's rounding.
RENDER_SAME_MODEL_TOLERANCE = {"max_abs": 1, "fraction_over_2_levels": 0.0}
RENDER_TOLERANCE = {"max_abs": 255, "fraction_over_2_levels": 1e-4}
# ALOHA: gym-aloha (MuJoCo 3.8.1, dm_control) vs ours (4.0.0) rendering the same state: measured 0
# with both render settings; arm qpos after the held action from the same state: 3.3e-8.
ALOHA_RENDER_TOLERANCE = {"max_abs": 1, "fraction_over_2_levels": 0.0}
ALOHA_QPOS_TOLERANCE = 1e-6


# ---------------------------------------------------------------------------------------------
# Shared helpers
# ---------------------------------------------------------------------------------------------

def run_process(cmd, env=None, cwd=REPO, check=True, cpu=None):
    """Runs cmd (pinned to CPU `cpu` with all its threads when given); returns wall seconds, CPU
    seconds (user + sys of the child and its waited-for children, from getrusage) and stdout."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    pin = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
    t0 = time.perf_counter()
    p = subprocess.run([str(c) for c in cmd], env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                       text=True, preexec_fn=pin)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if check and p.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} exited {p.returncode}:\n{p.stderr[-4000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "stdout": p.stdout, "stderr": p.stderr, "rc": p.returncode}


def last_json(text):
    return json.loads(text.strip().splitlines()[-1])


def summary(values):
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "runs": list(values)}


def ratio(num, den):
    """Ratio of medians with the paired per-repeat range (num[i] / den[i])."""
    pairs = [a / b for a, b in zip(num, den)]
    return {"ratio_of_medians": statistics.median(num) / statistics.median(den), "per_repeat_min": min(pairs),
            "per_repeat_max": max(pairs)}


def abba(repeats, sides):
    """Run order: even repeats in `sides` order, odd repeats reversed."""
    order = []
    for r in range(repeats):
        order += [(r, s) for s in (sides if r % 2 == 0 else list(reversed(sides)))]
    return order


def machine(lp_threads):
    return {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
            "python": platform.python_version(), "load_average_at_start": list(os.getloadavg()),
            "LP_NUM_THREADS": lp_threads}


def side_env(lp_threads):
    env = dict(os.environ)
    env["LP_NUM_THREADS"] = str(lp_threads)
    env["MUJOCO_GL"] = "egl"
    env["PYOPENGL_PLATFORM"] = "egl"
    env["SVT_LOG"] = "1"  # quiet SVT-AV1 on both sides (ours sets it too)
    return env


def image_difference(a, b):
    d = np.abs(a.astype(np.int16) - b.astype(np.int16))
    return {"max_abs": int(d.max()), "mean_abs": float(d.mean()),
            "fraction_over_2_levels": float((d.max(axis=-1) > 2).mean())}


def within(diff, tol):
    return diff["max_abs"] <= tol["max_abs"] and diff["fraction_over_2_levels"] <= tol["fraction_over_2_levels"]


class Checks:
    def __init__(self):
        self.items = []

    def add(self, name, ok, **detail):
        self.items.append({"check": name, "ok": bool(ok), **detail})
        print(f"  [{'ok' if ok else 'FAIL'}] {name} {json.dumps(detail, default=float)[:300]}", flush=True)

    @property
    def ok(self):
        return all(i["ok"] for i in self.items)


# ---------------------------------------------------------------------------------------------
# Python side (runs in build/venv-sim-py: mujoco 4.0.0, PyAV, pyarrow)
# ---------------------------------------------------------------------------------------------

def make_renderer(mujoco, m, width, height):
    """mujoco.Renderer with our CameraRenderer's settings."""
    m.vis.quality.offsamples = 0
    m.vis.global_.offwidth = max(m.vis.global_.offwidth, width)
    m.vis.global_.offheight = max(m.vis.global_.offheight, height)
    r = mujoco.Renderer(m, height, width)
    for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX):
        r.scene.flags[flag] = 0
    r._mjr_context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZERONEAR  # mjr_defaultContext's (ours)
    return r


def load_episode(root, seed):
    d = pathlib.Path(root) / f"seed_{seed}"
    return {k: np.load(d / f"{k}.npy") for k in
            ("body_pos", "body_quat", "cam_pos", "geom_rgba", "light_diffuse", "states", "ctrl")}


def restore_model(m, ep):
    m.body_pos[:] = ep["body_pos"]
    m.body_quat[:] = ep["body_quat"]
    m.cam_pos[:] = ep["cam_pos"]
    m.geom_rgba[:] = ep["geom_rgba"]
    m.light_diffuse[:] = ep["light_diffuse"]


def sample_indices(n):
    num = n if n < 100 else max(100, min(int(n ** 0.75), 10000))
    return [0] if num == 1 else [int(round(i * (n - 1) / (num - 1))) for i in range(num)]


QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}


def feature_stats(x):
    x = np.asarray(x, dtype=np.float64).reshape(len(x), -1)
    s = {"min": x.min(0), "max": x.max(0), "mean": x.mean(0), "std": x.std(0), "count": np.array([len(x)])}
    for name, q in zip(QUANTILES, np.quantile(x, list(QUANTILES.values()), axis=0)):
        s[name] = q
    return s


def camera_stats(frames):
    sample = frames[sample_indices(len(frames))].reshape(-1, 3).astype(np.float64) / 255.0
    s = feature_stats(sample)
    s = {k: (v.reshape(3, 1, 1) if k != "count" else np.array([len(sample_indices(len(frames)))])) for k, v in s.items()}
    return s


def aggregate_stats(per_episode):
    out = {}
    for key in per_episode[0]:
        counts = np.array([float(e[key]["count"][0]) for e in per_episode])
        w = counts / counts.sum()
        means = np.stack([e[key]["mean"] for e in per_episode])
        var = np.stack([e[key]["std"] ** 2 for e in per_episode])
        mean = np.tensordot(w, means, axes=1)
        agg = {"min": np.min(np.stack([e[key]["min"] for e in per_episode]), 0),
               "max": np.max(np.stack([e[key]["max"] for e in per_episode]), 0), "mean": mean,
               "std": np.sqrt(np.tensordot(w, var + (means - mean) ** 2, axes=1)), "count": np.array([counts.sum()])}
        for q in QUANTILES:
            agg[q] = np.tensordot(w, np.stack([e[key][q] for e in per_episode]), axes=1)
        out[key] = {k: v.tolist() for k, v in agg.items()}
    return out


def encode_mp4(av, path, frames, codec, crf, gop, fps, preset):
    """PyAV with our encoder's settings: yuv420p, crf, g, one thread requested; `preset` "default"
    leaves the encoder's own (PyAV's SVT-AV1 4.3.0: 8; x264: medium)."""
    name = {"av1": "libsvtav1", "h264": "libx264"}[codec]
    options = {"crf": str(crf)}
    if preset != "default":
        options["preset"] = str(preset)
    with av.open(str(path), "w", format="mp4") as c:
        s = c.add_stream(name, rate=fps, options=options)
        s.width, s.height, s.pix_fmt = frames.shape[2], frames.shape[1], "yuv420p"
        s.codec_context.gop_size = gop
        s.codec_context.thread_count = 1
        for f in frames:
            for p in s.encode(av.VideoFrame.from_ndarray(f, format="rgb24")):
                c.mux(p)
        for p in s.encode():
            c.mux(p)


def py_datagen(args):
    """The Python baseline's dataset generation (timed from loading the scene)."""
    import av
    import mujoco
    import pyarrow as pa
    import pyarrow.parquet as pq
    replay = json.loads((pathlib.Path(args.replay) / "replay.json").read_text())
    episodes = [load_episode(args.replay, s) for s in replay["seeds"]]  # inputs, read before the timer
    recorded = [{k: np.load(pathlib.Path(args.replay) / f"seed_{s}" / f"{k}.npy") for k in ("action", "reward", "success")}
                for s in replay["seeds"]]
    cameras = args.cameras.split(",")
    names = [c.rsplit("/", 1)[-1] for c in cameras]
    phases = dict.fromkeys(["load", "physics", "render", "observe", "encode", "stats", "write"], 0.0)
    t_start = time.perf_counter()
    SIG = mujoco.mjtState.mjSTATE_INTEGRATION
    m = mujoco.MjModel.from_xml_path(args.xml)
    d = mujoco.MjData(m)
    r = make_renderer(mujoco, m, args.width, args.height)
    cam_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, c) for c in cameras]
    grip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "robot/grip")
    jadr = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"robot/joint{i + 1}")] for i in range(7)]
    fadr = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"robot/finger_{s}")] for s in ("left", "right")]
    objects = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, o) for o in replay["objects"]]
    slots = replay["object_slots"]
    out = pathlib.Path(args.out)
    quat, rv = np.zeros(4), np.zeros(3)
    columns = {k: [] for k in ("observation.state", "observation.joint_state", "observation.privileged.object_poses",
                               "action", "next.reward", "next.success", "timestamp", "frame_index", "episode_index",
                               "index", "task_index")}
    episode_rows, episode_stats = [], []
    index = 0
    phases["load"] = time.perf_counter() - t_start
    for e, (ep, rec) in enumerate(zip(episodes, recorded)):
        n = len(ep["ctrl"])
        restore_model(m, ep)
        mujoco.mj_setState(m, d, ep["states"][0], SIG)
        mujoco.mj_forward(m, d)
        frames = [np.empty((n, args.height, args.width, 3), np.uint8) for _ in cameras]
        state = np.empty((n, 8), np.float32)
        joints = np.empty((n, 9), np.float32)
        poses = np.zeros((n, 7 * slots), np.float32)
        for t in range(n):
            t0 = time.perf_counter()
            for k, cid in enumerate(cam_ids):
                r.update_scene(d, cid)
                r.render(out=frames[k][t])
            t1 = time.perf_counter()
            mujoco.mju_mat2Quat(quat, d.site_xmat[grip])
            mujoco.mju_normalize4(quat)
            if quat[0] < 0:
                quat *= -1
            mujoco.mju_quat2Vel(rv, quat, 1.0)
            state[t, :3], state[t, 3:6] = d.site_xpos[grip], rv
            state[t, 6:8] = d.qpos[fadr]
            joints[t, :7], joints[t, 7:] = d.qpos[jadr], d.qpos[fadr]
            for k, b in enumerate(objects):
                poses[t, 7 * k:7 * k + 3], poses[t, 7 * k + 3:7 * k + 7] = d.xpos[b], d.xquat[b]
            t2 = time.perf_counter()
            d.ctrl[:] = ep["ctrl"][t]
            mujoco.mj_step(m, d, SUBSTEPS)
            mujoco.mj_forward(m, d)
            t3 = time.perf_counter()
            phases["render"] += t1 - t0
            phases["observe"] += t2 - t1
            phases["physics"] += t3 - t2
        t0 = time.perf_counter()
        videos = {}
        for name, f in zip(names, frames):
            path = out / "videos" / "chunk-000" / f"observation.images.{name}" / f"episode_{e:06d}.mp4"
            path.parent.mkdir(parents=True, exist_ok=True)
            encode_mp4(av, path, f, args.codec, args.crf, GOP, FPS, args.preset)
            videos[name] = str(path.relative_to(out))
        t1 = time.perf_counter()
        task_index = replay["task_index"][e]
        cols = {"observation.state": state, "observation.joint_state": joints,
                "observation.privileged.object_poses": poses, "action": rec["action"],
                "next.reward": rec["reward"].reshape(n), "next.success": rec["success"].reshape(n),
                "timestamp": (np.arange(n) / FPS).astype(np.float32), "frame_index": np.arange(n),
                "episode_index": np.full(n, e), "index": np.arange(index, index + n), "task_index": np.full(n, task_index)}
        stats = {f"observation.images.{name}": camera_stats(f) for name, f in zip(names, frames)}
        stats.update({k: feature_stats(v) for k, v in cols.items()})
        episode_stats.append(stats)
        for k, v in cols.items():
            columns[k].append(v)
        episode_rows.append({"episode_index": e, "tasks": [replay["tasks"][task_index]], "length": n,
                             "dataset_from_index": index, "dataset_to_index": index + n, "videos": videos})
        index += n
        phases["encode"] += t1 - t0
        phases["stats"] += time.perf_counter() - t1
    t0 = time.perf_counter()
    vec = pa.list_(pa.float32())
    table = pa.table({
        **{k: pa.array(list(np.concatenate(columns[k])), type=vec) for k in
           ("observation.state", "observation.joint_state", "observation.privileged.object_poses", "action")},
        "next.reward": pa.array(np.concatenate(columns["next.reward"]).astype(np.float32)),
        "next.success": pa.array(np.concatenate(columns["next.success"]).astype(bool)),
        "timestamp": pa.array(np.concatenate(columns["timestamp"])),
        **{k: pa.array(np.concatenate(columns[k]).astype(np.int64)) for k in
           ("frame_index", "episode_index", "index", "task_index")}})
    (out / "data" / "chunk-000").mkdir(parents=True, exist_ok=True)
    pq.write_table(table, out / "data" / "chunk-000" / "file-000.parquet")
    (out / "meta" / "episodes" / "chunk-000").mkdir(parents=True, exist_ok=True)
    ep_cols = {"episode_index": [r["episode_index"] for r in episode_rows], "tasks": [r["tasks"] for r in episode_rows],
               "length": [r["length"] for r in episode_rows],
               "dataset_from_index": [r["dataset_from_index"] for r in episode_rows],
               "dataset_to_index": [r["dataset_to_index"] for r in episode_rows]}
    for name in names:
        ep_cols[f"videos/observation.images.{name}/path"] = [r["videos"][name] for r in episode_rows]
    for key in episode_stats[0]:
        for stat in episode_stats[0][key]:
            ep_cols[f"stats/{key}/{stat}"] = [np.asarray(s[key][stat], np.float64).reshape(-1).tolist() for s in episode_stats]
    pq.write_table(pa.table(ep_cols), out / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    pq.write_table(pa.table({"task": replay["tasks"], "task_index": list(range(len(replay["tasks"])))}),
                   out / "meta" / "tasks.parquet")
    (out / "meta" / "stats.json").write_text(json.dumps(aggregate_stats(episode_stats)))
    features = {f"observation.images.{n}": {"dtype": "video", "shape": [args.height, args.width, 3],
                                             "names": ["height", "width", "channels"]} for n in names}
    for k in ("observation.state", "observation.joint_state", "observation.privileged.object_poses", "action"):
        features[k] = {"dtype": "float32", "shape": [int(np.concatenate(columns[k]).shape[1])]}
    features.update({"next.reward": {"dtype": "float32", "shape": [1]}, "next.success": {"dtype": "bool", "shape": [1]},
                     "timestamp": {"dtype": "float32", "shape": [1]},
                     **{k: {"dtype": "int64", "shape": [1]} for k in ("frame_index", "episode_index", "index", "task_index")}})
    info = {"codebase_version": "v3.0", "robot_type": "fluxvla_panda_primitive", "fps": FPS,
            "total_episodes": len(episode_rows), "total_frames": index, "total_tasks": len(replay["tasks"]),
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": "videos/chunk-000/{video_key}/episode_{episode_index:06d}.mp4 (one per camera per episode)",
            "features": features, "generator": "bench/sim/sim_bench.py python baseline"}
    (out / "meta" / "info.json").write_text(json.dumps(info, indent=1))
    phases["write"] = time.perf_counter() - t0
    seconds = time.perf_counter() - t_start
    print(json.dumps({"frames": index, "episodes": len(episode_rows), "seconds": seconds, "frames_per_s": index / seconds,
                      "phases_s": phases, "mujoco": mujoco.__version__, "av": av.__version__,
                      "libavcodec": ".".join(map(str, av.library_versions["libavcodec"]))}))


def py_physics(args):
    import mujoco
    SIG = mujoco.mjtState.mjSTATE_INTEGRATION
    m = mujoco.MjModel.from_xml_path(args.xml)
    d = mujoco.MjData(m)
    seeds = [int(s) for s in args.seeds.split(",")]
    eps = [load_episode(args.replay, s) for s in seeds]
    seconds_runs, final = [], {}
    steps = 0
    for rep in range(args.repeats):
        seconds, steps = 0.0, 0
        for seed, ep in zip(seeds, eps):
            restore_model(m, ep)
            ctrl = ep["ctrl"]
            t0 = time.perf_counter()
            mujoco.mj_setState(m, d, ep["states"][0], SIG)
            if args.variant == "nstep":
                for c in ctrl:
                    d.ctrl[:] = c
                    mujoco.mj_step(m, d, SUBSTEPS)
            else:
                for c in ctrl:
                    d.ctrl[:] = c
                    for _ in range(SUBSTEPS):
                        mujoco.mj_step(m, d)
            seconds += time.perf_counter() - t0
            steps += len(ctrl) * SUBSTEPS
            if rep == 0:
                final[seed] = d.qpos.copy()
        seconds_runs.append(seconds)
    for seed, q in final.items():
        np.save(pathlib.Path(args.replay) / f"seed_{seed}" / f"final_qpos_py_{args.variant}.npy", q)
    print(json.dumps({"steps": steps, "seconds": seconds_runs, "steps_per_s": [steps / s for s in seconds_runs]}))


def py_render(args):
    import mujoco
    SIG = mujoco.mjtState.mjSTATE_INTEGRATION
    m = mujoco.MjModel.from_xml_path(args.xml)
    d = mujoco.MjData(m)
    r = make_renderer(mujoco, m, args.width, args.height)
    cameras = args.cameras.split(",")
    cam_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, c) for c in cameras]
    frame = np.empty((args.height, args.width, 3), np.uint8)
    seconds, images = 0.0, 0
    for seed in [int(s) for s in args.seeds.split(",")]:
        ep = load_episode(args.replay, seed)
        restore_model(m, ep)
        dumps = [[] for _ in cameras]
        for t, st in enumerate(ep["states"]):
            mujoco.mj_setState(m, d, st, SIG)
            mujoco.mj_forward(m, d)
            for k, cid in enumerate(cam_ids):
                t0 = time.perf_counter()
                r.update_scene(d, cid)
                r.render(out=frame)
                seconds += time.perf_counter() - t0
                images += 1
                if t % args.dump_every == 0:
                    dumps[k].append(frame.copy())
        for c, dump in zip(cameras, dumps):
            np.save(pathlib.Path(args.replay) / f"seed_{seed}" / f"render_py_{c.replace('/', '_')}.npy", np.stack(dump))
    import OpenGL.GL as gl
    print(json.dumps({"images": images, "seconds": seconds, "ms_per_image": 1000 * seconds / images,
                      "gl_renderer": gl.glGetString(gl.GL_RENDERER).decode()}))


def py_encode(args):
    import av
    frames = np.load(args.frames)
    secs = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        encode_mp4(av, args.out, frames, args.codec, args.crf, GOP, FPS, args.preset)
        secs.append(time.perf_counter() - t0)
    print(json.dumps({"frames": len(frames), "seconds": secs, "preset": args.preset,
                      "encoder": {"av1": "libsvtav1", "h264": "libx264"}[args.codec]}))


# ---------------------------------------------------------------------------------------------
# datagen orchestration (runs in build/venv-sim-py)
# ---------------------------------------------------------------------------------------------

def decode_frames(path):
    import av
    with av.open(str(path)) as c:
        return np.stack([f.to_ndarray(format="rgb24") for f in c.decode(video=0)])


def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float("inf") if mse == 0 else 10 * math.log10(255.0 ** 2 / mse)


def ours_effective_preset(tool, env, frames_npy, codec, work):
    """The preset our datagen ends up with (it sets none): SVT-AV1 prints it at log level 3."""
    if codec != "av1":
        return "default"
    e = dict(env, SVT_LOG="3")
    p = run_process([tool, "encode", frames_npy, work / "preset_probe.mp4", codec, CRF, "default", 1], env=e)
    for line in p["stderr"].splitlines():
        if "preset / tune" in line:
            return line.split(":")[-1].split("/")[0].strip()
    raise RuntimeError("could not read SVT-AV1's preset from its log:\n" + p["stderr"][-2000:])


def bench_datagen(args):
    import pyarrow.parquet as pq
    import av
    build = pathlib.Path(args.build_dir)
    fluxvla = build / "apps" / "fluxvla" / "fluxvla"
    tool = build / "bench" / "sim" / "sim_physics_bench"
    py = sys.executable
    me = pathlib.Path(__file__).resolve()
    env = side_env(args.lp_threads)
    cpu = args.cpu
    checks = Checks()
    work = pathlib.Path(tempfile.mkdtemp(prefix="sim_bench_"))
    print(f"work folder {work}", flush=True)
    result = {"benchmark": "sim datagen: fluxvla datagen sim vs a Python mujoco + PyAV + pyarrow baseline",
              "command": " ".join(["bench/sim/sim_bench.py"] + sys.argv[1:]), "machine": machine(args.lp_threads),
              "task": "cube_on_plate", "cameras": CAMERAS, "image_size": [HEIGHT, WIDTH], "fps": FPS,
              "physics_steps_per_frame": SUBSTEPS, "timestep_s": 0.002, "codec": args.codec, "crf": CRF, "gop": GOP,
              "episodes": args.episodes, "pinned_cpu": cpu}
    try:
        # ---- setup (untimed): scene, the expert's rollouts (replay source), the seeds datagen keeps
        xml = work / "scene.xml"
        run_process([fluxvla, "sim", "export", TASK, "--out", xml], env=env)
        candidates = list(range(math.ceil(args.episodes * 1.1) + 1))  # the datagen's first batch
        replay = work / "replay"
        dump = last_json(run_process([tool, "episodes", TASK, replay, WIDTH, HEIGHT, "-", *candidates], env=env)["stdout"])
        kept = [e["seed"] for e in dump["episodes"] if e["success"]][:args.episodes]
        if len(kept) < args.episodes:
            raise RuntimeError(f"only {len(kept)} of {len(candidates)} seeds succeed: the datagen would schedule more")
        steps_of = {e["seed"]: e["steps"] for e in dump["episodes"]}
        expected_frames = sum(steps_of[s] for s in kept)
        rollout_frames = sum(e["steps"] for e in dump["episodes"])
        seeds_arg = ",".join(map(str, kept))
        # Raw frames of one episode for the encoder comparison and the preset probe.
        run_process([tool, "render", TASK, replay, WIDTH, HEIGHT, 1, CAMERAS[0], "task", kept[0]], env=env)
        frames_npy = work / "encode_frames.npy"
        shutil.copy(replay / f"seed_{kept[0]}" / f"render_{CAMERAS[0]}.npy", frames_npy)
        preset = ours_effective_preset(tool, env, frames_npy, args.codec, work)
        result["encoder_preset"] = {"ours": f"{preset} (none set by the datagen: the encoder's default, read from its log)",
                                    "python": f"{preset} (set to ours')"}

        def ours_datagen(out, workers, pin):
            cmd = [fluxvla, "datagen", "sim", DATAGEN_CONFIG, "--episodes", args.episodes, "--workers", workers,
                   "--out", out, "--set", f"datagen.codec={args.codec}"]
            p = run_process(cmd, env=env, cpu=pin)
            rep = json.loads((pathlib.Path(out) / "meta" / "datagen_report.json").read_text())
            return {"wall_s": p["wall_s"], "cpu_s": p["cpu_s"], "seconds": rep["seconds"], "frames": rep["frames"],
                    "kept_seeds": rep["tasks"][0]["kept_seeds"], "attempts": rep["tasks"][0]["attempts"], "out": out,
                    "workers": workers}

        def py_datagen_run(out, pin):
            cmd = [py, me, "_py-datagen", "--xml", xml, "--replay", replay, "--out", out, "--cameras", ",".join(CAMERAS),
                   "--width", WIDTH, "--height", HEIGHT, "--codec", args.codec, "--crf", CRF, "--preset", preset]
            p = run_process(cmd, env=env, cpu=pin)
            rep = last_json(p["stdout"])
            return {"wall_s": p["wall_s"], "cpu_s": p["cpu_s"], "seconds": rep["seconds"], "frames": rep["frames"],
                    "phases_s": rep["phases_s"], "out": out, "libs": {k: rep[k] for k in ("mujoco", "av", "libavcodec")}}

        # ---- datagen, per core (pinned, the ratio of record) and per process (unpinned), ABBA. The
        # first run is ours: its dataset gives the Python side its recorded columns (action, ...).
        runs = {f"{side}_{mode}": [] for side in ("ours", "python") for mode in ("pinned", "unpinned")}
        first = None
        for mode, pin in (("pinned", cpu), ("unpinned", None)):
            for r, side in abba(args.repeats, ["ours", "python"]):
                out = work / f"ds_{side}_{mode}_{r}"
                print(f"datagen {mode} run {r} {side}", flush=True)
                runs[f"{side}_{mode}"].append(ours_datagen(out, 1, pin) if side == "ours" else py_datagen_run(out, pin))
                if first is None:
                    first = runs["ours_pinned"][0]
                    prepare_replay(first["out"], replay, kept)
        scaling = []
        for r in range(args.repeats):
            print(f"datagen 2 workers run {r}", flush=True)
            scaling.append(ours_datagen(work / f"ds_ours2_{r}", 2, None))

        # ---- datagen agreement
        ref = pq.read_table(first["out"] / "data" / "chunk-000" / "file-000.parquet")
        ref_ep = ref.column("episode_index").to_numpy()
        ref_lengths = np.bincount(ref_ep).tolist()
        for run in runs["ours_pinned"] + runs["ours_unpinned"] + scaling:
            checks.add(f"ours datagen ({run['workers']} worker(s)) rolls out the replay source's seeds, keeps its seeds "
                       "and frames", run["kept_seeds"] == kept and run["frames"] == expected_frames
                       and run["attempts"] == len(candidates), kept_seeds=run["kept_seeds"], frames=run["frames"],
                       attempts=run["attempts"], expected_seeds=kept, expected_frames=expected_frames,
                       expected_attempts=len(candidates))
        ref_js = np.stack(ref.column("observation.joint_state").to_numpy(zero_copy_only=False)).astype(np.float32)
        source_js = np.concatenate([np.load(replay / f"seed_{s}" / "joint_state.npy") for s in kept])
        checks.add("replay source's joint_state equals our dataset's (bit for bit)", np.array_equal(source_js, ref_js))
        state_diffs = []
        for run in runs["python_pinned"] + runs["python_unpinned"]:
            out = run["out"]
            t = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
            lengths = np.bincount(t.column("episode_index").to_numpy()).tolist()
            checks.add("python dataset: pyarrow reads it; same rows, columns and episode lengths as ours",
                       t.num_rows == ref.num_rows and lengths == ref_lengths and t.schema.names == ref.schema.names,
                       rows=t.num_rows, ours_rows=ref.num_rows, columns_equal=t.schema.names == ref.schema.names)
            bad = []
            for e, n in enumerate(ref_lengths):
                for c in CAMERAS:
                    name = c.rsplit("/", 1)[-1]
                    f = out / "videos" / "chunk-000" / f"observation.images.{name}" / f"episode_{e:06d}.mp4"
                    with av.open(str(f)) as cont:
                        k = sum(1 for pkt in cont.demux(video=0) if pkt.size > 0)
                    if k != n:
                        bad.append([f.name, name, k, n])
            checks.add("python mp4s hold each episode's frames", not bad, mismatches=bad[:5])
            diffs = {}
            for key in ("observation.joint_state", "observation.state", "observation.privileged.object_poses"):
                a = np.stack(t.column(key).to_numpy(zero_copy_only=False)).astype(np.float32)
                b = np.stack(ref.column(key).to_numpy(zero_copy_only=False)).astype(np.float32)
                if args.plant_disagreement:
                    a[len(a) // 2, 0] += 0.01
                diffs[key] = float(np.abs(a - b).max())
            state_diffs.append(diffs)
            checks.add("python replay's state vectors vs our dataset", max(diffs.values()) <= JOINT_TOLERANCE,
                       max_abs=diffs, tolerance=JOINT_TOLERANCE)

        # ---- physics only (pinned), ABBA
        phys = {"ours": [], "python_nstep": [], "python_loop": []}
        for r, side in abba(args.repeats, ["ours", "python_nstep", "python_loop"]):
            if side == "ours":
                p = run_process([tool, "physics", TASK, xml, replay, 3, *kept], env=env, cpu=cpu)
            else:
                p = run_process([py, me, "_py-physics", "--xml", xml, "--replay", replay, "--seeds", seeds_arg,
                                 "--repeats", 3, "--variant", side.split("_")[1]], env=env, cpu=cpu)
            j = last_json(p["stdout"])
            phys[side].append({"steps": j["steps"], "steps_per_s": max(j["steps_per_s"]), "steps_per_s_runs": j["steps_per_s"]})
        q_task = np.concatenate([np.load(replay / f"seed_{s}" / "final_qpos_task.npy") for s in kept])
        q_xml = np.concatenate([np.load(replay / f"seed_{s}" / "final_qpos_xml.npy") for s in kept])
        physics_diffs = {}
        for variant in ("nstep", "loop"):
            q_py = np.concatenate([np.load(replay / f"seed_{s}" / f"final_qpos_py_{variant}.npy") for s in kept])
            if args.plant_disagreement:
                q_py[0] += 1e-4
            same = float(np.abs(q_py - q_xml).max())
            task_model = float(np.abs(q_py - q_task).max())
            physics_diffs[variant] = {"vs_ours_same_mjcf": same, "vs_ours_task_model": task_model}
            checks.add(f"physics ({variant}): python final qpos vs ours on the same MJCF", same <= PHYSICS_SAME_MODEL_TOLERANCE,
                       max_abs=same, tolerance=PHYSICS_SAME_MODEL_TOLERANCE)
            checks.add(f"physics ({variant}): python (MJCF) vs ours (task's compiled model) final qpos",
                       task_model <= PHYSICS_TOLERANCE, max_abs=task_model, tolerance=PHYSICS_TOLERANCE)

        # ---- render only (pinned), ABBA; then ours on the MJCF (untimed) for the agreement
        rend = {"ours": [], "python": []}
        for r, side in abba(args.repeats, ["ours", "python"]):
            if side == "ours":
                p = run_process([tool, "render", TASK, replay, WIDTH, HEIGHT, 10, ",".join(CAMERAS), "task", *kept],
                                env=env, cpu=cpu)
            else:
                p = run_process([py, me, "_py-render", "--xml", xml, "--replay", replay, "--seeds", seeds_arg,
                                 "--width", WIDTH, "--height", HEIGHT, "--cameras", ",".join(CAMERAS), "--dump-every", 10],
                                env=env, cpu=cpu)
            j = last_json(p["stdout"])
            rend[side].append({"images": j["images"], "ms_per_image": j["ms_per_image"],
                               **({"gl_renderer": j["gl_renderer"]} if "gl_renderer" in j else {})})
        run_process([tool, "render", TASK, replay, WIDTH, HEIGHT, 10, ",".join(CAMERAS), xml, *kept], env=env)
        render_diffs = {}
        for c in CAMERAS:
            cn = c.replace("/", "_")
            a = np.concatenate([np.load(replay / f"seed_{s}" / f"render_py_{cn}.npy") for s in kept])
            b_xml = np.concatenate([np.load(replay / f"seed_{s}" / f"render_xml_{cn}.npy") for s in kept])
            b_task = np.concatenate([np.load(replay / f"seed_{s}" / f"render_{cn}.npy") for s in kept])
            if args.plant_disagreement:
                a[0, :20, :20] = 255 - a[0, :20, :20]
            same = image_difference(a, b_xml)
            task_model = image_difference(a, b_task)
            render_diffs[c] = {"vs_ours_same_mjcf": same, "vs_ours_task_model": task_model, "images": len(a)}
            checks.add(f"render {c}: python vs ours on the same MJCF ({len(a)} images)", within(same, RENDER_SAME_MODEL_TOLERANCE),
                       **same, tolerance=RENDER_SAME_MODEL_TOLERANCE)
            checks.add(f"render {c}: python (MJCF) vs ours (task's compiled model)", within(task_model, RENDER_TOLERANCE),
                       **task_model, tolerance=RENDER_TOLERANCE)

        # ---- encoder only (pinned), ABBA: ours' preset on both sides, then each library's default
        enc = {}
        for label, ours_preset, py_preset in (("same_preset", "default", preset), ("library_defaults", "default", "default"),
                                              ("python_default_preset_on_both", "8", "default")):
            if args.codec != "av1" and label != "same_preset":
                continue
            enc[label] = {"ours": [], "python": [], "preset": {"ours": ours_preset if ours_preset != "default" else preset,
                                                                "python": py_preset}}
            for r, side in abba(args.repeats, ["ours", "python"]):
                mp4 = work / f"encode_{label}_{side}.mp4"
                if side == "ours":
                    p = run_process([tool, "encode", frames_npy, mp4, args.codec, CRF, ours_preset, 2], env=env, cpu=cpu)
                else:
                    p = run_process([py, me, "_py-encode", "--frames", frames_npy, "--out", mp4, "--codec", args.codec,
                                     "--crf", CRF, "--preset", py_preset, "--repeats", 2], env=env, cpu=cpu)
                j = last_json(p["stdout"])
                enc[label][side].append({"frames": j["frames"], "ms_per_frame": 1000 * min(j["seconds"]) / j["frames"],
                                         "encoder": j["encoder"]})
            frames = np.load(frames_npy)
            enc[label]["output"] = {}
            for side in ("ours", "python"):
                mp4 = work / f"encode_{label}_{side}.mp4"
                enc[label]["output"][side] = {"bytes": mp4.stat().st_size, "psnr_db": psnr(decode_frames(mp4), frames)}

        # ---- assemble
        def fps(rs, key="seconds"):
            return [r_["frames"] / r_[key] for r_ in rs]

        def strip(rs):
            return [{k: v for k, v in r_.items() if k != "out"} for r_ in rs]
        result["threads"] = {side: {"processes": 1, "mujoco_threads": 1, "encoder_threads_requested": 1,
                                    "LP_NUM_THREADS": args.lp_threads,
                                    "encoder_threads_actual": "SVT-AV1 runs its own worker threads either way "
                                                              "(1.4.1: 'logical cores available: 2'; 4.3.0: 'level of "
                                                              "parallelism: 2'); pinned runs confine them to one CPU"}
                             for side in ("ours", "python")}
        result["setup"] = {
            "ours": "fluxvla datagen sim bench/sim/datagen_cube_on_plate.yaml --workers 1: scripted expert (IK) + env.step "
                    "(25 mj_step + mj_forward + goal predicates) + 2 renders + observation per frame; per episode 2 "
                    f"{args.codec} mp4s (Debian FFmpeg 5.1; SVT-AV1 1.4.1 preset {preset}) + LeRobot stats; v3.0 dataset "
                    f"(mp4s appended by stream copy). Rolls out {len(candidates)} seeds for {args.episodes} kept episodes "
                    "(the datagen's scheduling margin; every successful rollout is rendered and encoded).",
            "python": "mujoco 4.0.0 (the same libmujoco binary) on the exported MJCF: reset fields + initial state restored, "
                      "per frame 2 mujoco.Renderer renders (our settings), observation from mjData, the recorded ctrl, "
                      "mj_step(nstep=25), mj_forward; per episode 2 PyAV mp4s (FFmpeg 8; SVT-AV1 4.3.0 at our preset, same "
                      "crf / g / pix_fmt / thread request) + numpy LeRobot stats; pyarrow data parquet (same columns), meta "
                      "parquet / json, one mp4 per camera per episode. No expert, no goal predicates (action / reward / "
                      "success / task from our dataset; ctrl and initial states from sim_physics_bench episodes); replays "
                      "only the kept episodes.",
        }
        result["timing"] = (f"{args.repeats} runs per side and mode, ABBA; each run a fresh process; frames/s from each "
                            "side's own timer (start-up and imports excluded); wall and CPU seconds of the process beside it. "
                            f"pinned: the process and all its threads on CPU {cpu} (sched_setaffinity): per-core throughput, "
                            "the ratio of record; unpinned: the scheduler's choice (labelled).")
        ratio_of_record = ratio(fps(runs["ours_pinned"]), fps(runs["python_pinned"]))
        result["datagen"] = {
            "frames": expected_frames, "rollouts": len(candidates), "rollout_frames": rollout_frames, "kept_seeds": kept,
            "per_core": {
                "ours_frames_per_s": summary(fps(runs["ours_pinned"])),
                "python_frames_per_s": summary(fps(runs["python_pinned"])),
                "ratio_ours_over_python": ratio_of_record,
                "ours_rollout_frames_per_s": summary([rollout_frames / r_["seconds"] for r_ in runs["ours_pinned"]]),
                "ratio_ours_rollout_frames_over_python": ratio([rollout_frames / r_["seconds"] for r_ in runs["ours_pinned"]],
                                                               fps(runs["python_pinned"])),
                "python_phases_s_first_run": runs["python_pinned"][0]["phases_s"]},
            "per_process_unpinned": {
                "ours_frames_per_s": summary(fps(runs["ours_unpinned"])),
                "python_frames_per_s": summary(fps(runs["python_unpinned"])),
                "ratio_ours_over_python": ratio(fps(runs["ours_unpinned"]), fps(runs["python_unpinned"])),
                "ours_frames_per_cpu_s": summary(fps(runs["ours_unpinned"], "cpu_s")),
                "python_frames_per_cpu_s": summary(fps(runs["python_unpinned"], "cpu_s")),
                "ratio_ours_over_python_per_cpu_s": ratio(fps(runs["ours_unpinned"], "cpu_s"),
                                                          fps(runs["python_unpinned"], "cpu_s")),
                "cores_used_ours": summary([r_["cpu_s"] / r_["wall_s"] for r_ in runs["ours_unpinned"]]),
                "cores_used_python": summary([r_["cpu_s"] / r_["wall_s"] for r_ in runs["python_unpinned"]])},
            "goal": ">= 3x per core", "goal_met": ratio_of_record["ratio_of_medians"] >= 3.0,
            "runs": {k: strip(v) for k, v in runs.items()},
        }
        two = fps(scaling)
        result["scaling"] = {"workers_1_frames_per_s": summary(fps(runs["ours_unpinned"])),
                             "workers_2_frames_per_s": summary(two),
                             "speedup_2_over_1": statistics.median(two) / statistics.median(fps(runs["ours_unpinned"])),
                             "runs_2": strip(scaling),
                             "note": "ours only, same episodes, unpinned on the 2-core VM; 1 worker already keeps more than "
                                     "one core busy (cores_used_ours)"}
        result["physics_only"] = {
            "what": f"replay of the {len(kept)} kept episodes' ctrl from their first state, 25 mj_step per frame, no "
                    "mj_forward / render; best of 3 in-process repeats per run; pinned",
            "steps": phys["ours"][0]["steps"],
            "ours_steps_per_s": summary([r_["steps_per_s"] for r_ in phys["ours"]]),
            "python_nstep_steps_per_s": summary([r_["steps_per_s"] for r_ in phys["python_nstep"]]),
            "python_loop_steps_per_s": summary([r_["steps_per_s"] for r_ in phys["python_loop"]]),
            "ratio_ours_over_python_nstep": ratio([r_["steps_per_s"] for r_ in phys["ours"]],
                                                  [r_["steps_per_s"] for r_ in phys["python_nstep"]]),
            "ratio_ours_over_python_loop": ratio([r_["steps_per_s"] for r_ in phys["ours"]],
                                                 [r_["steps_per_s"] for r_ in phys["python_loop"]]),
            "final_qpos_max_abs_difference": physics_diffs,
            "setup": {"ours": "sim_physics_bench physics: a C++ loop of mj_step on the task's compiled model (the env's)",
                      "python_nstep": "mujoco.mj_step(m, d, nstep=25) per frame on the exported MJCF",
                      "python_loop": "a Python loop of 25 mujoco.mj_step(m, d) per frame on the exported MJCF"}}
        result["render_only"] = {
            "what": f"every state of the {len(kept)} kept episodes, both cameras, 224x224: mjv_updateScene + mjr_render + "
                    "mjr_readPixels + row flip per image (states set untimed); pinned",
            "ours_ms_per_image": summary([r_["ms_per_image"] for r_ in rend["ours"]]),
            "python_ms_per_image": summary([r_["ms_per_image"] for r_ in rend["python"]]),
            "ratio_python_over_ours": ratio([r_["ms_per_image"] for r_ in rend["python"]],
                                            [r_["ms_per_image"] for r_ in rend["ours"]]),
            "gl": rend["python"][0].get("gl_renderer"), "images_per_run": rend["ours"][0]["images"],
            "image_difference": render_diffs,
            "setup": {"ours": "the env's CameraRenderer (EGL surfaceless, offsamples 0, no shadows / reflections / skybox)",
                      "python": "mujoco.Renderer (EGL device platform) with the same flags, offsamples and readDepthMap"}}
        result["encode_only"] = {
            "what": f"the {len(np.load(frames_npy))} raw agentview frames of seed {kept[0]}, {args.codec} crf {CRF} g {GOP} "
                    "yuv420p, 1 thread requested; best of 2 encodes per run; pinned",
            "libraries": {"ours": "Debian FFmpeg 5.1 (libavcodec 59), SVT-AV1 1.4.1, x264 (Debian)",
                          "python": "PyAV 18.1.1's bundled FFmpeg 8 (libavcodec 62), SVT-AV1 4.3.0, x264"},
            **{label: {**({"ours_ms_per_frame": summary([r_["ms_per_frame"] for r_ in v["ours"]])} if v.get("ours") else {}),
                       "python_ms_per_frame": summary([r_["ms_per_frame"] for r_ in v["python"]]),
                       **({"ratio_python_over_ours": ratio([r_["ms_per_frame"] for r_ in v["python"]],
                                                           [r_["ms_per_frame"] for r_ in v["ours"]])} if v.get("ours") else {}),
                       "preset": v["preset"], "output": v["output"]} for label, v in enc.items()}}
    except Exception as e:  # noqa: BLE001 — recorded, then the run fails
        import traceback
        traceback.print_exc()
        checks.add("benchmark ran to completion", False, error=str(e)[-2000:])
    return finish(args, result, checks, work)


def finish(args, result, checks, work):
    """Records the agreement checks, writes the JSON, removes the work folder; the exit code."""
    result["agreement"] = checks.items
    result["agreement_ok"] = checks.ok
    write_result(args.out, result)
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if checks.ok else 1


def prepare_replay(dataset, replay, kept):
    """Per kept episode: action / reward / success and the task strings from our dataset (the
    Python side's recorded columns)."""
    import pyarrow.parquet as pq
    t = pq.read_table(dataset / "data" / "chunk-000" / "file-000.parquet")
    tasks = pq.read_table(dataset / "meta" / "tasks.parquet").to_pydict()
    info = json.loads((dataset / "meta" / "info.json").read_text())
    ep = t.column("episode_index").to_numpy()
    action = np.stack(t.column("action").to_numpy(zero_copy_only=False)).astype(np.float32)
    reward = t.column("next.reward").to_numpy().astype(np.float32)
    success = t.column("next.success").to_numpy(zero_copy_only=False).astype(bool)
    task_index = t.column("task_index").to_numpy()
    for e, seed in enumerate(kept):
        d = replay / f"seed_{seed}"
        rows = ep == e
        np.save(d / "action.npy", action[rows])
        np.save(d / "reward.npy", reward[rows])
        np.save(d / "success.npy", success[rows])
    slots = info["features"]["observation.privileged.object_poses"]["shape"][0] // 7
    objects = next(x for x in info["fluxvla"]["tasks"] if x["name"] == "cube_on_plate")["objects"]
    (replay / "replay.json").write_text(json.dumps({
        "seeds": kept, "tasks": tasks["task"], "task_index": [int(task_index[ep == e][0]) for e in range(len(kept))],
        "objects": objects, "object_slots": slots}))


def source_state():
    """The commit and the uncommitted engine files the run was built from (several engineers share the tree)."""
    def git(*a):
        p = subprocess.run(["git", *a], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        return p.stdout
    dirty = [line[3:] for line in git("status", "--porcelain", "--", "src", "apps").splitlines() if line.strip()]
    return {"commit": git("rev-parse", "HEAD").strip(), "uncommitted_src_apps_files": dirty}


def write_result(path, result):
    result["machine"]["load_average_at_end"] = list(os.getloadavg())
    result["source"] = source_state()
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, pathlib.Path):
            return str(x)
        if isinstance(x, (np.floating, np.integer)):
            return x.item()
        return x
    path.write_text(json.dumps(clean(result), indent=1) + "\n")
    print(f"wrote {path} (agreement_ok: {result['agreement_ok']})")


# ---------------------------------------------------------------------------------------------
# gym-aloha side (runs in build/venv-sim-bench: gym-aloha 0.1.5, dm_control, mujoco 3.x)
# ---------------------------------------------------------------------------------------------

def gym_aloha_step(args):
    import gymnasium as gym
    import gym_aloha  # noqa: F401 — registers the envs
    from gym_aloha import constants
    import mujoco
    from importlib.metadata import version
    g = constants.normalize_puppet_gripper_position(constants.START_ARM_POSE[6])
    arm = list(constants.START_ARM_POSE[:6])
    action = np.array(arm + [g] + arm + [g], dtype=np.float64)
    if args.print_action:
        print(json.dumps({"action": action.tolist(), "mujoco": mujoco.__version__, "dm_control": version("dm_control"),
                          "gym_aloha": version("gym-aloha"), "gymnasium": version("gymnasium")}))
        return
    env = gym.make("gym_aloha/AlohaTransferCube-v0")
    physics = env.unwrapped._env.physics
    if args.variant == "top_our_render":
        physics.model.vis.quality.offsamples = 0  # before the first render creates the contexts
    original = physics.render
    blank = np.zeros((ALOHA_HEIGHT, ALOHA_WIDTH, 3), np.uint8)
    our_flags = {"shadow": False, "reflection": False, "skybox": False}

    def render(*a, **k):
        cam = k.get("camera_id")
        if args.variant == "no_render" or (args.variant != "as_shipped" and cam != "top"):
            return blank
        if args.variant == "top_our_render":
            k["render_flag_overrides"] = dict(our_flags)
        return original(*a, **k)
    physics.render = render
    env.reset(seed=args.seed)
    if args.set_state:
        st = np.load(args.set_state)
        physics.data.qpos[:] = st["qpos"]
        physics.data.qvel[:] = st["qvel"]
        physics.data.ctrl[:] = st["ctrl"]
        physics.forward()
        if args.dump:
            k = {"render_flag_overrides": dict(our_flags)} if args.variant == "top_our_render" else {}
            np.save(pathlib.Path(args.dump) / f"gym_frame0_{args.variant}.npy",
                    original(height=ALOHA_HEIGHT, width=ALOHA_WIDTH, camera_id="top", **k))
    times = []
    for k in range(args.warmup + args.steps):
        t0 = time.perf_counter()
        env.step(action.astype(np.float32))
        if k >= args.warmup:
            times.append(time.perf_counter() - t0)
    if args.dump:
        np.save(pathlib.Path(args.dump) / f"gym_qpos_final_{args.variant}.npy", physics.data.qpos.copy())
    print(json.dumps({"variant": args.variant, "steps": args.steps, "step_ms_median": 1000 * statistics.median(times),
                      "step_ms_mean": 1000 * statistics.mean(times), "mujoco": mujoco.__version__,
                      "offsamples": int(physics.model.vis.quality.offsamples), "timestep": float(physics.model.opt.timestep),
                      "n_sub_steps": int(env.unwrapped._env._n_sub_steps)}))


def bench_aloha(args):
    build = pathlib.Path(args.build_dir)
    tool = build / "bench" / "sim" / "sim_step_bench"
    gym_py = pathlib.Path(args.gym_python)
    me = pathlib.Path(__file__).resolve()
    env = side_env(args.lp_threads)
    checks = Checks()
    work = pathlib.Path(tempfile.mkdtemp(prefix="sim_aloha_"))
    result = {"benchmark": "ALOHA transfer-cube control step: our AlohaTask env vs gym-aloha 0.1.5 env.step",
              "command": " ".join(["bench/sim/sim_bench.py"] + sys.argv[1:]), "machine": machine(args.lp_threads),
              "camera": "top", "image_size": [ALOHA_HEIGHT, ALOHA_WIDTH], "steps": args.steps, "warmup": args.warmup,
              "pinned_cpu": args.cpu}
    try:
        info = last_json(run_process([gym_py, me, "_gym-aloha-step", "--print-action"], env=env)["stdout"])
        action = ",".join(repr(float(a)) for a in info["action"])
        result["action"] = info["action"]
        result["reference_versions"] = {k: info[k] for k in ("mujoco", "dm_control", "gym_aloha", "gymnasium")}
        ours_variants = {"ours_top": ("env", "top"), "ours_three_cameras": ("env", "top,angle,front_close"),
                         "ours_top_gym_render": ("gym_aloha", "top"),
                         "ours_three_cameras_gym_render": ("gym_aloha", "top,angle,front_close"),
                         "ours_no_render": ("none", "top")}
        gym_variants = {"gym_aloha_as_shipped": "as_shipped", "gym_aloha_top_only": "top_only",
                        "gym_aloha_top_our_render": "top_our_render", "gym_aloha_no_render": "no_render"}
        # Agreement setup: our reset state and first frames (both render settings).
        for mode in ("env", "gym_aloha"):
            d = work / f"dump_{mode}"
            run_process([tool, ALOHA_TASK, mode, "top", ALOHA_WIDTH, ALOHA_HEIGHT, args.steps, args.warmup, args.seed,
                         action, d], env=env)
        runs = {k: [] for k in list(ours_variants) + list(gym_variants)}
        sides = list(ours_variants) + list(gym_variants)
        for r, side in abba(args.repeats, sides):
            print(f"aloha run {r} {side}", flush=True)
            if side in ours_variants:
                mode, cams = ours_variants[side]
                p = run_process([tool, ALOHA_TASK, mode, cams, ALOHA_WIDTH, ALOHA_HEIGHT, args.steps, args.warmup,
                                 args.seed, action], env=env, cpu=args.cpu)
                j = last_json(p["stdout"])
                runs[side].append({"ms_per_step": j["total_ms_median"], "step_ms": j["step_ms_median"],
                                   "observe_ms": j["observe_ms_median"], "wall_s": p["wall_s"], "cpu_s": p["cpu_s"]})
            else:
                p = run_process([gym_py, me, "_gym-aloha-step", "--variant", gym_variants[side], "--steps", args.steps,
                                 "--warmup", args.warmup, "--seed", args.seed], env=env, cpu=args.cpu)
                j = last_json(p["stdout"])
                runs[side].append({"ms_per_step": j["step_ms_median"], "wall_s": p["wall_s"], "cpu_s": p["cpu_s"],
                                   "offsamples": j["offsamples"], "n_sub_steps": j["n_sub_steps"]})
        # Agreement: same state rendered, same steps from the same state.
        np.savez(work / "state0.npz", **{k: np.load(work / "dump_env" / f"{k}0.npy") for k in ("qpos", "qvel", "ctrl")})
        for variant, dump_mode in (("top_our_render", "env"), ("as_shipped", "gym_aloha")):
            run_process([gym_py, me, "_gym-aloha-step", "--variant", variant, "--steps", args.steps, "--warmup",
                         args.warmup, "--seed", args.seed, "--set-state", work / "state0.npz", "--dump", work], env=env)
            a = np.load(work / f"gym_frame0_{variant}.npy")
            b = np.load(work / f"dump_{dump_mode}" / "frame0_top.npy")
            if args.plant_disagreement:
                a = a.copy()
                a[:20, :20] = 255 - a[:20, :20]
            diff = image_difference(a, b)
            label = "our settings" if variant == "top_our_render" else "dm_control's settings (shadows, reflections, 4x MSAA)"
            checks.add(f"aloha render of the same state, {label}: gym-aloha vs ours", within(diff, ALOHA_RENDER_TOLERANCE),
                       **diff, tolerance=ALOHA_RENDER_TOLERANCE)
            q_gym = np.load(work / f"gym_qpos_final_{variant}.npy")
            q_ours = np.load(work / f"dump_{dump_mode}" / "qpos_final.npy")
            if args.plant_disagreement:
                q_gym = q_gym.copy()
                q_gym[0] += 1e-4
            arms = float(np.abs(q_gym[:16] - q_ours[:16]).max())
            checks.add(f"aloha arm qpos after {args.warmup + args.steps} steps of the held action ({variant})",
                       arms <= ALOHA_QPOS_TOLERANCE, max_abs=arms, tolerance=ALOHA_QPOS_TOLERANCE)
        ms = {k: [r_["ms_per_step"] for r_ in v] for k, v in runs.items()}
        result["threads"] = {"ours": {"mujoco": 1, "LP_NUM_THREADS": args.lp_threads},
                             "gym_aloha": {"mujoco": 1, "LP_NUM_THREADS": args.lp_threads, "python": 1}}
        result["setup"] = {
            "ours_top": "bench/sim/sim_step_bench env top: AlohaTask env.step (ctrl, 10 mj_step, mj_forward, reward "
                        "predicates) + env.observe (render top 640x480, offsamples 0, no shadows / reflections / skybox; "
                        "state vectors)",
            "ours_three_cameras": "the same rendering top, angle, front_close (what gym-aloha renders per step)",
            "ours_top_gym_render": "top with dm_control's settings: shadows + reflections on, 4x MSAA (scene offsamples)",
            "ours_three_cameras_gym_render": "top, angle, front_close with dm_control's settings (gym-aloha's render work)",
            "ours_no_render": "env.step + env.observe without cameras",
            "gym_aloha_as_shipped": "env.step as shipped: dm_control Physics (MuJoCo " + info["mujoco"] + "), 10 substeps, "
                                    "Python reward, renders top + angle + front_close 640x480 (dm_control defaults, 4x MSAA), "
                                    "returns top",
            "gym_aloha_top_only": "as shipped, the angle / front_close renders skipped",
            "gym_aloha_top_our_render": "top only, offsamples 0 and shadow / reflection / skybox off (our settings)",
            "gym_aloha_no_render": "renders replaced by a blank image",
        }
        result["timing"] = (f"{args.repeats} runs per variant, ABBA over the variant list; each run a fresh process pinned "
                            f"to CPU {args.cpu}, "
                            f"{args.warmup} untimed warm-up steps then {args.steps} timed; median ms per control step per "
                            "run; reported: median run, min-max")
        result["ms_per_step"] = {k: summary(v) for k, v in ms.items()}
        result["ours_breakdown_ms"] = {k: {"step": summary([r_["step_ms"] for r_ in runs[k]]),
                                           "observe": summary([r_["observe_ms"] for r_ in runs[k]])} for k in ours_variants}
        result["ratios_gym_over_ours"] = {
            "of_record_top_same_render_settings": ratio(ms["gym_aloha_top_our_render"], ms["ours_top"]),
            "no_render": ratio(ms["gym_aloha_no_render"], ms["ours_no_render"]),
            "top_dm_control_settings": ratio(ms["gym_aloha_top_only"], ms["ours_top_gym_render"]),
            "as_shipped_vs_ours_same_three_cameras_and_settings": ratio(ms["gym_aloha_as_shipped"],
                                                                       ms["ours_three_cameras_gym_render"]),
            "as_shipped_vs_ours_three_cameras_our_settings (labelled: render settings differ)":
                ratio(ms["gym_aloha_as_shipped"], ms["ours_three_cameras"]),
            "as_shipped_vs_ours_top (labelled: gym-aloha renders 3 cameras with MSAA + shadows, ours 1 without)":
                ratio(ms["gym_aloha_as_shipped"], ms["ours_top"]),
        }
        result["runs"] = runs
    except Exception as e:  # noqa: BLE001
        import traceback
        traceback.print_exc()
        checks.add("benchmark ran to completion", False, error=str(e)[-2000:])
    return finish(args, result, checks, work)


# ---------------------------------------------------------------------------------------------

def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name, default_out in (("datagen", "bench/results/sim_datagen.json"), ("aloha", "bench/results/sim_aloha_step.json")):
        p = sub.add_parser(name)
        p.add_argument("--build-dir", default=str(REPO / "build"))
        p.add_argument("--repeats", type=int, default=2)
        p.add_argument("--lp-threads", type=int, default=0)
        p.add_argument("--out", default=str(REPO / default_out))
        p.add_argument("--plant-disagreement", action="store_true")
        p.add_argument("--keep", action="store_true", help="keep the temporary work folder")
        p.add_argument("--cpu", type=int, default=1, help="CPU the pinned (per-core) runs use")
        if name == "datagen":
            p.add_argument("--episodes", type=int, default=4)
            p.add_argument("--codec", default="av1", choices=["av1", "h264"])
        else:
            p.add_argument("--steps", type=int, default=50)
            p.add_argument("--warmup", type=int, default=5)
            p.add_argument("--seed", type=int, default=0)
            p.add_argument("--gym-python", default=str(REPO / "build" / "venv-sim-bench" / "bin" / "python"))
    p = sub.add_parser("_py-datagen")
    for a in ("--xml", "--replay", "--out", "--cameras", "--codec", "--preset"):
        p.add_argument(a, required=True)
    for a in ("--width", "--height", "--crf"):
        p.add_argument(a, type=int, required=True)
    p = sub.add_parser("_py-physics")
    for a in ("--xml", "--replay", "--seeds", "--variant"):
        p.add_argument(a, required=True)
    p.add_argument("--repeats", type=int, default=3)
    p = sub.add_parser("_py-render")
    for a in ("--xml", "--replay", "--seeds", "--cameras"):
        p.add_argument(a, required=True)
    for a in ("--width", "--height", "--dump-every"):
        p.add_argument(a, type=int, required=True)
    p = sub.add_parser("_py-encode")
    for a in ("--frames", "--out", "--codec", "--preset"):
        p.add_argument(a, required=True)
    for a in ("--crf", "--repeats"):
        p.add_argument(a, type=int, required=True)
    p = sub.add_parser("_gym-aloha-step")
    p.add_argument("--variant", default="as_shipped", choices=["as_shipped", "top_only", "top_our_render", "no_render"])
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--print-action", action="store_true")
    p.add_argument("--set-state")
    p.add_argument("--dump")
    args = ap.parse_args()
    handlers = {"datagen": bench_datagen, "aloha": bench_aloha, "_py-datagen": py_datagen, "_py-physics": py_physics,
                "_py-render": py_render, "_py-encode": py_encode, "_gym-aloha-step": gym_aloha_step}
    return handlers[args.cmd](args) or 0


if __name__ == "__main__":
    sys.exit(main())
