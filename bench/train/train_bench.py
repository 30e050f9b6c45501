#!/usr/bin/env python3
"""Training throughput of the reference small config (issue 7): `fluxvla train` vs PyTorch Python.

Config: configs/mlp/mlp_tiny_synthetic.yaml (MlpPolicy hidden 128, depth 2, conv 8/16/32, token
embedding 16; batch 16; AdamW lr 2e-3 wd 1e-4 betas (0.9, 0.95) WarmupCosine warmup 20 min 0.05;
grad clip 1.0; train.threads.intra_op 1; loader.num_workers 1) on a `fluxvla datagen synthetic`
dataset (default 12 episodes x 40 frames; episodes 0-9 train, 400 samples, 25 batches an epoch).

Ours: `fluxvla train CONFIG --no-eval` for --steps steps (checkpoints off until the final one,
which is outside the timed steps); samples/s and the phase split come from its metrics.jsonl
(per-window means of step_time_s, data_wait_s, time/forward_s, time/backward_s,
time/optimizer_s); the first window is discarded as warm-up.

Python (this file, `python-run`, a fresh process per run): the same model written in
torch.nn (same modules, registration order and therefore the same default initialization scheme;
same forward, masked per-sample MSE and the mse / l1 metrics the C++ model computes with .item()),
torch.optim.AdamW with the same two parameter groups (no decay for 1-D params and names with
"embed"), the same WarmupCosine factor, the same per-step seed, zero_grad, non-finite gradient
check, clip_grad_norm_ 1.0, torch.set_num_threads(1). Data in Python like our LeRobotDataset does
it: the data parquet read once with pyarrow and kept as numpy columns (ours: an LRU of decoded
episode tables, all hits after the first access), one PyAV container kept open with one decoder
thread (ours: an LRU of open decoders, 1 decoder thread) and per sample seek + decode forward to
the frame (GOP 2: at most one extra frame; no decoded-frame cache on either side), LeRobot window
semantics (clamp into the episode, `<key>_is_pad`), mean_std normalization (eps 1e-6) with
statistics computed from the training episodes (checked against our run's stats.json), image to
[-1, 1] CHW float32, raw_task prompt, `tokenizers` encoding with BOS, padded to 16 with a mask,
np.stack collation, per-epoch shuffled order, drop_last. Loader shape: one background thread
preparing batches into a queue of 4 (ours: num_workers 1, prefetch_batches 4); data wait is the
time the training thread blocks on it. Phases are timed exactly where trainer.cc times them
(forward includes turning the batch into tensors, as ours times batch_from_sample).

Variants (the first is the headline): loader threads 1 (the config) and 0 (batches built on the
training thread, so data time is data wait), each with OPENBLAS_NUM_THREADS unset and = 1 for
both processes (torch.set_num_threads(1) / train.threads.intra_op do not bound the OpenBLAS pool
libtorch links; docs/train.md "Measured"). With 1 loader thread a diagnostic third side runs
ours with data.dataset.keys = [observation.state, action] (the same samples; avoids the
episode-table re-reads of docs/train.md). Within a variant the sides alternate --repeats times;
the report gives median and range, the ratio per (ours, python) pair, load averages before and
after each run. A parity check compares three transformed samples with `fluxvla data preview`
and the statistics with our run's stats.json.

usage: build/venv-torch/bin/python bench/train/train_bench.py [--build-dir build] [--steps 300]
       [--repeats 3] [--out bench/results/train_mlp_tiny.json]
"""
import argparse
import json
import math
import os
import pathlib
import platform
import queue
import statistics
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[2]
CONFIG = REPO / "configs" / "mlp" / "mlp_tiny_synthetic.yaml"
TOKENIZER = REPO / "assets" / "tokenizers" / "tiny_bpe" / "tokenizer.json"
CAMERA = "observation.images.top"
TRAIN_EPISODES = list(range(10))
# From the config (checked against the resolved config of our run).
BATCH, HORIZON, STATE_OFFSETS, MAX_LEN, PREFETCH = 16, 8, [-1, 0], 16, 4
HIDDEN, DEPTH, CONV, EMBED = 128, 2, [8, 16, 32], 16
LR, WD, BETAS, ADAM_EPS, WARMUP, MIN_LR_RATIO, CLIP, SEED = 2e-3, 1e-4, (0.9, 0.95), 1e-8, 20, 0.05, 1.0, 42
NORM_EPS, TOLERANCE_S = 1e-6, 1e-4
# Diagnostic only (not the headline): list the windowed keys in data.dataset.keys so that the first
# read of an episode caches every column (see the docstring and docs/train.md "Measured").
KEYS_WORKAROUND = ("--set", "data.dataset.keys=[observation.state, action]")
PHASES = ["data_wait_s", "time/forward_s", "time/backward_s", "time/optimizer_s"]


