#!/usr/bin/env python3
"""pi0-style training samples per second: fluxvla's sample pipeline vs a Python baseline.

A sample (configs/_base_/datasets/bench_pi0_pipeline.yaml): two AV1 cameras and the state at t,
the action chunk t .. t+49 (clamped, with action_is_pad); Normalize (state mean_std, action
quantile, exact statistics computed from the data), PadDim to 32, ResizeImages to 224x224,
NormalizeImages to [-1, 1] CHW float32, pi0.5's "Task: ..., State: <256 bins>;\\nAction: " prompt,
Tokenize to 48 ids with a byte-level BPE (tokenizer.json trained here with `tokenizers`),
DictCollator batches of 8.

Two variants: cameras recorded at 224x224 (ResizeImages is then a no-op, as in a pi0 dataset
stored at model resolution) and at 256x256 (resized to 224: the resize is measured).

Ours: `fluxvla data bench CONFIG --workers 0 1 2` (0 = on the calling thread; one warm-up batch,
then --batches timed). Baseline, the same samples in the same order and batches (the epoch's
shuffled indices, read from `fluxvla data preview --batch`), one Python thread: pyarrow tables
loaded once (bench/data/lerobot_sample_bench.py's PythonBaseline), PyAV decoding as LeRobot does
(bench/io/video_bench.py's pyav_lerobot: open, seek, decode forward, RGB), numpy normalization and
padding, PIL resize (BILINEAR), numpy [-1, 1] CHW, the same prompt string, `tokenizers` encoding,
np.stack collation. The baseline runs with one decoder thread and with PyAV's default threading
(LeRobot's setting). A parity check compares one transformed sample of each.

usage: bench/data/pipeline_bench.py [--build-dir build] [--samples 200] [--out FILE]
"""
import argparse
import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile
import time

import av
import numpy as np
import pyarrow
import pyarrow.parquet as pq
import PIL
from PIL import Image
import tokenizers
from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from lerobot_sample_bench import CAMERAS, PythonBaseline, pyav_frame  # noqa: E402  (shared dataset reader)

REPO = pathlib.Path(__file__).resolve().parents[2]
CONFIG = REPO / "configs" / "_base_" / "datasets" / "bench_pi0_pipeline.yaml"
EPISODES, LENGTH, HORIZON, PAD_DIM, OUT_SIZE, MAX_LEN, BATCH, STATE_BINS = 4, 100, 50, 32, 224, 48, 8, 256
EPS = 1e-6


def train_tokenizer(path):
    words = ["pick", "place", "the", "red", "blue", "cube", "bowl", "Task", "State", "Action", "into", "on"]
    rng = np.random.default_rng(0)
    texts = [f"Task: {' '.join(rng.choice(words, 4))}, State: {' '.join(map(str, rng.integers(0, 256, 14)))};\nAction: "
             for _ in range(2000)]
    tok = Tokenizer(models.BPE())
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(vocab_size=1000, special_tokens=["<|endoftext|>"], show_progress=False,
                                  initial_alphabet=pre_tokenizers.ByteLevel.alphabet())
    tok.train_from_iterator(texts, trainer=trainer)
    tok.save(str(path))


