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
Caching (the JSON's "setup" per variant): ours_cached and pyav_reuse both start every timed run
with nothing open, open each file on its first query inside the run (timed) and keep it open;
neither times the final close. ours_reopen and pyav_lerobot open and close per query, timed.
The one remaining difference is algorithmic, not caching: an open VideoDecoder decodes forward
without seeking when the target lies ahead within the packets read; pyav_reuse seeks every query.
Decoder threads: 1 everywhere (the 2-core machine; a loader runs one worker per core), and
pyav_lerobot also with PyAV's default threading (thread_count 0 = one per core).
Runs: --repeats runs per variant, alternated (ABBA: even repeats in the order above, odd repeats
reversed); a run's time is the sum of its decode calls; the median run is reported with min-max.

Agreement (the run exits 1, after writing its JSON, when a check fails): ours_cached's first run
dumps every decoded frame; every ours run (cached and reopen) must be bit-identical to it (same
library: per-query digests equal), and every PyAV run's pixels, query by query, within 1 level of
it. Why 1: AV1 and H.264 decoding are bit-exact by specification, so the YUV planes agree; both
sides then convert with swscale's bilinear yuv420p -> rgb24 (ours: Debian's FFmpeg 5.1, PyAV: its
bundled FFmpeg), whose fixed-point rounding may differ by one level between builds / SIMD paths.
A wrong frame, a wrong colour matrix or range, or a shifted chroma plane differs by far more
(tens of levels). Measured 2026-12-17: 0 on every query of every PyAV run (8 codec x pattern
cases x 3 variants x 3 runs). `--plant-disagreement` flips a bit of one PyAV pixel and one
ours_reopen digest before the comparisons, to show that both checks then fail the run.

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
import statistics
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


PIXEL_TOLERANCE = 1  # levels; see the module docstring (YUV -> RGB rounding of two swscale builds)


class Reference:
    """The dumped pixels of ours_cached's first run, per query, to compare every PyAV run against."""

    def __init__(self, dump_path, queries, size):
        self.pixels = np.fromfile(dump_path, dtype=np.uint8)
        self.offsets, off = [], 0
        for _, ts in queries:
            self.offsets.append((off, off + len(ts) * size * size * 3))
            off += len(ts) * size * size * 3
        self.complete = off == self.pixels.size

    def compare(self, q, arr, stats):
        begin, end = self.offsets[q]
        ref = self.pixels[begin:end]
        if arr.dtype != np.uint8 or arr.size != ref.size:
            stats["shape_mismatches"] += 1
            return
        diff = int(np.abs(arr.reshape(-1).astype(np.int16) - ref.astype(np.int16)).max()) if ref.size else 0
        stats["max_abs_diff"] = max(stats["max_abs_diff"], diff)
        stats["queries_not_identical"] += diff != 0
        stats["queries_over_tolerance"] += diff > PIXEL_TOLERANCE


def time_python(make_fn, queries, files, reference, planted):
    """One timed run: the decode calls summed (the comparison with ours' pixels is not timed)."""
    fn, close = make_fn()
    stats = {"max_abs_diff": 0, "queries_not_identical": 0, "queries_over_tolerance": 0, "shape_mismatches": 0}
    seconds, frames = 0.0, 0
    cpu0 = time.process_time()
    wall0 = time.perf_counter()
    for q, (i, ts) in enumerate(queries):
        start = time.perf_counter()
        arr = fn(files[i], ts)
        seconds += time.perf_counter() - start
        if planted and q == 0:
            arr = arr.copy()
            arr.reshape(-1)[0] ^= 0x40  # a planted disagreement (--plant-disagreement)
        reference.compare(q, arr, stats)
        frames += arr.shape[0]
    cpu_over_wall = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
    close()
    return {"seconds": seconds, "frames": frames, "cpu_over_wall_incl_compare": cpu_over_wall, "agreement": stats}


def run_ours(bench, qfile, mode, dump=None):
    cmd = [str(bench), str(qfile), mode, "1", "1"] + ([str(dump)] if dump else [])
    r = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    r["seconds"] = r["seconds_runs"][0]
    return r