# ----------------------------------------------------------------------------------------------
# The Python data pipeline.

class PythonLeRobotData:
    """LeRobot v3.0 frames + windows + transforms of the config, in pyarrow / PyAV / numpy / tokenizers."""

    def __init__(self, root, episodes):
        import av
        import pyarrow.parquet as pq
        from tokenizers import Tokenizer
        self.av, self.root = av, pathlib.Path(root)
        self.info = json.loads((self.root / "meta/info.json").read_text())
        assert self.info["codebase_version"].startswith("v3"), self.info["codebase_version"]
        self.fps = float(self.info["fps"])
        rows = []
        for f in sorted((self.root / "meta/episodes").rglob("*.parquet")):
            rows += pq.read_table(f).to_pylist()
        rows = {int(r["episode_index"]): r for r in rows}
        self.episodes = []  # (episode, global from, length, data file, video file, from_timestamp)
        for e in episodes:
            r = rows[e]
            data = self.info["data_path"].format(chunk_index=r["data/chunk_index"], file_index=r["data/file_index"])
            video = self.info["video_path"].format(video_key=CAMERA, chunk_index=r[f"videos/{CAMERA}/chunk_index"],
                                                   file_index=r[f"videos/{CAMERA}/file_index"])
            start, end = int(r["dataset_from_index"]), int(r["dataset_to_index"])
            self.episodes.append((e, start, end - start, data, video, float(r[f"videos/{CAMERA}/from_timestamp"])))
        self.starts = np.cumsum([0] + [ep[2] for ep in self.episodes])  # sample index -> episode
        self.tables, self.containers = {}, {}
        tasks = pq.read_table(self.root / "meta/tasks.parquet").to_pydict()
        key = "task" if "task" in tasks else next(k for k in tasks if k != "task_index")
        self.task_of = dict(zip(tasks["task_index"], tasks[key]))
        self.tokenizer = Tokenizer.from_file(str(TOKENIZER))
        self.bos = self.tokenizer.token_to_id("<bos>")
        self.pad = self.tokenizer.token_to_id("<pad>")
        # stats_source: compute — exact statistics over the training episodes' frames.
        state = np.concatenate([self.episode_rows(i)["observation.state"] for i in range(len(self.episodes))])
        action = np.concatenate([self.episode_rows(i)["action"] for i in range(len(self.episodes))])
        self.stats = {"observation.state": (state.astype(np.float64).mean(0), state.astype(np.float64).std(0)),
                      "action": (action.astype(np.float64).mean(0), action.astype(np.float64).std(0))}

    def __len__(self):
        return int(self.starts[-1])

    def columns(self, data_file):
        if data_file not in self.tables:  # read once, kept (ours: LRU of decoded episode tables)
            import pyarrow.parquet as pq
            t = pq.read_table(self.root / data_file)
            self.tables[data_file] = {
                k: (np.stack(t.column(k).to_numpy(zero_copy_only=False)) if k in ("observation.state", "action")
                    else t.column(k).to_numpy())
                for k in ["observation.state", "action", "timestamp", "index", "task_index", "episode_index",
                          "frame_index"]}
        return self.tables[data_file]

    def episode_rows(self, i):
        _, start, length, data_file, _, _ = self.episodes[i]
        cols = self.columns(data_file)
        base = start - int(cols["index"][0])
        return {k: v[base:base + length] for k, v in cols.items()}

    def decode(self, video_file, t):
        """RGB uint8 [H, W, 3] of the frame nearest t: open container kept, seek to the keyframe, decode forward."""
        if video_file not in self.containers:
            c = self.av.open(str(self.root / video_file))
            s = c.streams.video[0]
            s.thread_type, s.codec_context.thread_count = "SLICE", 1  # one decoder thread, as ours
            self.containers[video_file] = (c, s)
        c, s = self.containers[video_file]
        c.seek(int(round(t / s.time_base)), stream=s, backward=True, any_frame=False)
        best = None
        for frame in c.decode(s):
            if best is None or abs(frame.time - t) < abs(best.time - t):
                best = frame
            if frame.time >= t - TOLERANCE_S:
                break
        if best is None or abs(best.time - t) > TOLERANCE_S:
            raise RuntimeError(f"{video_file}: no frame within {TOLERANCE_S} s of {t}")
        return best.to_ndarray(format="rgb24")

    def sample(self, q):
        i = int(np.searchsorted(self.starts, q, side="right") - 1)
        e, start, length, data_file, video_file, from_ts = self.episodes[i]
        rows = self.episode_rows(i)
        t = q - int(self.starts[i])  # anchor frame in the episode

        def window(offsets):
            frames = [min(max(t + o, 0), length - 1) for o in offsets]
            return frames, np.array([t + o < 0 or t + o >= length for o in offsets])

        s = {}
        frames, pad = window(STATE_OFFSETS)
        s["observation.state"], s["observation.state_is_pad"] = rows["observation.state"][frames].astype(np.float32), pad
        frames, pad = window(list(range(HORIZON)))
        s["action"], s["action_is_pad"] = rows["action"][frames].astype(np.float32), pad
        frames, pad = window([0])
        s[CAMERA] = np.stack([self.decode(video_file, from_ts + float(rows["timestamp"][f])) for f in frames])
        s[f"{CAMERA}_is_pad"] = pad
        s["task"] = self.task_of[int(rows["task_index"][t])]
        for k in ("episode_index", "frame_index", "index"):
            s[k] = np.int64(rows[k][t])
        s["timestamp"] = np.float32(rows["timestamp"][t])
        return s

    def transform(self, s):
        for key, (mean, std) in self.stats.items():  # Normalize mean_std
            s[key] = ((s[key] - mean) / (std + NORM_EPS)).astype(np.float32)
        s[CAMERA] = (s[CAMERA].astype(np.float32) * (2.0 / 255.0) - 1.0).transpose(0, 3, 1, 2)  # [T, 3, H, W]
        s["prompt"] = s["task"]  # PromptTemplate raw_task
        ids = ([self.bos] + self.tokenizer.encode(s["prompt"]).ids)[:MAX_LEN]  # Tokenize, add_bos
        tokens = np.full(MAX_LEN, self.pad, np.int64)
        tokens[:len(ids)] = ids
        mask = np.zeros(MAX_LEN, bool)
        mask[:len(ids)] = True
        s["lang.tokens"], s["lang.mask"] = tokens, mask
        return s

    def batch(self, indices):
        samples = [self.transform(self.sample(int(q))) for q in indices]
        out = {k: [x[k] for x in samples] for k in ("task", "prompt")}
        for k in samples[0]:
            if k not in out:
                out[k] = np.stack([x[k] for x in samples])
        return out


