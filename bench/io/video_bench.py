#!/usr/bin/env python3
"""Random-access video decode: fluxvla::io::VideoDecoder vs PyAV on the same files and queries.

Builds a LeRobot-like camera set (EPISODES episodes x FRAMES frames, SIZE x SIZE, 30 fps) with
our encoder using LeRobot's defaults (AV1: libsvtav1 yuv420p g=2 crf=30; H.264: libx264 same
g/crf), plus the v3 layout (episodes concatenated into one file). Then, per codec and access
pattern, the same query list goes to:
  ours_cached     bench/io/video_decode_bench, decoders kept open (VideoDecoderCache)
  ours_reopen     the same, a new decoder per query (what LeRobot's loader does)
  pyav_lerobot    LeRobot's PyAV path (lerobot.datasets.video_utils, torchvision "pyav"
                  backend semantics): open per query, seek to the first timestamp's keyframe,
                  decode and convert every frame to RGB until the last timestamp, pick nearest
  pyav_reuse      a tuned PyAV loop: containers kept open, seek per query, convert only the
                  frames returned
Decoder threads: 1 everywhere (the 2-core machine; a loader runs one worker per core), and
pyav_lerobot also with PyAV's default threading (thread_count 0 = one per core).
Every variant must return the same pixels: the sums of all decoded bytes are compared.

Patterns (LeRobot sampling): random_frame (shuffled loader, delta_timestamps [0]), window_2
(delta_timestamps [-1/fps, 0], clamped at the episode start), sequential (one episode in
order, e.g. stats or evaluation replay), v3_random (random frames of the concatenated file,
video time = from_timestamp + timestamp).

usage: bench/io/video_bench.py [--build-dir build] [--out video_bench.json] [--queries 200]
Needs the build's tests/io/media_tool and bench/io/video_decode_bench, and PyAV (the test venv).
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

import numpy as np
import av

FPS = 30


def make_episode(n, size, seed):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size].astype(np.float32)
    frames = np.empty((n, size, size, 3), dtype=np.uint8)
    for k in range(n):
        phase = 0.15 * k
        r = 128 + 100 * np.sin(x / 17 + phase)
        g = 128 + 100 * np.cos(y / 23 - phase)
        b = 128 + 80 * np.sin((x + y) / 31 + 2 * phase)
        img = np.stack([r, g, b], axis=-1) + rng.normal(0, 6, (size, size, 3))
        frames[k] = np.clip(img, 0, 255).astype(np.uint8)
    return frames


def build_dataset(tool, work, codec, episodes, frames, size):
    paths = []
    for e in range(episodes):
        npy = work / f"ep{e}.npy"
        if not npy.exists():
            np.save(npy, make_episode(frames, size, e))
        mp4 = work / f"{codec}_episode_{e:06d}.mp4"
        subprocess.run([str(tool), "encode-video", str(npy), str(mp4), codec, str(FPS)], check=True,
                       capture_output=True)
        paths.append(mp4)
    concat = work / f"{codec}_file-000.mp4"
    out = subprocess.run([str(tool), "concat-video", str(concat), *map(str, paths)], check=True,
                         capture_output=True, text=True)
    return paths, concat, json.loads(out.stdout)


def make_queries(pattern, rng, n, episodes, frames, segments):
    """[(file_index, [timestamps])]; file_index indexes episodes, or 0 for v3 (single file)."""
    out = []
    if pattern == "random_frame":
        for _ in range(n):
            out.append((int(rng.integers(episodes)), [int(rng.integers(frames)) / FPS]))
    elif pattern == "window_2":
        for _ in range(n):
            f = int(rng.integers(frames))
            out.append((int(rng.integers(episodes)), [max(f - 1, 0) / FPS, f / FPS]))
    elif pattern == "sequential":
        e = int(rng.integers(episodes))
        out = [(e, [f / FPS]) for f in range(min(n, frames))]
    elif pattern == "v3_random":
        for _ in range(n):
            e = int(rng.integers(episodes))
            out.append((0, [segments[e]["from_timestamp"] + int(rng.integers(frames)) / FPS]))
    return out


def write_query_file(path, files, queries):
    with open(path, "w") as f:
        f.write(f"files {len(files)}\n")
        for p in files:
            f.write(f"{p}\n")
        f.write(f"queries {len(queries)}\n")
        for i, ts in queries:
            f.write(f"{i} {len(ts)} " + " ".join(repr(t) for t in ts) + "\n")


def pyav_lerobot(path, timestamps, threads, tolerance_s=1e-4):
    container = av.open(str(path))
    stream = container.streams.video[0]
    if threads is not None:
        stream.codec_context.thread_count = threads
    first, last = min(timestamps), max(timestamps)
    container.seek(int(first / stream.time_base), stream=stream, backward=True, any_frame=False)
    loaded, times = [], []
    for frame in container.decode(stream):
        t = float(frame.pts * stream.time_base)
        loaded.append(frame.to_ndarray(format="rgb24"))
        times.append(t)
        if t >= last:
            break
    container.close()
    dist = np.abs(np.asarray(timestamps)[:, None] - np.asarray(times)[None, :])
    idx = dist.argmin(axis=1)
    if not (dist.min(axis=1) < tolerance_s).all():
        raise RuntimeError(f"{path}: frames not within tolerance for {timestamps}")
    return np.stack([loaded[i] for i in idx])


class PyAVReuse:
    def __init__(self, threads):
        self.threads = threads
        self.open = {}

    def decode(self, path, timestamps, tolerance_s=1e-4):
        if path not in self.open:
            c = av.open(str(path))
            s = c.streams.video[0]
            s.codec_context.thread_count = self.threads
            self.open[path] = (c, s)
        container, stream = self.open[path]
        wanted = sorted(timestamps)
        container.seek(int(wanted[0] / stream.time_base), stream=stream, backward=True, any_frame=False)
        out = {}
        prev = None
        it = container.decode(stream)
        for t_req in wanted:
            while True:
                if prev is not None and prev[0] >= t_req:
                    break
                frame = next(it, None)
                if frame is None:
                    break
                cand = (float(frame.pts * stream.time_base), frame)
                if prev is not None and abs(prev[0] - t_req) < abs(cand[0] - t_req) and prev[0] <= t_req <= cand[0]:
                    # prev is nearer; keep cand as the new position
                    out.setdefault(t_req, prev[1].to_ndarray(format="rgb24"))
                prev = cand
            if t_req not in out:
                if prev is None or abs(prev[0] - t_req) >= tolerance_s:
                    raise RuntimeError(f"{path}: no frame near {t_req}")
                out[t_req] = prev[1].to_ndarray(format="rgb24")
        return np.stack([out[t] for t in timestamps])

    def close(self):
        for c, _ in self.open.values():
            c.close()
        self.open = {}


def time_python(fn, queries, files, repeats):
    best, checksum, frames = float("inf"), 0, 0
    for _ in range(repeats):
        checksum, frames = 0, 0
        start = time.perf_counter()
        for i, ts in queries:
            arr = fn(files[i], ts)
            checksum += int(arr.sum(dtype=np.uint64))
            frames += arr.shape[0]
        best = min(best, time.perf_counter() - start)
    return {"seconds": best, "fps": frames / best, "checksum": checksum, "frames": frames}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--build-dir", default=os.environ.get("FLUXVLA_BUILD_DIR", "build"))
    parser.add_argument("--out", default="video_bench.json")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--frames", type=int, default=150)
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--queries", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--codecs", default="av1,h264")
    parser.add_argument("--patterns", default="random_frame,window_2,sequential,v3_random")
    args = parser.parse_args()
    build = pathlib.Path(args.build_dir)
    tool = build / "tests" / "io" / "media_tool"
    bench = build / "bench" / "io" / "video_decode_bench"
    for p in (tool, bench):
        if not p.exists():
            sys.exit(f"video_bench: {p} is not built")

    results = []
    with tempfile.TemporaryDirectory(prefix="fluxvla-video-bench-") as tmp:
        work = pathlib.Path(tmp)
        for codec in args.codecs.split(","):
            episodes, concat, segments = build_dataset(tool, work, codec, args.episodes, args.frames, args.size)
            for pattern in args.patterns.split(","):
                rng = np.random.default_rng(args.seed)
                queries = make_queries(pattern, rng, args.queries, args.episodes, args.frames, segments)
                files = [concat] if pattern == "v3_random" else episodes
                qfile = work / f"{codec}_{pattern}.txt"
                write_query_file(qfile, files, queries)
                row = {"codec": codec, "pattern": pattern, "queries": len(queries)}
                for mode in ("cached", "reopen"):
                    out = subprocess.run([str(bench), str(qfile), mode, "1", str(args.repeats)], check=True,
                                         capture_output=True, text=True)
                    row[f"ours_{mode}"] = json.loads(out.stdout)
                row["pyav_lerobot"] = time_python(lambda p, ts: pyav_lerobot(p, ts, 1), queries, files, args.repeats)
                row["pyav_lerobot_default_threads"] = time_python(lambda p, ts: pyav_lerobot(p, ts, None), queries,
                                                                  files, args.repeats)
                reuse = PyAVReuse(1)
                row["pyav_reuse"] = time_python(reuse.decode, queries, files, args.repeats)
                reuse.close()
                ref = row["pyav_lerobot"]["checksum"]
                row["same_pixels"] = all(row[k]["checksum"] == ref for k in
                                         ("ours_cached", "ours_reopen", "pyav_lerobot_default_threads", "pyav_reuse"))
                ours = row["ours_cached"]["fps"]
                row["ratio_ours_cached_vs_pyav_lerobot"] = ours / row["pyav_lerobot"]["fps"]
                row["ratio_ours_cached_vs_pyav_lerobot_default_threads"] = ours / row["pyav_lerobot_default_threads"]["fps"]
                row["ratio_ours_cached_vs_pyav_reuse"] = ours / row["pyav_reuse"]["fps"]
                row["ratio_ours_reopen_vs_pyav_lerobot"] = row["ours_reopen"]["fps"] / row["pyav_lerobot"]["fps"]
                results.append(row)
                print(f"{codec:5s} {pattern:13s} ours {ours:8.0f} fps (reopen {row['ours_reopen']['fps']:7.0f}) | "
                      f"pyav lerobot {row['pyav_lerobot']['fps']:7.0f} (default threads "
                      f"{row['pyav_lerobot_default_threads']['fps']:7.0f}) reuse {row['pyav_reuse']['fps']:7.0f} | "
                      f"x{row['ratio_ours_cached_vs_pyav_lerobot']:.2f} vs lerobot, "
                      f"x{row['ratio_ours_cached_vs_pyav_reuse']:.2f} vs reuse, same pixels {row['same_pixels']}",
                      flush=True)
    report = {
        "benchmark": "video random-access decode, ours vs PyAV",
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                    "python": platform.python_version()},
        "pyav": {"version": av.__version__, "libavcodec": ".".join(map(str, av.library_versions["libavcodec"]))},
        "dataset": {"episodes": args.episodes, "frames_per_episode": args.frames, "size": args.size, "fps": FPS,
                    "encoding": "ours, LeRobot defaults: av1=libsvtav1 yuv420p g=2 crf=30; h264=libx264 g=2 crf=30"},
        "threads": "1 (ours and pyav_*), except pyav_lerobot_default_threads",
        "timing": f"best of {args.repeats}, wall clock inside each process (process start-up excluded)",
        "results": results,
    }
    pathlib.Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
