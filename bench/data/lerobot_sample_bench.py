#!/usr/bin/env python3
"""LeRobot random-access sample throughput: fluxvla vs a Python baseline, same samples, one run.

A sample = observation.state at t, the action window t .. t+H-1 (H = 50, clamped to the
episode), and two 224x224 AV1 camera frames at t — what a pi0-style training loader asks for.
Baseline, the way LeRobot's pyav backend works: per sample, data rows from pyarrow tables that
are loaded once and kept (LeRobot memory-maps its HF dataset, so row access is cheap) and, per
camera, a PyAV container opened, seeked to the keyframe before t and decoded forward to t with
every decoded frame converted to RGB (lerobot.datasets.video_utils.decode_video_frames_pyav).
Datasets (v2.1 and v3.0) are recorded by fluxvla's writer. Ours uses one decoder thread; the
baseline runs twice: with one decoder thread, and with PyAV's default threading (what LeRobot
gets, as it does not set a thread count).

usage: bench/data/lerobot_sample_bench.py [--build-dir build] [--samples 300] [--out FILE]
"""
import argparse
import json
import pathlib
import platform
import subprocess
import sys
import tempfile
import time

import av
import numpy as np
import pyarrow.parquet as pq

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "io"))
from video_bench import pyav_lerobot  # noqa: E402  (LeRobot's pyav decode path, shared with the video bench)

EPISODES, LENGTH, SIZE, HORIZON = 8, 150, 224, 50
CAMERAS = ["observation.images.top", "observation.images.wrist"]


def pyav_frame(path, t, threads):
    return pyav_lerobot(path, [t], threads=threads)[0]


class PythonBaseline:
    def __init__(self, root, threads):
        self.threads = threads  # None: PyAV's default threading, as LeRobot leaves it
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

    def sample(self, q):
        e = int(np.searchsorted(self.starts, q, side="right") - 1)
        start, end, data_file, videos = self.episodes[e]
        cols = self.columns(data_file)
        row = int(q - cols["index"][0])
        state = cols["observation.state"][row]
        last = end - start - 1
        window = [min(row - (start - cols["index"][0]) + h, last) + (start - cols["index"][0]) for h in range(HORIZON)]
        action = cols["action"][window]
        t = float(cols["timestamp"][row])
        images = [pyav_frame(self.root / videos[c][0], videos[c][1] + t, self.threads) for c in CAMERAS]
        return images[0][1000 // (SIZE * 3), (1000 // 3) % SIZE, 1000 % 3] + images[1].ravel()[7] + action.ravel()[3] + state[0]


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--build-dir", default="build")
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    tool = pathlib.Path(args.build_dir) / "bench" / "data" / "lerobot_sample_bench"
    if not tool.exists():
        sys.exit(f"missing {tool}: build the project first")
    results = {"benchmark": "lerobot_random_access_samples", "episodes": EPISODES, "episode_length": LENGTH,
               "camera_size": SIZE, "cameras": len(CAMERAS), "action_horizon": HORIZON, "samples": args.samples,
               "pyav_version": av.__version__, "machine": platform.machine(),
               "threads": {"fluxvla": 1, "python_1_thread": 1, "python_default_threads": "PyAV default"}, "versions": {}}
    rng = np.random.default_rng(0)
    queries = rng.integers(0, EPISODES * LENGTH, size=args.samples)
    with tempfile.TemporaryDirectory() as tmp:
        qfile = pathlib.Path(tmp) / "queries.txt"
        qfile.write_text("\n".join(map(str, queries)) + "\n")
        for version in ["v2.1", "v3.0"]:
            root = pathlib.Path(tmp) / version
            subprocess.run([str(tool), "write", str(root), version, str(EPISODES), str(LENGTH), str(SIZE)], check=True,
                           env={"SVT_LOG": "1", "PATH": "/usr/bin:/bin"})
            ours = json.loads(subprocess.run([str(tool), "read", str(root), str(qfile), str(HORIZON)], check=True,
                                             capture_output=True, text=True).stdout)
            row = {"fluxvla_samples_per_s": args.samples / ours["seconds"], "checksums": [ours["checksum"]]}
            for label, threads in [("python_1_thread", 1), ("python_default_threads", None)]:
                baseline = PythonBaseline(root, threads)
                start = time.perf_counter()
                checksum = 0.0
                for q in queries:
                    checksum += float(baseline.sample(int(q)))
                theirs = time.perf_counter() - start
                row[f"{label}_samples_per_s"] = args.samples / theirs
                row[f"speed_ratio_vs_{label}"] = theirs / ours["seconds"]
                row["checksums"].append(checksum)
            results["versions"][version] = row
    text = json.dumps(results, indent=2)
    print(text)
    if args.out:
        pathlib.Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