class PrefetchLoader:
    """One background thread preparing shuffled, drop_last batches into a bounded queue."""

    def __init__(self, data, batch_size, seed, workers):
        self.data, self.batch_size, self.seed, self.workers = data, batch_size, seed, workers
        self.per_epoch = len(data) // batch_size
        self.seq = 0
        self.last_wait_s = 0.0
        if workers:
            self.q = queue.Queue(maxsize=PREFETCH)
            self.stop = False
            self.thread = threading.Thread(target=self._run, daemon=True)
            self.thread.start()

    def _indices(self, seq):
        epoch, b = divmod(seq, self.per_epoch)
        order = np.random.default_rng([self.seed, epoch]).permutation(len(self.data))
        return order[b * self.batch_size:(b + 1) * self.batch_size]

    def _run(self):
        seq = 0
        while not self.stop:
            self.q.put(self.data.batch(self._indices(seq)))
            seq += 1

    def next(self):
        t = time.perf_counter()
        if self.workers:
            b = self.q.get()
        else:
            b = self.data.batch(self._indices(self.seq))
        self.seq += 1
        self.last_wait_s = time.perf_counter() - t
        return b

    def close(self):
        if self.workers:
            self.stop = True
            while self.thread.is_alive():
                try:
                    self.q.get_nowait()
                except queue.Empty:
                    time.sleep(0.001)