class PythonPipeline(PythonBaseline):
    """The same transforms in numpy + PIL + tokenizers, on PythonBaseline's rows and PyAV frames."""

    def __init__(self, root, threads, tokenizer_path):
        super().__init__(root, threads)
        self.tokenizer = Tokenizer.from_file(str(tokenizer_path))
        tasks = pq.read_table(self.root / "meta/tasks.parquet").to_pydict()
        key = "task" if "task" in tasks else next(k for k in tasks if k != "task_index")
        self.task_of = dict(zip(tasks["task_index"], tasks[key]))
        # Exact statistics over every frame (stats_source: compute).
        cols = [self.columns(e[2]) for e in self.episodes]
        state = np.concatenate([c["observation.state"] for c in {id(c): c for c in cols}.values()]).astype(np.float64)
        action = np.concatenate([c["action"] for c in {id(c): c for c in cols}.values()]).astype(np.float64)
        self.state_mean, self.state_std = state.mean(0), state.std(0)
        self.action_q01, self.action_q99 = np.quantile(action, 0.01, axis=0), np.quantile(action, 0.99, axis=0)

    def columns(self, data_file):
        if data_file not in self.tables:
            t = pq.read_table(self.root / data_file)
            self.tables[data_file] = {k: np.stack(t.column(k).to_numpy(zero_copy_only=False)) if k in ("observation.state", "action")
                                      else t.column(k).to_numpy() for k in ["observation.state", "action", "timestamp", "index",
                                                                             "task_index", "episode_index", "frame_index"]}
        return self.tables[data_file]

    def sample(self, q):
        e = int(np.searchsorted(self.starts, q, side="right") - 1)
        start, end, data_file, videos = self.episodes[e]
        cols = self.columns(data_file)
        base = start - int(cols["index"][0])  # first row of the episode in its file
        row = base + (q - start)
        frame = q - start
        last = end - start - 1
        window = [base + min(frame + h, last) for h in range(HORIZON)]
        t = float(cols["timestamp"][row])
        s = {"observation.state": cols["observation.state"][row][None].astype(np.float32),  # [1, D]
             "action": cols["action"][window].astype(np.float32),
             "action_is_pad": np.array([frame + h > last for h in range(HORIZON)]),
             "task": self.task_of[int(cols["task_index"][row])],
             "episode_index": np.int64(cols["episode_index"][row]), "frame_index": np.int64(cols["frame_index"][row]),
             "index": np.int64(q), "timestamp": np.float32(t)}
        s["observation.state_is_pad"] = np.zeros(1, bool)
        for c in CAMERAS:
            s[c] = pyav_frame(self.root / videos[c][0], videos[c][1] + t, self.threads)[None]  # [1, H, W, 3]
            s[f"{c}_is_pad"] = np.zeros(1, bool)
        return s

    def transform(self, s):
        # Normalize: state mean_std, action quantile (float32 results, as ours).
        s["observation.state"] = ((s["observation.state"] - self.state_mean) / (self.state_std + EPS)).astype(np.float32)
        s["action"] = (2 * (s["action"] - self.action_q01) / (self.action_q99 - self.action_q01 + EPS) - 1).astype(np.float32)
        # PadDim to 32 with a validity mask.
        for key in ("observation.state", "action"):
            x = s[key]
            padded = np.zeros(x.shape[:-1] + (PAD_DIM,), np.float32)
            padded[..., :x.shape[-1]] = x
            mask = np.zeros(PAD_DIM, bool)
            mask[:x.shape[-1]] = True
            s[key], s[f"{key}_dim_mask"] = padded, mask
        for c in CAMERAS:
            frames = s[c]
            if frames.shape[1:3] != (OUT_SIZE, OUT_SIZE):  # ResizeImages (a no-op at the same size)
                frames = np.stack([np.asarray(Image.fromarray(f).resize((OUT_SIZE, OUT_SIZE), Image.Resampling.BILINEAR))
                                   for f in frames])
            s[c] = (frames.astype(np.float32) * (2.0 / 255.0) - 1.0).transpose(0, 3, 1, 2)  # NormalizeImages
        # PromptTemplate task_state (pi0.5): last state row in 256 bins.
        bins = np.clip(np.floor((s["observation.state"][-1].astype(np.float64) + 1.0) * 0.5 * STATE_BINS), 0, STATE_BINS - 1)
        task = s["task"].strip().replace("_", " ").replace("\n", " ")
        s["prompt"] = f"Task: {task}, State: {' '.join(str(int(b)) for b in bins)};\nAction: "
        # Tokenize: truncate / pad to 48 (no BOS: the tokenizer has none), mask.
        ids = self.tokenizer.encode(s["prompt"]).ids[:MAX_LEN]
        tokens = np.zeros(MAX_LEN, np.int64)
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


def fluxvla(binary, *args):
    return subprocess.run([str(binary), *map(str, args)], check=True, capture_output=True, text=True).stdout


def machine_info():
    model = ""
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"machine": platform.machine(), "cpu": model, "logical_cpus": os.cpu_count(),
            "python": platform.python_version(), "numpy": np.__version__, "pillow": PIL.__version__,
            "pyav": av.__version__, "pyarrow": pyarrow.__version__, "tokenizers": tokenizers.__version__}


