#!/usr/bin/env python3
"""LeRobot random-access sample throughput: fluxvla vs a Python baseline, same samples, one run.

A sample = observation.state at t, the action window t .. t+H-1 (H = 50, clamped to the
episode), and two 224x224 AV1 camera frames at t — what a pi0-style training loader asks for.
Baseline, the way LeRobot's pyav backend works: per sample, data rows from pyarrow tables that
are loaded once and kept (LeRobot memory-maps its HF dataset, so row access is cheap) and, per
camera, a PyAV container opened, seeked to the keyframe before t and decoded forward to t with
every decoded frame converted to RGB (lerobot.datasets.video_utils.decode_video_frames_pyav).
Datasets (v2.1 and v3.0) are recorded by fluxvla's writer.

Variants (the JSON's "setup" and "threads" per side):
  fluxvla_cached          LeRobotDataset as configured by default: decoders kept open
                          (max_open_videos 64), 1 decoder thread
  fluxvla_reopen          max_open_videos 1: every camera decode opens a decoder (LeRobot's way)
  python_1_thread         LeRobot's path (open per camera per sample), 1 decoder thread
  python_default_threads  the same with PyAV's default threading (LeRobot sets no thread count)
  python_reuse_1_thread   containers kept open (video_bench.py's PyAVReuse), 1 decoder thread
Every timed run starts with nothing open and no table loaded: tables and (cached variants)
decoders are loaded on first use inside the run and kept; per run only the sample reads are
timed and summed. Like-for-like caching: fluxvla_cached vs python_reuse_1_thread and
fluxvla_reopen vs python_1_thread; fluxvla_cached vs python_* (reopen) compares our default
against LeRobot's default and is labelled so. Runs alternate (ABBA over --repeats).

Agreement (the run exits 1, after writing its JSON, when a check fails): the first fluxvla_cached
run dumps every array it returns; every fluxvla run must be bit-identical to it (per-sample
digests), and every Python run, sample by sample: state and action bytes identical (tolerance 0:
both sides copy the same float32 values out of the same Parquet file, no arithmetic), both camera
frames within 1 level (AV1 decoding is bit-exact by specification; the two swscale builds'
fixed-point YUV -> RGB rounding may differ by one level; see bench/io/video_bench.py). Measured
2026-12-17: state / action identical and frames identical (0 levels) on every sample of every run.
`--plant-disagreement` perturbs one Python action value and one fluxvla_reopen digest before the
comparisons (tests both checks).

usage: bench/data/lerobot_sample_bench.py [--build-dir build] [--samples 300] [--repeats 3] [--out FILE]
"""
import argparse
import json
import os
import pathlib
import platform
import subprocess
import statistics
import sys
import tempfile
import time

import av
import numpy as np
import pyarrow.parquet as pq

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "io"))
from video_bench import PyAVReuse, pyav_lerobot  # noqa: E402  (LeRobot's pyav path and the tuned loop)

EPISODES, LENGTH, SIZE, HORIZON = 8, 150, 224, 50
CAMERAS = ["observation.images.top", "observation.images.wrist"]
PIXEL_TOLERANCE = 1  # levels (see the docstring)


def pyav_frame(path, t, threads):
    return pyav_lerobot(path, [t], threads=threads)[0]