# ----------------------------------------------------------------------------------------------
# The Python model and training loop (mlp_policy.cc, vla.cc, optimization.cc, trainer.cc).

def build_model(env):
    import torch
    from torch import nn

    class CameraEncoder(nn.Module):
        def __init__(self, channels):
            super().__init__()
            c_in = 3
            self.convs = []
            for k, c in enumerate(channels):
                conv = nn.Conv2d(c_in, c, 3, stride=2, padding=1)
                self.add_module(f"conv{k}", conv)
                self.convs.append(conv)
                c_in = c
            self.out_features = c_in

        def forward(self, x):  # [N, 3, H, W] -> [N, C]
            for conv in self.convs:
                x = torch.relu(conv(x))
            return x.mean((2, 3))

    def masked_action_mean(elementwise, batch):
        mask = torch.ones_like(elementwise)
        mask = mask * (~batch["action_is_pad"].to(torch.bool)).to(elementwise.dtype).unsqueeze(-1)
        count = mask.sum((1, 2)).clamp_min(1.0)
        return (elementwise * mask).sum((1, 2)) / count

    class MlpPolicy(nn.Module):
        def __init__(self):
            super().__init__()
            features = 0
            self.cameras = nn.ModuleList()
            for _ in env["cameras"]:
                enc = CameraEncoder(CONV)
                features += enc.out_features * env["camera_frames"]
                self.cameras.append(enc)
            self.state_proj = nn.Linear(env["state_dim"] * env["state_history"], HIDDEN)
            features += HIDDEN
            self.token_embedding = nn.Embedding(env["vocab_size"], EMBED)
            features += EMBED
            layers, c_in = [], features
            for _ in range(DEPTH):
                layers += [nn.Linear(c_in, HIDDEN), nn.ReLU()]
                c_in = HIDDEN
            self.trunk = nn.Sequential(*layers)
            self.head = nn.Linear(c_in, env["action_horizon"] * env["action_dim"])

        def predict(self, batch):
            parts = []
            for i, cam in enumerate(env["cameras"]):
                img = batch[cam].to(torch.float32)  # [B, T, 3, H, W]
                parts.append(self.cameras[i](img.flatten(0, 1)).reshape(img.size(0), -1))
            parts.append(torch.relu(self.state_proj(batch["observation.state"].to(torch.float32).flatten(1))))
            mask = batch["lang.mask"].to(torch.float32).unsqueeze(-1)
            e = self.token_embedding(batch["lang.tokens"].to(torch.long))
            parts.append((e * mask).sum(1) / mask.sum(1).clamp_min(1.0))
            h = self.trunk(torch.cat(parts, 1))
            return self.head(h).reshape(-1, env["action_horizon"], env["action_dim"])

        def forward(self, batch):
            pred = self.predict(batch)
            target = batch["action"].to(torch.float32)
            err = pred - target
            per_sample = masked_action_mean(err * err, batch)
            loss = per_sample.mean()
            with torch.no_grad():
                metrics = {"mse": per_sample.mean().item(), "l1": masked_action_mean(err.abs(), batch).mean().item()}
            return loss, metrics

    return MlpPolicy()


def step_seed(seed, step, rank=0):
    m = (1 << 64) - 1
    z = seed ^ ((0x9E3779B97F4A7C15 * (step + 1)) & m) ^ ((0xBF58476D1CE4E5B9 * (rank + 1)) & m)
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & m
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & m
    return (z ^ (z >> 31)) & 0x7FFFFFFFFFFFFFFF


def lr_factor(step, max_steps):
    if step < WARMUP:
        return (step + 1) / (WARMUP + 1)
    p = min(1.0, (step - WARMUP) / max(1, max_steps - WARMUP))
    return MIN_LR_RATIO + (1 - MIN_LR_RATIO) * 0.5 * (1 + math.cos(math.pi * p))