def summarize(runs):
    secs = [r["seconds"] for r in runs]
    med = statistics.median(secs)
    frames = runs[0]["frames"]
    return {"median_seconds": med, "min_seconds": min(secs), "max_seconds": max(secs), "frames": frames,
            "fps": frames / med, "fps_min": frames / max(secs), "fps_max": frames / min(secs), "runs": runs}


SETUP = {
    "ours_cached": "VideoDecoderCache created empty at the start of each timed run: each file opened on its first "
                   "query (timed), then kept open; a decoder decodes forward without a seek when the target is "
                   "ahead within the packets read (sequential / window access); closing not timed",
    "ours_reopen": "a new VideoDecoder per query: open, seek, decode, close, all timed",
    "pyav_lerobot": "LeRobot's pyav path: av.open per query, seek, decode + RGB-convert every frame up to the last "
                    "timestamp, close, all timed",
    "pyav_lerobot_default_threads": "as pyav_lerobot, PyAV's default codec threading",
    "pyav_reuse": "containers created empty at the start of each timed run: each file opened on its first query "
                  "(timed), then kept open; seeks on every query; converts only the returned frames; closing not "
                  "timed (the same caching as ours_cached)",
}
THREADS = {"ours_cached": 1, "ours_reopen": 1, "pyav_lerobot": 1, "pyav_lerobot_default_threads": "PyAV default (0)",
           "pyav_reuse": 1}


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
    parser.add_argument("--plant-disagreement", action="store_true",
                        help="flip a bit of one PyAV pixel and of one ours_reopen digest before the comparisons "
                             "(tests both checks)")
    args = parser.parse_args()
    build = pathlib.Path(args.build_dir)
    tool = build / "tests" / "io" / "media_tool"
    bench = build / "bench" / "io" / "video_decode_bench"
    for p in (tool, bench):
        if not p.exists():
            sys.exit(f"video_bench: {p} is not built")

    results = []
    all_ok = True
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
                dump = work / f"{codec}_{pattern}.raw"
                # ours_cached's first run dumps its pixels: the reference every PyAV run is compared with.
                first = run_ours(bench, qfile, "cached", dump)
                reference = Reference(dump, queries, args.size)
                sides = {
                    "ours_cached": lambda: run_ours(bench, qfile, "cached"),
                    "ours_reopen": lambda: run_ours(bench, qfile, "reopen"),
                    "pyav_lerobot": lambda: time_python(lambda: (lambda p, ts: pyav_lerobot(p, ts, 1), lambda: None),
                                                        queries, files, reference, args.plant_disagreement),
                    "pyav_lerobot_default_threads": lambda: time_python(
                        lambda: (lambda p, ts: pyav_lerobot(p, ts, None), lambda: None), queries, files, reference,
                        False),
                    "pyav_reuse": lambda: time_python(lambda: (lambda r: (r.decode, r.close))(PyAVReuse(1)), queries,
                                                      files, reference, False),
                }
                order = list(sides)
                runs = {k: [] for k in order}
                runs["ours_cached"].append(first)
                for r in range(args.repeats):
                    for k in (order if r % 2 == 0 else order[::-1]):
                        if r == 0 and k == "ours_cached":
                            continue  # the dumping run above is repeat 0's ours_cached
                        runs[k].append(sides[k]())
                row = {"codec": codec, "pattern": pattern, "queries": len(queries)}
                for k in order:
                    row[k] = summarize(runs[k])
                    row[k]["threads"] = THREADS[k]
                    row[k]["setup"] = SETUP[k]
                # Agreement: every ours run bit-identical to the dumped run (same library); every PyAV run
                # within PIXEL_TOLERANCE of it, query by query.
                ours_digests = first["digests"]
                if args.plant_disagreement:  # one ours_reopen run's first query "decodes" differently
                    runs["ours_reopen"][0]["digests"] = [ours_digests[0] ^ 1, *runs["ours_reopen"][0]["digests"][1:]]
                ours_runs_differing = sum(x["digests"] != ours_digests for k in ("ours_cached", "ours_reopen")
                                          for x in runs[k])
                ours_ok = reference.complete and ours_runs_differing == 0
                pyav = {k: {f: max(x["agreement"][f] for x in runs[k]) for f in runs[k][0]["agreement"]}
                        for k in order if k.startswith("pyav")}
                pyav_ok = all(v["queries_over_tolerance"] == 0 and v["shape_mismatches"] == 0 for v in pyav.values())
                row["agreement"] = {"ours_runs_bit_identical": ours_ok, "ours_runs_differing": ours_runs_differing,
                                    "pyav_vs_ours_worst_over_runs": pyav,
                                    "tolerance_levels": PIXEL_TOLERANCE, "ok": bool(ours_ok and pyav_ok)}
                all_ok &= row["agreement"]["ok"]
                ours = row["ours_cached"]["fps"]

                def ratio(a, b, what):
                    paired = [y["seconds"] / x["seconds"] for x, y in zip(runs[a], runs[b])]
                    return {"what": what, "ratio_of_medians": row[a]["fps"] / row[b]["fps"],
                            "per_repeat_min": min(paired), "per_repeat_max": max(paired)}

                # Like for like (same caching, 1 thread each): reopen vs pyav_lerobot, cached vs pyav_reuse.
                row["ratio_ours_reopen_vs_pyav_lerobot"] = ratio(
                    "ours_reopen", "pyav_lerobot", "same caching (open per query), 1 thread each")
                row["ratio_ours_cached_vs_pyav_reuse"] = ratio(
                    "ours_cached", "pyav_reuse", "same caching (kept open), 1 thread each")
                row["ratio_ours_cached_vs_pyav_lerobot"] = ratio(
                    "ours_cached", "pyav_lerobot", "our default (kept open) vs LeRobot's path (open per query)")
                row["ratio_ours_cached_vs_pyav_lerobot_default_threads"] = ratio(
                    "ours_cached", "pyav_lerobot_default_threads",
                    "our default (kept open, 1 thread) vs LeRobot as it runs (open per query, PyAV default threads)")
                for k in order:  # keep the JSON readable: the digests live in the agreement check only
                    for x in row[k]["runs"]:
                        x.pop("digests", None)
                results.append(row)
                print(f"{codec:5s} {pattern:13s} ours {ours:8.0f} fps (reopen {row['ours_reopen']['fps']:7.0f}) | "
                      f"pyav lerobot {row['pyav_lerobot']['fps']:7.0f} (default threads "
                      f"{row['pyav_lerobot_default_threads']['fps']:7.0f}) reuse {row['pyav_reuse']['fps']:7.0f} | "
                      f"same caching: reopen x{row['ratio_ours_reopen_vs_pyav_lerobot']['ratio_of_medians']:.2f} "
                      f"cached x{row['ratio_ours_cached_vs_pyav_reuse']['ratio_of_medians']:.2f}; "
                      f"cached vs lerobot x{row['ratio_ours_cached_vs_pyav_lerobot']['ratio_of_medians']:.2f}, "
                      f"agree {row['agreement']['ok']} (max diff "
                      f"{max(v['max_abs_diff'] for v in pyav.values())})", flush=True)
    report = {
        "benchmark": "video random-access decode, ours vs PyAV",
        "command": " ".join(sys.argv),
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                    "python": platform.python_version(), "load_average": os.getloadavg()},
        "pyav": {"version": av.__version__, "libavcodec": ".".join(map(str, av.library_versions["libavcodec"]))},
        "dataset": {"episodes": args.episodes, "frames_per_episode": args.frames, "size": args.size, "fps": FPS,
                    "encoding": "ours, LeRobot defaults: av1=libsvtav1 yuv420p g=2 crf=30; h264=libx264 g=2 crf=30"},
        "threads": THREADS,
        "setup": SETUP,
        "timing": f"{args.repeats} runs per variant, alternated (ABBA over repeats); per run the decode calls are "
                  "summed (process start-up and the pixel comparison excluded); median run reported, min-max kept",
        "agreement_ok": all_ok,
        "results": results,
    }
    pathlib.Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")
    if not all_ok:
        print("video_bench: the decoders disagree (see results[*].agreement)", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