class PythonBaseline:
    def __init__(self, root, threads, reuse=False):
        self.threads = threads  # None: PyAV's default threading, as LeRobot leaves it
        self.reuse = PyAVReuse(threads) if reuse else None  # containers kept open
        self.root = pathlib.Path(root)
        self.info = json.loads((self.root / "meta/info.json").read_text())
        self.v3 = self.info["codebase_version"].startswith("v3")
        self.episodes = []  # (from, to, data file, {camera: (video file, from_timestamp)})
        if self.v3:
            for f in sorted((self.root / "meta/episodes").rglob("*.parquet")):
                for row in pq.read_table(f).to_pylist():
                    data = self.info["data_path"].format(chunk_index=row["data/chunk_index"], file_index=row["data/file_index"])
                    videos = {c: (self.info["video_path"].format(video_key=c, chunk_index=row[f"videos/{c}/chunk_index"],
                                                                 file_index=row[f"videos/{c}/file_index"]),
                                  row[f"videos/{c}/from_timestamp"]) for c in CAMERAS}
                    self.episodes.append((row["dataset_from_index"], row["dataset_to_index"], data, videos))
        else:
            start = 0
            for line in (self.root / "meta/episodes.jsonl").read_text().splitlines():
                e = json.loads(line)
                chunk = e["episode_index"] // self.info["chunks_size"]
                data = self.info["data_path"].format(episode_chunk=chunk, episode_index=e["episode_index"])
                videos = {c: (self.info["video_path"].format(episode_chunk=chunk, video_key=c, episode_index=e["episode_index"]), 0.0)
                          for c in CAMERAS}
                self.episodes.append((start, start + e["length"], data, videos))
                start += e["length"]
        self.tables = {}
        self.starts = np.array([e[0] for e in self.episodes])

    def columns(self, data_file):
        if data_file not in self.tables:
            t = pq.read_table(self.root / data_file)
            self.tables[data_file] = {k: np.stack(t.column(k).to_numpy(zero_copy_only=False)) if k in ("observation.state", "action")
                                      else t.column(k).to_numpy() for k in ["observation.state", "action", "timestamp", "index"]}
        return self.tables[data_file]

    def frame(self, path, t):
        if self.reuse is not None:
            return self.reuse.decode(path, [t])[0]
        return pyav_frame(path, t, self.threads)

    def close(self):
        if self.reuse is not None:
            self.reuse.close()

    def sample(self, q):
        """(state [14], action [HORIZON, 14], top [H, W, 3], wrist [H, W, 3])."""
        e = int(np.searchsorted(self.starts, q, side="right") - 1)
        start, end, data_file, videos = self.episodes[e]
        cols = self.columns(data_file)
        row = int(q - cols["index"][0])
        state = cols["observation.state"][row]
        last = end - start - 1
        window = [min(row - (start - cols["index"][0]) + h, last) + (start - cols["index"][0]) for h in range(HORIZON)]
        action = cols["action"][window]
        t = float(cols["timestamp"][row])
        images = [self.frame(self.root / videos[c][0], videos[c][1] + t) for c in CAMERAS]
        return (state, action, *images)


class OursDump:
    """fluxvla_cached's first-run arrays, per sample: state, action, top, wrist bytes."""

    def __init__(self, path, num_samples, state_dim=14):
        self.data = np.fromfile(path, dtype=np.uint8)
        self.sizes = [state_dim * 4, HORIZON * state_dim * 4, SIZE * SIZE * 3, SIZE * SIZE * 3]
        self.stride = sum(self.sizes)
        self.complete = self.data.size == self.stride * num_samples

    def compare(self, i, arrays, stats):
        off = i * self.stride
        for k, (a, n) in enumerate(zip(arrays, self.sizes)):
            ref = self.data[off:off + n]
            off += n
            b = np.ascontiguousarray(a).reshape(-1).view(np.uint8)
            if b.size != n:
                stats["shape_mismatches"] += 1
                continue
            if k < 2:  # state, action: the same float32 values, bytes must be identical
                stats["state_action_samples_differing"] += bool((b != ref).any())
            else:
                diff = int(np.abs(b.astype(np.int16) - ref.astype(np.int16)).max())
                stats["image_max_abs_diff"] = max(stats["image_max_abs_diff"], diff)
                stats["image_frames_not_identical"] += diff != 0
                stats["image_frames_over_tolerance"] += diff > PIXEL_TOLERANCE