def python_run(args):
    import torch
    torch.set_num_threads(args.threads)
    torch.manual_seed(SEED)
    t_setup = time.perf_counter()
    data = PythonLeRobotData(args.root, TRAIN_EPISODES)
    loader = PrefetchLoader(data, BATCH, SEED, args.workers)
    first = loader.next()  # as ours: the model dimensions come from a first batch
    env = {"cameras": [CAMERA], "camera_frames": first[CAMERA].shape[1], "state_dim": first["observation.state"].shape[2],
           "state_history": first["observation.state"].shape[1], "action_horizon": first["action"].shape[1],
           "action_dim": first["action"].shape[2], "vocab_size": data.tokenizer.get_vocab_size()}
    model = build_model(env)
    model.train()
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        (no_decay if p.dim() <= 1 or "embed" in name else decay).append(p)
    optimizer = torch.optim.AdamW([{"params": decay, "weight_decay": WD}, {"params": no_decay, "weight_decay": 0.0}],
                                  lr=LR, betas=BETAS, eps=ADAM_EPS)
    params = decay + no_decay
    setup_s = time.perf_counter() - t_setup
    rows, window, n = [], {}, 0
    for step in range(args.steps):
        t0 = time.perf_counter()
        torch.manual_seed(step_seed(SEED, step))
        lr = LR * lr_factor(step, args.steps)
        for g in optimizer.param_groups:
            g["lr"] = lr
        optimizer.zero_grad()
        batch = loader.next()
        wait = loader.last_wait_s
        tf = time.perf_counter()
        tensors = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in batch.items() if isinstance(v, np.ndarray)}
        loss, metrics = model(tensors)
        forward_s = time.perf_counter() - tf
        tf = time.perf_counter()
        loss.backward()
        backward_s = time.perf_counter() - tf
        step_loss = loss.item()
        if not math.isfinite(step_loss) or any(not torch.isfinite(p.grad).all().item() for p in params):
            raise RuntimeError(f"step {step}: non-finite loss or gradient")
        grad_norm = float(torch.nn.utils.clip_grad_norm_(params, CLIP))
        to = time.perf_counter()
        optimizer.step()
        optimizer_s = time.perf_counter() - to
        dt = time.perf_counter() - t0
        for k, v in [("loss", step_loss), ("grad_norm", grad_norm), ("time/forward_s", forward_s),
                     ("time/backward_s", backward_s), ("time/optimizer_s", optimizer_s), ("data_wait_s", wait),
                     ("step_time_s", dt), *metrics.items()]:
            window[k] = window.get(k, 0.0) + v
        n += 1
        if (step + 1) % args.log_every == 0 or step + 1 == args.steps:
            row = {"step": step + 1, **{k: v / n for k, v in window.items()}, "lr": lr}
            row["samples_per_s"] = BATCH / row["step_time_s"]
            rows.append(row)
            window, n = {}, 0
    loader.close()
    pathlib.Path(args.out).write_text(json.dumps({"setup_s": setup_s, "rows": rows, "env": env,
                                                  "torch_threads": torch.get_num_threads(),
                                                  "torch_interop_threads": torch.get_num_interop_threads()}))


# ----------------------------------------------------------------------------------------------
# The driver.

def summarize(rows, warmup_windows=1):
    kept = rows[warmup_windows:]
    step = statistics.fmean(r["step_time_s"] for r in kept)
    out = {"samples_per_s": BATCH / step, "step_time_ms": 1e3 * step, "windows": len(kept),
           "final_window_loss": kept[-1]["loss"]}
    accounted = 0.0
    for k in PHASES:
        v = statistics.fmean(r[k] for r in kept)
        accounted += v
        out[k.replace("time/", "").replace("_s", "_ms")] = 1e3 * v
    out["other_ms"] = 1e3 * (step - accounted)  # lr/zero_grad, loss.item, non-finite check, clipping
    return out


def run_ours(binary, root, run_root, steps, log_every, workers, env, extra_sets=()):
    cmd = [str(binary), "train", str(CONFIG), "--set", f"dataset_root={root}", "--set", f"run.root={run_root}",
           "--set", f"train.max_steps={steps}", "--set", f"train.log_every_steps={log_every}",
           "--set", "train.checkpoint.every_steps=0", "--set", f"data.loader.num_workers={workers}", *extra_sets, "--no-eval"]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=REPO, env=env)
    wall = time.perf_counter() - t
    run_dir = pathlib.Path(run_root) / "mlp_tiny_synthetic"
    rows = [json.loads(l) for l in (run_dir / "metrics.jsonl").read_text().splitlines() if l.strip()]
    return rows, wall, run_dir


