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

Sides (the JSON's "threads" and "setup" per side):
  ours_workers_N          bench/data/pipeline_sample_bench CONFIG N (the loop of `fluxvla data
                          bench`, one process per run): loader.num_workers N (0: batches prepared
                          on the calling thread; N >= 1: N loader threads), 1 decoder thread per
                          reader, decoders kept open (LeRobotDataset's default max_open_videos 64).
                          One warm-up batch, then --samples / 8 timed batches (see the tool's
                          header for what is timed with 0 and with >= 1 workers). Measured against
                          `fluxvla data bench --workers 0` on the same dataset, interleaved: 619-659
                          vs 649-672 samples/s (the digests between batches cost it ~2-5%).
  python_1_thread         numpy + PIL + PyAV + `tokenizers`, one Python thread: pyarrow tables
                          (bench/data/lerobot_sample_bench.py's PythonBaseline), PyAV decoding as
                          LeRobot does (open, seek, decode and RGB-convert forward, close, per
                          camera per sample), numpy normalization and padding, PIL resize
                          (BILINEAR), numpy [-1, 1] CHW, the same prompt string, `tokenizers`
                          encoding, np.stack collation; 1 decoder thread.
  python_default_threads  the same with PyAV's default codec threading (LeRobot sets none).
  python_reuse_1_thread   the same with containers kept open (video_bench.py's PyAVReuse): the
                          same decoder caching as ours.
Both sides run with the CLI's allocator settings (glibc keeps freed buffers: keep_freed_memory).
Every side gets the same samples in the same batches: the warm-up batch and the timed batches are
the ones ours_workers_0's first run reports (the loader's shuffled epoch order, the same for any
worker count). What still differs in the setups: Python loads its pyarrow tables in the
constructor (it computes the statistics from them) and keeps them; ours computes the statistics
with its own reader before timing, and each loader reader loads an episode table on first use
(the warm-up batch or a timed one). The ratio of record is ours_workers_0 / python_1_thread (one
thread each; LeRobot's decoding, which reopens per sample, against our default, which keeps
decoders open); ours_workers_0 / python_reuse_1_thread is the same-caching ratio.
Runs alternate (ABBA over --repeats: even repeats in the order above, odd repeats reversed);
per side the median run with min-max; ratios of medians with the paired per-repeat min-max.

Agreement (the run exits 1, after writing its JSON, when a check fails): ours_workers_0's first
run dumps every timed batch. Every ours run (any worker count) must return the same indices and
bit-identical batches (per-batch, per-key digests; the loader promises this for any thread
count). Every Python run's every timed batch is compared with the dump, key by key: the same keys,
shapes, integer / bool / string values identical; float keys within FLOAT_TOLERANCE (see there:
measured differences, with margin). `--plant-disagreement` perturbs one action value of the
first Python run's first timed batch, and the action digest of batch 0 in the first run of the
second worker count, before the comparisons (tests both checks).

usage: bench/data/pipeline_bench.py [--build-dir build] [--samples 200] [--repeats 3] [--out FILE]
"""
import argparse
import ctypes
import json
import os
import pathlib
import platform
import statistics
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
from lerobot_sample_bench import CAMERAS, PythonBaseline  # noqa: E402  (shared dataset reader)

REPO = pathlib.Path(__file__).resolve().parents[2]
CONFIG = REPO / "configs" / "_base_" / "datasets" / "bench_pi0_pipeline.yaml"
EPISODES, LENGTH, HORIZON, PAD_DIM, OUT_SIZE, MAX_LEN, BATCH, STATE_BINS = 4, 100, 50, 32, 224, 48, 8, 256
EPS = 1e-6

# Float keys: the largest |ours - Python| a run may show, per key. Measured (both variants, every
# timed batch of 3+ runs, 2026-12-17): 0 for every float key — both sides compute the same float64
# statistics, the same formulas rounded once to float32, the same bilinear fixed-point resize
# (ours is exact to Pillow's, tests/interop/test_image_ops.py) and the same libdav1d pixels.
# Margins: normalized state / action 2e-6 (tests/interop/test_data_pipeline.py's tolerance:
# float32 rounding of |x| <= ~8 is <= 5e-7, so a few ulps of a different summation order pass,
# a wrong statistic (>= 1e-3 here) does not); images one pixel level (2 / 255 after [-1, 1]
# scaling, plus float32 rounding: the bound between two swscale builds' YUV -> RGB rounding that
# bench/io/video_bench.py allows; a wrong frame or resize differs by tens of levels).
FLOAT_TOLERANCE = {"observation.state": 2e-6, "action": 2e-6, "timestamp": 0.0,
                   "observation.images.top": 2.0 / 255.0 + 1e-6, "observation.images.wrist": 2.0 / 255.0 + 1e-6}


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

    def __init__(self, root, threads, tokenizer_path, reuse=False):
        super().__init__(root, threads, reuse)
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
        s["source"] = "default"  # the normalization group (stats_group; one here)
        s["observation.state_is_pad"] = np.zeros(1, bool)
        for c in CAMERAS:
            s[c] = self.frame(self.root / videos[c][0], videos[c][1] + t)[None]  # [1, H, W, 3]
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
        out = {k: [x[k] for x in samples] for k in ("task", "prompt", "source")}
        for k in samples[0]:
            if k not in out:
                out[k] = np.stack([x[k] for x in samples])
        return out


def keep_freed_memory():
    """Ours' allocator settings (pipeline_sample_bench's and the CLI's main()) for this process.

    glibc then keeps freed sample buffers (no munmap below 64 MB, no trim below 512 MB), so they do
    not page-fault again. Without it the Python baseline's speed depends on what ran before it in
    the process (glibc raises its mmap threshold after the first large free): measured 184-195
    samples/s cold vs 222-285 with these settings (224x224 variant, 2026-12-17).
    """
    libc = ctypes.CDLL("libc.so.6")
    m_trim_threshold, m_mmap_threshold = -1, -3  # malloc.h
    if libc.mallopt(m_mmap_threshold, 64 << 20) != 1 or libc.mallopt(m_trim_threshold, 512 << 20) != 1:
        sys.exit("pipeline_bench: mallopt failed")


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
            "load_average": os.getloadavg(), "python": platform.python_version(), "numpy": np.__version__,
            "pillow": PIL.__version__, "pyav": av.__version__, "pyarrow": pyarrow.__version__,
            "tokenizers": tokenizers.__version__}


def run_ours(tool, workers, batches, sets, dump=None):
    cmd = [str(tool), str(CONFIG), str(workers), str(batches), str(dump) if dump else "-", *sets]
    return json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)


class OursDump:
    """ours_workers_0's first-run batches (pipeline_sample_bench's DUMP.raw / DUMP.json)."""

    def __init__(self, prefix):
        self.raw = np.memmap(f"{prefix}.raw", dtype=np.uint8, mode="r")
        self.layout = json.loads(pathlib.Path(f"{prefix}.json").read_text())["batches"]

    def batch(self, b):
        out = {}
        for key, v in self.layout[b].items():
            if isinstance(v, list):
                out[key] = v
            else:
                dtype = np.bool_ if v["dtype"] == "bool" else np.dtype(v["dtype"])
                out[key] = self.raw[v["offset"]:v["offset"] + v["nbytes"]].view(dtype).reshape(v["shape"])
        return out


def new_stats():
    return {"batches_compared": 0, "keys_only_ours": [], "keys_only_python": [], "shape_mismatches": [],
            "exact_keys_differing": {}, "float_max_abs_diff": {}, "float_keys_over_tolerance": []}


def compare_batch(ours, theirs, stats):
    stats["batches_compared"] += 1
    for k in sorted(set(ours) - set(theirs)):
        if k not in stats["keys_only_ours"]:
            stats["keys_only_ours"].append(k)
    for k in sorted(set(theirs) - set(ours)):
        if k not in stats["keys_only_python"]:
            stats["keys_only_python"].append(k)
    for k in sorted(set(ours) & set(theirs)):
        a, b = ours[k], theirs[k]
        if isinstance(a, list) or isinstance(b, list):  # string lists (task, prompt): identical
            if list(a) != list(b):
                stats["exact_keys_differing"][k] = stats["exact_keys_differing"].get(k, 0) + 1
            continue
        b = np.asarray(b)
        if tuple(a.shape) != tuple(b.shape):
            if k not in stats["shape_mismatches"]:
                stats["shape_mismatches"].append(k)
            continue
        if k in FLOAT_TOLERANCE:
            diff = float(np.abs(a.astype(np.float64) - b.astype(np.float64)).max()) if a.size else 0.0
            stats["float_max_abs_diff"][k] = max(stats["float_max_abs_diff"].get(k, 0.0), diff)
            if diff > FLOAT_TOLERANCE[k] and k not in stats["float_keys_over_tolerance"]:
                stats["float_keys_over_tolerance"].append(k)
        elif not np.array_equal(a.astype(np.float64), b.astype(np.float64)):  # ids, masks, indices
            stats["exact_keys_differing"][k] = stats["exact_keys_differing"].get(k, 0) + 1


def stats_ok(s):
    return not (s["keys_only_ours"] or s["keys_only_python"] or s["shape_mismatches"] or s["exact_keys_differing"]
                or s["float_keys_over_tolerance"])


def run_python(root, threads, reuse, tokenizer_path, warmup_index, index, dump, planted):
    baseline = PythonPipeline(root, threads, tokenizer_path, reuse)
    baseline.batch(warmup_index)  # warm-up, as ours (not compared)
    stats = new_stats()
    seconds = 0.0
    cpu0, wall0 = time.process_time(), time.perf_counter()
    for b, indices in enumerate(index):
        start = time.perf_counter()
        batch = baseline.batch(indices)
        seconds += time.perf_counter() - start
        if planted and b == 0:
            batch["action"] = batch["action"].copy()
            batch["action"].reshape(-1)[0] += np.float32(1e-3)  # a planted disagreement
        compare_batch(dump.batch(b), batch, stats)
    cpu_over_wall = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
    baseline.close()
    return {"seconds": seconds, "cpu_over_wall_incl_compare": cpu_over_wall, "agreement": stats}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--build-dir", default="build")
    parser.add_argument("--samples", type=int, default=200, help="timed samples (a multiple of the batch size 8)")
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=None)
    parser.add_argument("--plant-disagreement", action="store_true",
                        help="perturb one Python action value and one ours digest before the comparisons "
                             "(tests both checks)")
    args = parser.parse_args()
    keep_freed_memory()
    if 0 not in args.workers:
        sys.exit("pipeline_bench: --workers must include 0 (its first run is the reference dump)")
    build = pathlib.Path(args.build_dir).resolve()
    tool, writer = build / "bench" / "data" / "pipeline_sample_bench", build / "bench" / "data" / "lerobot_sample_bench"
    for path in (tool, writer):
        if not path.exists():
            sys.exit(f"missing {path}: build the project first")
    batches = args.samples // BATCH
    ours_sides = [f"ours_workers_{w}" for w in args.workers]
    threads = {**{f"ours_workers_{w}": {"loader_threads": w, "decoder_threads_per_reader": 1,
                                         "note": "0: on the calling thread" if w == 0 else
                                                 f"{w} loader threads, the calling thread consumes"}
                  for w in args.workers},
               "python_1_thread": {"python_threads": 1, "decoder_threads": 1},
               "python_default_threads": {"python_threads": 1, "decoder_threads": "PyAV default (0: one per core)"},
               "python_reuse_1_thread": {"python_threads": 1, "decoder_threads": 1}}
    setup = {**{s: "pipeline built before timing (metadata, computed statistics, tokenizer); one warm-up batch "
                   "(opens the readers' decoders, loads tables); decoders kept open (max_open_videos 64); tables "
                   "loaded per reader on first use and kept" for s in ours_sides},
             "python_1_thread": "PythonPipeline built before timing (metadata, pyarrow tables loaded and kept, "
                                "statistics, tokenizer); one warm-up batch; per camera per sample a container is "
                                "opened, seeked, decoded forward with every frame RGB-converted, and closed (LeRobot's "
                                "pyav path): unlike ours, nothing kept open",
             "python_default_threads": "as python_1_thread, PyAV's default codec threading",
             "python_reuse_1_thread": "as python_1_thread, but containers opened on first use (warm-up batch) and "
                                      "kept, seek per sample, only the returned frame converted: ours' caching"}
    results = {"benchmark": "pi0_sample_pipeline", "command": " ".join(sys.argv),
               "allocator": "both sides: glibc mallopt M_MMAP_THRESHOLD 64 MB, M_TRIM_THRESHOLD 512 MB (the CLI's)",
               "config": str(CONFIG.relative_to(REPO)), "episodes": EPISODES,
               "episode_length": LENGTH, "cameras": len(CAMERAS), "action_horizon": HORIZON, "pad_dim": PAD_DIM,
               "max_length": MAX_LEN, "batch_size": BATCH, "timed_samples": batches * BATCH, "warmup_batches": 1,
               "repeats": args.repeats, "machine_info": machine_info(), "threads": threads, "setup": setup,
               "timing": "per run the timed batches summed (ours: see bench/data/pipeline_sample_bench.cc; Python: "
                         "the batch() calls, comparison excluded); median run per side with min-max; runs "
                         "alternated (ABBA over repeats)",
               "float_tolerance": FLOAT_TOLERANCE, "variants": {}}
    all_ok = True
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        tokenizer_path = tmp / "tokenizer.json"
        train_tokenizer(tokenizer_path)
        for name, camera_size in [("cameras_224_no_resize", 224), ("cameras_256_resize_to_224", 256)]:
            root = tmp / f"ds{camera_size}"
            subprocess.run([str(writer), "write", str(root), "v3.0", str(EPISODES), str(LENGTH), str(camera_size)], check=True,
                           env={"SVT_LOG": "1", "PATH": "/usr/bin:/bin"}, stdout=subprocess.DEVNULL)
            sets = [f"data.dataset.root={root}", f"tokenizer_path={tokenizer_path}"]
            dump_prefix = tmp / f"{name}_dump"
            first = run_ours(tool, 0, batches, sets, dump_prefix)
            dump = OursDump(dump_prefix)
            warmup_index, index = first["warmup_index"], first["index"]
            sides = {s: (lambda w: lambda: run_ours(tool, w, batches, sets))(w) for s, w in zip(ours_sides, args.workers)}
            sides["python_1_thread"] = lambda: run_python(root, 1, False, tokenizer_path, warmup_index, index, dump,
                                                          args.plant_disagreement)
            sides["python_default_threads"] = lambda: run_python(root, None, False, tokenizer_path, warmup_index, index,
                                                                 dump, False)
            sides["python_reuse_1_thread"] = lambda: run_python(root, 1, True, tokenizer_path, warmup_index, index,
                                                                dump, False)
            order = list(sides)
            runs = {k: [] for k in order}
            runs["ours_workers_0"].append(first)
            planted_done = False
            for r in range(args.repeats):
                for k in (order if r % 2 == 0 else order[::-1]):
                    if r == 0 and k == "ours_workers_0":
                        continue  # the dumping run above is repeat 0's ours_workers_0
                    runs[k].append(sides[k]())
                    if k == "python_1_thread" and not planted_done:
                        planted_done = True
                        sides[k] = lambda: run_python(root, 1, False, tokenizer_path, warmup_index, index, dump, False)
            row = {"camera_size": camera_size, "resize": camera_size != OUT_SIZE}
            for k in order:
                secs = [x["seconds"] for x in runs[k]]
                med = statistics.median(secs)
                n = batches * BATCH
                row[k] = {"samples_per_s": n / med, "samples_per_s_min": n / max(secs),
                          "samples_per_s_max": n / min(secs), "seconds_runs": secs,
                          "threads": threads[k], "setup": setup[k]}
                if k.startswith("ours"):
                    row[k]["next_seconds_runs"] = [x["next_seconds"] for x in runs[k]]
                    row[k]["loop_seconds_runs"] = [x["loop_seconds"] for x in runs[k]]
                    row[k]["digest_seconds_runs"] = [x["digest_seconds"] for x in runs[k]]
                else:
                    row[k]["cpu_over_wall_incl_compare"] = [x["cpu_over_wall_incl_compare"] for x in runs[k]]

            def ratio(ours, theirs, label):
                paired = [b["seconds"] / a["seconds"] for a, b in zip(runs[ours], runs[theirs])]
                return {"what": label, "ratio_of_medians": row[ours]["samples_per_s"] / row[theirs]["samples_per_s"],
                        "per_repeat_min": min(paired), "per_repeat_max": max(paired)}

            row["ratios"] = {
                "ours_workers_0_vs_python_1_thread": ratio(
                    "ours_workers_0", "python_1_thread",
                    "THE ratio: one thread each; our default caching (decoders kept open) vs LeRobot's (reopen)"),
                "ours_workers_0_vs_python_reuse_1_thread": ratio(
                    "ours_workers_0", "python_reuse_1_thread", "one thread each, the same caching (kept open)"),
                "ours_workers_0_vs_python_default_threads": ratio(
                    "ours_workers_0", "python_default_threads",
                    "ours on one thread vs LeRobot's path with PyAV's default threads"),
            }
            for w in args.workers:
                if w > 0:
                    row["ratios"][f"ours_workers_{w}_vs_python_1_thread"] = ratio(
                        f"ours_workers_{w}", "python_1_thread",
                        f"not like for like: {w} loader threads vs one Python thread (context only)")
            if args.plant_disagreement and len(ours_sides) > 1:  # one run of another worker count differs
                d0 = runs[ours_sides[1]][0]["digests"]
                runs[ours_sides[1]][0]["digests"] = [{**d0[0], "action": d0[0]["action"] ^ 1}, *d0[1:]]
            ours_runs_differing = sum(not (x["index"] == index and x["warmup_index"] == warmup_index and
                                           x["digests"] == first["digests"]) for k in ours_sides for x in runs[k])
            ours_ok = ours_runs_differing == 0
            python = {}
            for k in order:
                if k.startswith("python"):
                    worst = new_stats()
                    for x in runs[k]:
                        a = x["agreement"]
                        worst["batches_compared"] = max(worst["batches_compared"], a["batches_compared"])
                        for f in ("keys_only_ours", "keys_only_python", "shape_mismatches", "float_keys_over_tolerance"):
                            worst[f] = sorted(set(worst[f]) | set(a[f]))
                        for f in ("exact_keys_differing", "float_max_abs_diff"):
                            for key, v in a[f].items():
                                worst[f][key] = max(worst[f].get(key, 0), v)
                    worst["runs_failing"] = sum(not stats_ok(x["agreement"]) for x in runs[k])
                    python[k] = worst
            python_ok = all(v["runs_failing"] == 0 and v["batches_compared"] == batches for v in python.values())
            row["agreement"] = {"ours_runs_bit_identical_same_batches": ours_ok, "ours_runs_differing": ours_runs_differing,
                                "python_vs_ours_worst_over_runs": python, "ok": bool(ours_ok and python_ok)}
            if args.plant_disagreement:
                row["agreement"]["planted"] = ("python_1_thread's first run: action[0] of timed batch 0 + 1e-3; "
                                               f"{ours_sides[1:2]}'s first run: batch 0's action digest ^ 1")
            all_ok &= row["agreement"]["ok"]
            results["variants"][name] = row
            print(f"{name}: " + ", ".join(f"{k} {row[k]['samples_per_s']:.0f}/s" for k in order) +
                  f"; x{row['ratios']['ours_workers_0_vs_python_1_thread']['ratio_of_medians']:.2f} vs python 1 thread"
                  f", x{row['ratios']['ours_workers_0_vs_python_reuse_1_thread']['ratio_of_medians']:.2f} vs reuse"
                  f"; agree {row['agreement']['ok']}", flush=True)
            del dump
    results["agreement_ok"] = all_ok
    text = json.dumps(results, indent=2)
    if args.out:
        pathlib.Path(args.out).write_text(text + "\n")
    else:
        print(text)
    if not all_ok:
        print("pipeline_bench: the two sides disagree (see variants.*.agreement)", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