def run_python(root, queries, threads, reuse, dump, planted):
    baseline = PythonBaseline(root, threads, reuse)
    stats = {"state_action_samples_differing": 0, "image_max_abs_diff": 0, "image_frames_not_identical": 0,
             "image_frames_over_tolerance": 0, "shape_mismatches": 0}
    seconds = 0.0
    cpu0, wall0 = time.process_time(), time.perf_counter()
    for i, q in enumerate(queries):
        start = time.perf_counter()
        arrays = baseline.sample(int(q))
        seconds += time.perf_counter() - start
        if planted and i == 0:
            arrays = (arrays[0], arrays[1] + np.float32(1e-3), *arrays[2:])
        dump.compare(i, arrays, stats)
    cpu_over_wall = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
    baseline.close()
    return {"seconds": seconds, "cpu_over_wall_incl_compare": cpu_over_wall, "agreement": stats}


def run_ours(tool, root, qfile, mode, dump=None):
    cmd = [str(tool), "read", str(root), str(qfile), str(HORIZON), mode] + ([str(dump)] if dump else [])
    return json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)


SETUP = {
    "fluxvla_cached": "LeRobotDataset defaults: decoders opened on first use inside the timed run and kept "
                      "(max_open_videos 64); episode tables loaded on first use and kept",
    "fluxvla_reopen": "max_open_videos 1: every camera decode opens a new decoder (the evicted one is closed), "
                      "timed; episode tables loaded on first use and kept",
    "python_1_thread": "LeRobot's pyav path: a container opened, seeked, decoded forward with RGB conversion of "
                       "every frame and closed per camera per sample, timed; pyarrow tables loaded on first use "
                       "and kept",
    "python_default_threads": "as python_1_thread, PyAV's default codec threading",
    "python_reuse_1_thread": "containers opened on first use inside the timed run and kept (PyAVReuse: seek per "
                             "query, RGB conversion of the returned frame only); pyarrow tables as above",
}
THREADS = {"fluxvla_cached": 1, "fluxvla_reopen": 1, "python_1_thread": 1,
           "python_default_threads": "PyAV default (0: one per core)", "python_reuse_1_thread": 1}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--build-dir", default="build")
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=None)
    parser.add_argument("--plant-disagreement", action="store_true",
                        help="perturb one Python action value and one fluxvla_reopen digest before the "
                             "comparisons (tests both checks)")
    args = parser.parse_args()
    tool = pathlib.Path(args.build_dir) / "bench" / "data" / "lerobot_sample_bench"
    if not tool.exists():
        sys.exit(f"missing {tool}: build the project first")
    results = {"benchmark": "lerobot_random_access_samples", "command": " ".join(sys.argv),
               "episodes": EPISODES, "episode_length": LENGTH, "camera_size": SIZE, "cameras": len(CAMERAS),
               "action_horizon": HORIZON, "samples": args.samples, "repeats": args.repeats,
               "pyav_version": av.__version__, "machine": platform.machine(), "cpus": os.cpu_count(),
               "load_average": os.getloadavg(), "threads": THREADS, "setup": SETUP,
               "timing": "per run the sample reads summed; median run per variant with min-max; runs alternated "
                         "(ABBA over repeats)",
               "versions": {}}
    rng = np.random.default_rng(0)
    queries = rng.integers(0, EPISODES * LENGTH, size=args.samples)
    all_ok = True
    with tempfile.TemporaryDirectory() as tmp:
        qfile = pathlib.Path(tmp) / "queries.txt"
        qfile.write_text("\n".join(map(str, queries)) + "\n")
        for version in ["v2.1", "v3.0"]:
            root = pathlib.Path(tmp) / version
            subprocess.run([str(tool), "write", str(root), version, str(EPISODES), str(LENGTH), str(SIZE)], check=True,
                           env={"SVT_LOG": "1", "PATH": "/usr/bin:/bin"})
            dump_path = pathlib.Path(tmp) / f"{version}.raw"
            first = run_ours(tool, root, qfile, "cached", dump_path)
            dump = OursDump(dump_path, args.samples)
            sides = {
                "fluxvla_cached": lambda: run_ours(tool, root, qfile, "cached"),
                "fluxvla_reopen": lambda: run_ours(tool, root, qfile, "reopen"),
                "python_1_thread": lambda: run_python(root, queries, 1, False, dump, args.plant_disagreement),
                "python_default_threads": lambda: run_python(root, queries, None, False, dump, False),
                "python_reuse_1_thread": lambda: run_python(root, queries, 1, True, dump, False),
            }
            order = list(sides)
            runs = {k: [] for k in order}
            runs["fluxvla_cached"].append(first)
            for r in range(args.repeats):
                for k in (order if r % 2 == 0 else order[::-1]):
                    if r == 0 and k == "fluxvla_cached":
                        continue  # the dumping run above is repeat 0's fluxvla_cached
                    runs[k].append(sides[k]())
            row = {}
            for k in order:
                secs = [x["seconds"] for x in runs[k]]
                med = statistics.median(secs)
                row[k] = {"samples_per_s": args.samples / med, "samples_per_s_min": args.samples / max(secs),
                          "samples_per_s_max": args.samples / min(secs), "seconds_runs": secs,
                          "threads": THREADS[k], "setup": SETUP[k]}
                if k.startswith("python"):
                    row[k]["cpu_over_wall_incl_compare"] = [x["cpu_over_wall_incl_compare"] for x in runs[k]]

            def ratio(ours, theirs, label):
                paired = [b["seconds"] / a["seconds"] for a, b in zip(runs[ours], runs[theirs])]
                return {"what": label, "ratio_of_medians": row[ours]["samples_per_s"] / row[theirs]["samples_per_s"],
                        "per_repeat_min": min(paired), "per_repeat_max": max(paired)}

            row["ratios"] = {
                "cached_vs_python_reuse_1_thread": ratio("fluxvla_cached", "python_reuse_1_thread",
                                                         "same caching (decoders kept open), 1 thread each"),
                "reopen_vs_python_1_thread": ratio("fluxvla_reopen", "python_1_thread",
                                                   "same caching (open per decode), 1 thread each"),
                "cached_vs_python_1_thread": ratio("fluxvla_cached", "python_1_thread",
                                                   "our default (kept open) vs LeRobot's path (reopen), 1 thread each"),
                "cached_vs_python_default_threads": ratio(
                    "fluxvla_cached", "python_default_threads",
                    "our default (kept open, 1 thread) vs LeRobot as it runs (reopen, PyAV default threads)"),
            }
            if args.plant_disagreement:  # one fluxvla_reopen run's first sample reads differently
                d0 = runs["fluxvla_reopen"][0]["digests"]
                runs["fluxvla_reopen"][0]["digests"] = [[d0[0][0] ^ 1, *d0[0][1:]], *d0[1:]]
            ours_runs_differing = sum(x["digests"] != first["digests"] for k in ("fluxvla_cached", "fluxvla_reopen")
                                      for x in runs[k])
            ours_ok = dump.complete and ours_runs_differing == 0
            python = {k: {f: max(x["agreement"][f] for x in runs[k]) for f in runs[k][0]["agreement"]}
                      for k in order if k.startswith("python")}
            python_ok = all(v["state_action_samples_differing"] == 0 and v["image_frames_over_tolerance"] == 0 and
                            v["shape_mismatches"] == 0 for v in python.values())
            row["agreement"] = {"fluxvla_runs_bit_identical": ours_ok, "fluxvla_runs_differing": ours_runs_differing,
                                "python_vs_fluxvla_worst_over_runs": python,
                                "image_tolerance_levels": PIXEL_TOLERANCE, "state_action_tolerance": 0,
                                "ok": bool(ours_ok and python_ok)}
            all_ok &= row["agreement"]["ok"]
            results["versions"][version] = row
            print(f"{version}: " + ", ".join(f"{k} {row[k]['samples_per_s']:.0f}/s" for k in order) +
                  f"; agree {row['agreement']['ok']}", flush=True)
    results["agreement_ok"] = all_ok
    text = json.dumps(results, indent=2)
    print(text)
    if args.out:
        pathlib.Path(args.out).write_text(text + "\n")
    if not all_ok:
        print("lerobot_sample_bench: the two sides disagree (see versions.*.agreement)", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