def run_python(root, out, steps, log_every, workers, threads, env):
    cmd = [sys.executable, __file__, "python-run", "--root", str(root), "--out", str(out), "--steps", str(steps),
           "--log-every", str(log_every), "--workers", str(workers), "--threads", str(threads)]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=REPO, env=env)
    wall = time.perf_counter() - t
    doc = json.loads(pathlib.Path(out).read_text())
    return doc, wall


def parity(binary, root, run_dir, indices):
    """Our transformed samples (`fluxvla data preview`) vs the Python pipeline's, and stats.json vs Python's."""
    sets = ["--set", f"dataset_root={root}"]
    idx = [a for i in indices for a in ("--index", str(i))]
    doc = json.loads(subprocess.run([str(binary), "data", "preview", str(CONFIG), *sets, *idx, "--json",
                                     "--max-elements", "1000000"], check=True, capture_output=True, text=True,
                                    cwd=REPO).stdout)
    data = PythonLeRobotData(root, TRAIN_EPISODES)
    report = {}
    for s in doc["samples"]:
        ours, theirs = s["transformed"], data.transform(data.sample(s["index"]))
        r = {}
        for key in ["observation.state", "action", CAMERA]:
            a = np.asarray(ours[key]["data"], np.float64).reshape(ours[key]["shape"])
            r[f"{key}_max_abs_diff"] = float(np.abs(a - theirs[key]).max())
        for key in ["action_is_pad", "observation.state_is_pad", "lang.tokens", "lang.mask"]:
            a = np.asarray(ours[key]["data"]).reshape(ours[key]["shape"])
            r[f"{key}_equal"] = bool((a.astype(np.int64) == theirs[key].astype(np.int64)).all())
        r["prompt_equal"] = ours.get("prompt") == theirs["prompt"]
        report[f"index_{s['index']}"] = r
    stats = json.loads((run_dir / "stats.json").read_text())["groups"]["default"]
    report["stats_max_abs_diff"] = max(float(np.abs(np.asarray(stats[k][m]) - v).max())
                                       for k, (mean, std) in data.stats.items() for m, v in (("mean", mean), ("std", std)))
    return report


def machine_info():
    import av
    import pyarrow
    import tokenizers
    import torch
    cpu = ""
    for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    return {"machine": platform.machine(), "cpu": cpu, "nproc": os.cpu_count(), "python": platform.python_version(),
            "torch": torch.__version__, "numpy": np.__version__, "pyarrow": pyarrow.__version__, "pyav": av.__version__,
            "tokenizers": tokenizers.__version__,
            "env": {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}}


