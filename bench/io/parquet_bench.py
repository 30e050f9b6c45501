#!/usr/bin/env python3
"""Parquet decode: fluxvla vs pyarrow (one thread) on the same LeRobot-like file, one run.

The file: 100k rows of observation.state and action (float32[14], fixed_size_list as LeRobot
records them), timestamp (float32), frame_index / episode_index / index / task_index (int64),
written by pyarrow with LeRobot's defaults (snappy, dictionary, 1000-row groups... here
row_group_size rows). Both readers decode every column of every row group; each is timed
REPEAT times in turn and the median is reported. Writes JSON to --out (and stdout).

usage: bench/io/parquet_bench.py [--build-dir build] [--rows 100000] [--repeat 15] [--out FILE]
"""
import argparse
import json
import pathlib
import platform
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq


def make_file(path, rows, row_group_size):
    rng = np.random.default_rng(0)
    episode_length = 400
    frame = np.arange(rows) % episode_length
    table = pa.table({
        "observation.state": pa.FixedSizeListArray.from_arrays(pa.array(rng.normal(size=rows * 14).astype(np.float32)), 14),
        "action": pa.FixedSizeListArray.from_arrays(pa.array(rng.normal(size=rows * 14).astype(np.float32)), 14),
        "timestamp": pa.array((frame / 30.0).astype(np.float32)),
        "frame_index": pa.array(frame.astype(np.int64)),
        "episode_index": pa.array((np.arange(rows) // episode_length).astype(np.int64)),
        "index": pa.array(np.arange(rows, dtype=np.int64)),
        "task_index": pa.array((np.arange(rows) // episode_length % 5).astype(np.int64)),
    })
    pq.write_table(table, path, compression="snappy", row_group_size=row_group_size)
    return table


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--build-dir", default="build")
    parser.add_argument("--rows", type=int, default=100_000)
    parser.add_argument("--row-group-size", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    tool = pathlib.Path(args.build_dir) / "bench" / "io" / "parquet_decode_bench"
    if not tool.exists():
        sys.exit(f"missing {tool}: build the project first (scripts/bootstrap)")
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "lerobot_like.parquet"
        make_file(path, args.rows, args.row_group_size)
        pa.set_cpu_count(1)
        pa.set_io_thread_count(1)
        ours, theirs = [], []
        for _ in range(3):  # rounds alternate between the two so machine noise hits both alike
            run = subprocess.run([str(tool), str(path), str(args.repeat)], capture_output=True, text=True, check=True)
            ours += json.loads(run.stdout)["seconds"]
            for _ in range(args.repeat):
                start = time.perf_counter()
                table = pq.read_table(path, use_threads=False)
                theirs.append(time.perf_counter() - start)
                assert table.num_rows == args.rows
        size = path.stat().st_size
    result = {
        "benchmark": "parquet_decode_lerobot_like",
        "rows": args.rows,
        "row_group_size": args.row_group_size,
        "file_bytes": size,
        "repeat": args.repeat,
        "fluxvla_median_s": statistics.median(ours),
        "pyarrow_median_s": statistics.median(theirs),
        "fluxvla_rows_per_s": args.rows / statistics.median(ours),
        "pyarrow_rows_per_s": args.rows / statistics.median(theirs),
        "speed_ratio_fluxvla_over_pyarrow": statistics.median(theirs) / statistics.median(ours),
        "pyarrow_version": pa.__version__,
        "threads": {"fluxvla": 1, "pyarrow": 1},
        "machine": platform.processor() or platform.machine(),
        "note": "both timed in-process per full read (open + footer + every column); medians over 3 alternating rounds",
    }
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        pathlib.Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