def parity(binary, sets, baseline, index):
    doc = json.loads(fluxvla(binary, "data", "preview", CONFIG, *sets, "--index", index, "--json", "--max-elements", 10 ** 7))
    ours = doc["samples"][0]["transformed"]
    theirs = baseline.transform(baseline.sample(index))
    report = {}
    for key in ["observation.state", "action", *CAMERAS]:
        a = np.asarray(ours[key]["data"], np.float64).reshape(ours[key]["shape"])
        report[f"{key}_max_abs_diff"] = float(np.abs(a - theirs[key]).max())
    report["prompt_equal"] = ours["prompt"] == theirs["prompt"] if "prompt" in ours else None
    tokens = np.asarray(ours["lang.tokens"]["data"]).reshape(-1)
    report["tokens_equal"] = bool((tokens == theirs["lang.tokens"]).all())
    return report


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--build-dir", default="build")
    parser.add_argument("--samples", type=int, default=200, help="timed samples (a multiple of the batch size 8)")
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    build = pathlib.Path(args.build_dir).resolve()
    binary, writer = build / "apps" / "fluxvla" / "fluxvla", build / "bench" / "data" / "lerobot_sample_bench"
    for path in (binary, writer):
        if not path.exists():
            sys.exit(f"missing {path}: build the project first")
    batches = args.samples // BATCH
    results = {"benchmark": "pi0_sample_pipeline", "config": str(CONFIG.relative_to(REPO)), "episodes": EPISODES,
               "episode_length": LENGTH, "cameras": len(CAMERAS), "action_horizon": HORIZON, "pad_dim": PAD_DIM,
               "max_length": MAX_LEN, "batch_size": BATCH, "timed_samples": batches * BATCH, "warmup_batches": 1,
               "machine_info": machine_info(), "variants": {}}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        tokenizer_path = tmp / "tokenizer.json"
        train_tokenizer(tokenizer_path)
        for name, camera_size in [("cameras_224_no_resize", 224), ("cameras_256_resize_to_224", 256)]:
            root = tmp / f"ds{camera_size}"
            subprocess.run([str(writer), "write", str(root), "v3.0", str(EPISODES), str(LENGTH), str(camera_size)], check=True,
                           env={"SVT_LOG": "1", "PATH": "/usr/bin:/bin"}, stdout=subprocess.DEVNULL)
            sets = ["--set", f"data.dataset.root={root}",
                    "--set", f"tokenizer_path={tokenizer_path}"]
            bench_json = tmp / f"{name}.json"
            fluxvla(binary, "data", "bench", CONFIG, *sets, "--batches", batches, "--workers", *args.workers,
                    "--json", bench_json)
            ours = {f"workers_{r['workers']}": r["samples_per_s"] for r in json.loads(bench_json.read_text())}
            # The loader's epoch order (num_workers 0): the warm-up batch, then the timed ones.
            first = json.loads(fluxvla(binary, "data", "preview", CONFIG, *sets, "--batch", "--json", "--max-elements",
                                       10 ** 4, "--set", f"data.loader.batch_size={BATCH * (batches + 1)}"))
            order = [int(i) for i in first["batch"]["index"]["data"]]
            row = {"camera_size": camera_size, "resize": camera_size != OUT_SIZE, "fluxvla_samples_per_s": ours}
            for label, threads in [("python_1_thread", 1), ("python_pyav_default_threads", None)]:
                baseline = PythonPipeline(root, threads, tokenizer_path)
                baseline.batch(order[:BATCH])  # warm-up, as ours
                start = time.perf_counter()
                for b in range(1, batches + 1):
                    baseline.batch(order[b * BATCH:(b + 1) * BATCH])
                row[f"{label}_samples_per_s"] = batches * BATCH / (time.perf_counter() - start)
            one = row["python_1_thread_samples_per_s"]
            row["ratio_fluxvla_1_thread_vs_python_1_thread"] = ours["workers_0"] / one
            row["ratio_fluxvla_1_thread_vs_python_pyav_default_threads"] = ours["workers_0"] / row["python_pyav_default_threads_samples_per_s"]
            row["ratio_fluxvla_vs_python_1_thread"] = {k: v / one for k, v in ours.items()}
            row["parity_index_%d" % order[0]] = parity(binary, sets, PythonPipeline(root, 1, tokenizer_path), order[0])
            results["variants"][name] = row
            print(json.dumps({name: row}, indent=2), flush=True)
    text = json.dumps(results, indent=2)
    if args.out:
        pathlib.Path(args.out).write_text(text + "\n")
    else:
        print(text)


if __name__ == "__main__":
    main()