def spread(values):
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "runs": values}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="mode")
    py = sub.add_parser("python-run", help="(internal) one Python training run")
    py.add_argument("--root", required=True)
    py.add_argument("--out", required=True)
    py.add_argument("--steps", type=int, default=300)
    py.add_argument("--log-every", type=int, default=25)
    py.add_argument("--workers", type=int, default=1)
    py.add_argument("--threads", type=int, default=1)
    parser.add_argument("--build-dir", default="build")
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--length", type=int, default=40)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--log-every", type=int, default=25)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 0],
                        help="loader threads, same on both sides: 1 (the config's num_workers) and 0 (on the training "
                             "thread: data time shows as data wait, no contention with the step)")
    parser.add_argument("--openblas-threads", nargs="+", default=["default", "1"],
                        help="OPENBLAS_NUM_THREADS for both sides ('default': left unset)")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    if args.mode == "python-run":
        return python_run(args)

    binary = (REPO / args.build_dir).resolve() / "apps" / "fluxvla" / "fluxvla"
    if not binary.exists():
        sys.exit(f"missing {binary}: build the project first")
    threads = 1  # train.threads.intra_op of the config
    results = {"benchmark": "train_mlp_tiny_synthetic", "config": str(CONFIG.relative_to(REPO)),
               "dataset": {"episodes": args.episodes, "length": args.length, "train_episodes": TRAIN_EPISODES},
               "steps": args.steps, "log_every_steps": args.log_every, "warmup_windows_discarded": 1,
               "batch_size": BATCH,
               "threads": {"torch_intra_op": threads, "loader_threads": args.workers, "prefetch_batches": PREFETCH,
                           "video_decoder_threads": 1},
               "machine_info": machine_info(), "load_average_before": os.getloadavg()}
    keys = ["samples_per_s", "step_time_ms", "data_wait_ms", "forward_ms", "backward_ms", "optimizer_ms", "other_ms"]
    with tempfile.TemporaryDirectory(prefix="train_bench_") as tmp:
        tmp = pathlib.Path(tmp)
        root = tmp / "ds"
        subprocess.run([str(binary), "datagen", "synthetic", str(root), "--episodes", str(args.episodes),
                        "--length", str(args.length)], check=True, capture_output=True)
        run_dir = None
        results["variants"] = {}
        for openblas in args.openblas_threads:
            env = dict(os.environ)
            if openblas != "default":
                env["OPENBLAS_NUM_THREADS"] = openblas
            for workers in args.workers:
                name = f"loader_threads_{workers}_openblas_{openblas}"
                sides = ["ours", "python"] + (["ours_dataset_keys_workaround"] if workers == 1 else [])
                runs = {side: [] for side in sides}
                for r in range(args.repeats):
                    for side in sides:
                        load0 = os.getloadavg()[0]
                        if side == "python":
                            doc, wall = run_python(root, tmp / f"{name}_{r}.json", args.steps, args.log_every, workers,
                                                   threads, env)
                            s = summarize(doc["rows"])
                            s.update(setup_s=doc["setup_s"], torch_threads=doc["torch_threads"],
                                     torch_interop_threads=doc["torch_interop_threads"])
                        else:
                            extra = KEYS_WORKAROUND if side != "ours" else ()
                            rows, wall, run_dir = run_ours(binary, root, tmp / f"{name}_{side}_{r}", args.steps,
                                                           args.log_every, workers, env, extra)
                            s = summarize(rows)
                        s.update(wall_s=wall, load1_before=load0, load1_after=os.getloadavg()[0])
                        runs[side].append(s)
                    print(f"{name}, run {r}: " + ", ".join(f"{side} {runs[side][-1]['samples_per_s']:.0f}"
                                                          for side in sides) + " samples/s", flush=True)
                summary = {side: {k: spread([x[k] for x in runs[side]]) for k in keys} for side in runs}
                # Ratio per alternating (ours, python) pair.
                summary["ratio_ours_over_python"] = spread([o["samples_per_s"] / p["samples_per_s"]
                                                            for o, p in zip(runs["ours"], runs["python"])])
                if "ours_dataset_keys_workaround" in runs:
                    summary["ratio_ours_dataset_keys_workaround_over_python"] = spread(
                        [o["samples_per_s"] / p["samples_per_s"]
                         for o, p in zip(runs["ours_dataset_keys_workaround"], runs["python"])])
                results["variants"][name] = {"loader_threads": workers, "OPENBLAS_NUM_THREADS": openblas,
                                             "summary": summary, "runs": runs}
        results["parity"] = parity(binary, root, run_dir, [0, 39, 205])
    results["load_average_after"] = os.getloadavg()

    for name, v in results["variants"].items():
        summary = v["summary"]
        sides = [x for x in ("ours", "python", "ours_dataset_keys_workaround") if x in summary]
        print(f"\n{name} (median, min-max of {args.repeats} runs)")
        print(f"  {'':18s}" + "".join(f"{x[:26]:>28s}" for x in sides))
        for k in keys:
            cells = [f"{summary[x][k]['median']:.2f} ({summary[x][k]['min']:.2f}-{summary[x][k]['max']:.2f})" for x in sides]
            print(f"  {k:18s}" + "".join(f"{c:>28s}" for c in cells))
        for k in [k for k in summary if k.startswith("ratio")]:
            print(f"  {k}: {summary[k]['median']:.2f}x (range {summary[k]['min']:.2f}-{summary[k]['max']:.2f})")
    print(f"load average before {results['load_average_before']}, after {results['load_average_after']}")
    print("parity:", json.dumps(results["parity"]))
    text = json.dumps(results, indent=2)
    if args.out:
        pathlib.Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
