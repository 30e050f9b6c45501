#!/usr/bin/env python3
"""Non-inference overhead of policy serving (docs/serving.md): client round trip minus the
server-reported inference time, for one predict_action request carrying two 224 x 224 JPEG
cameras (quality 95) and a float32 state, on loopback, in protocol version 1 from a pyzmq REQ
client (the original FluxVLA client's wire format).

Servers, each started as a subprocess and measured in the same run, one after the other:
  ours    `fluxvla serve ARTIFACT --bind tcp://127.0.0.1:PORT`
  python  bench/serve/python_reference_server.py: pyzmq REP + msgpack + numpy + Pillow doing the
          same request work except inference (msgpack decode, obs_data decode, Pillow JPEG
          decode of both cameras, npy decode of the state, a zero float32 [1, H, D] chunk
          encoded as npy into {action_data, infer_time}, infer_time timed around a no-op).
and `ours` again with 1, 4 and 16 concurrent client processes (each its own REQ socket).

What is timed, per request: send -> reply received -> reply decoded (msgpack + np.load of
action_data, shape checked), with time.perf_counter_ns; overhead = that round trip minus the
reply's infer_time. The client's own encoding (JPEG of both cameras, npy of the state, two
msgpack packs) happens before the timer and is reported separately. Observations are
pre-generated (seeded: smooth gradients + noise, so JPEG sizes are realistic) and cycled.
Warm-up requests are excluded; the client's garbage collector is off while timing. With
concurrent clients, `overhead` is each request's round trip minus its own infer_time and
`roundtrip` is reported beside it, so time spent queued behind other clients' inference shows
as the difference between the two.

Goals (single client, ours): overhead p50 <= 0.6 ms, p99 <= 1.0 ms, and >= 5x lower than the
Python reference server at p50 and at p99. Results: bench/results/serve_overhead.json (written
to a temporary file, then renamed) and a table on stdout.

usage: build/venv/bin/python bench/serve/serve_bench.py [--requests 500] [--servers ours,python]
           [--concurrency 1,4,16] [--fluxvla build/apps/fluxvla/fluxvla]
           [--artifact runs/mlp_camera_lift_cube/artifact] [--out bench/results/serve_overhead.json]
"""
import argparse
import gc
import io
import json
import multiprocessing as mp
import os
import pathlib
import platform
import socket
import subprocess
import sys
import tempfile
import time

import msgpack
import numpy as np
import PIL
import zmq
from PIL import Image

ROOT = pathlib.Path(__file__).resolve().parents[2]
REFERENCE_SERVER = pathlib.Path(__file__).resolve().parent / "python_reference_server.py"
GOAL_P50_MS = 0.6
GOAL_P99_MS = 1.0
GOAL_RATIO = 5.0


# ---- observations and the v1 wire form ------------------------------------------------------

def smooth_image(rng, height, width):
    """A seeded uint8 [H, W, 3] frame: per-channel gradients and a low-frequency wave plus noise,
    so that it compresses like a camera frame rather than like white noise or a flat colour."""
    y, x = np.mgrid[0:height, 0:width].astype(np.float32)
    y /= height
    x /= width
    channels = []
    for _ in range(3):
        a, b, c = rng.uniform(-120, 120, 3)
        fx, fy, phase = rng.uniform(1, 4), rng.uniform(1, 4), rng.uniform(0, 2 * np.pi)
        channels.append(128 + a * x + b * y + c * 0.4 * np.sin(2 * np.pi * (fx * x + fy * y) + phase))
    img = np.stack(channels, axis=-1) + rng.normal(0, 6, (height, width, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


def jpeg_bytes(img, quality):
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="JPEG", quality=quality)
    return buf.getvalue()


def npy_bytes(arr):
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=False)
    return buf.getvalue()


def encode_v1_request(images, state, task, quality):
    """images: {key: uint8 [H, W, 3]}; the original FluxVLA client's predict_action request."""
    obs = {key: {"__jpeg__": True, "data": jpeg_bytes(img, quality)} for key, img in images.items()}
    obs["observation.state"] = {"__ndarray__": True, "data": npy_bytes(state)}
    obs["task"] = task
    return msgpack.packb({"endpoint": "predict_action",
                          "data": {"obs_data": msgpack.packb(obs, use_bin_type=True), "unnorm_key": "lift_cube"}},
                         use_bin_type=True)


def encode_v2_request(images, state, task, quality, id_):
    """The same observation as a v2 predict_action (observation map inline, fixed noise seed)."""
    obs = {key: {"__jpeg__": True, "data": jpeg_bytes(img, quality)} for key, img in images.items()}
    obs["observation.state"] = {"__ndarray__": True, "data": npy_bytes(state)}
    obs["task"] = task
    return msgpack.packb({"version": 2, "id": id_, "endpoint": "predict_action",
                          "data": {"observation": obs, "noise_seed": 0}}, use_bin_type=True)


def make_observations(cameras, state_dim, count, size, seed):
    rng = np.random.default_rng(seed)
    return [({cam: smooth_image(rng, size, size) for cam in cameras},
             rng.normal(0, 1, state_dim).astype(np.float32)) for _ in range(count)]


def encode_all(observations, quality, repeats):
    """Encodes every observation `repeats` times; returns the last encodings and the times (ms)."""
    times, requests = [], []
    for _ in range(repeats):
        requests = []
        for images, state in observations:
            t0 = time.perf_counter_ns()
            requests.append(encode_v1_request(images, state, "pick up the red cube", quality))
            times.append((time.perf_counter_ns() - t0) / 1e6)
    return requests, times


# ---- servers ----------------------------------------------------------------------------------

def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def call(ctx, endpoint, message, timeout_ms=2000):
    """One request on a fresh REQ socket (lazy pirate: a timed-out socket is discarded)."""
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(endpoint)
    try:
        sock.send(msgpack.packb(message, use_bin_type=True))
        if not sock.poll(timeout_ms):
            return None
        return msgpack.unpackb(sock.recv(), raw=False)
    finally:
        sock.close()


class Server:
    """A server subprocess; stderr goes to a log file shown when it fails to start."""

    def __init__(self, name, cmd, endpoint, startup_timeout_s):
        self.name, self.cmd, self.endpoint = name, [str(c) for c in cmd], endpoint
        self.log = tempfile.NamedTemporaryFile(prefix=f"serve_bench_{name}_", suffix=".log", delete=False)
        self.proc = subprocess.Popen(self.cmd, stdout=self.log, stderr=subprocess.STDOUT, cwd=ROOT)
        ctx = zmq.Context.instance()
        deadline = time.monotonic() + startup_timeout_s
        while True:
            if self.proc.poll() is not None:
                self.stop()
                sys.exit(f"{name} server exited with {self.proc.returncode} before answering ping:\n"
                         f"  {' '.join(self.cmd)}\n{self.log_text()}")
            reply = call(ctx, endpoint, {"endpoint": "ping"}, timeout_ms=500)
            if reply is not None and reply.get("status") == "ok":
                break
            if time.monotonic() > deadline:
                self.stop()
                sys.exit(f"{name} server did not answer ping within {startup_timeout_s} s "
                         f"(last reply {reply!r}):\n  {' '.join(self.cmd)}\n{self.log_text()}")

    def log_text(self):
        try:
            return pathlib.Path(self.log.name).read_text(errors="replace")[-3000:]
        except OSError:
            return ""

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        try:
            os.unlink(self.log.name)
        except OSError:
            pass


# ---- the measuring client ----------------------------------------------------------------------

def measure(endpoint, requests, count, warmup, horizon, action_dim, offset=0, barrier=None):
    """Sends `warmup` + `count` requests cycling through `requests` on one REQ socket; returns
    per measured request (round trip ms, infer ms) and error counts by code. Runs in the calling
    process (one client) or in a child process (concurrent clients)."""
    ctx = zmq.Context()
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, 30000)
    sock.connect(endpoint)
    roundtrip, infer, errors = [], [], {}
    expected = (1, horizon, action_dim)
    try:
        for k in range(warmup + count):
            if k == warmup:
                if barrier is not None:
                    barrier.wait()
                gc.disable()
                start = time.monotonic_ns()
            req = requests[(offset + k) % len(requests)]
            t0 = time.perf_counter_ns()
            sock.send(req, copy=False)
            reply = msgpack.unpackb(sock.recv(), raw=False)
            if "error" in reply:
                t1 = time.perf_counter_ns()
                code = str(reply.get("code", "?"))
                errors[code] = errors.get(code, 0) + 1
                continue
            actions = np.load(io.BytesIO(reply["action_data"]), allow_pickle=False)
            t1 = time.perf_counter_ns()
            if actions.shape != expected or actions.dtype != np.float32:
                raise RuntimeError(f"action_data {actions.dtype} {actions.shape}, expected float32 {expected}")
            if k >= warmup:
                roundtrip.append((t1 - t0) / 1e6)
                infer.append(float(reply["infer_time"]) * 1e3)
        end = time.monotonic_ns()
    finally:
        gc.enable()
        sock.close()
        ctx.term()
    return {"roundtrip_ms": roundtrip, "infer_ms": infer, "errors": errors, "start_ns": start, "end_ns": end}


def _child(endpoint, requests, count, warmup, horizon, action_dim, offset, barrier, queue):
    try:
        queue.put(measure(endpoint, requests, count, warmup, horizon, action_dim, offset, barrier))
    except Exception as e:  # noqa: BLE001 - reported by the parent
        barrier.abort()
        queue.put({"exception": f"{type(e).__name__}: {e}"})


def measure_concurrent(endpoint, requests, clients, count, warmup, horizon, action_dim):
    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(clients), ctx.Queue()
    procs = [ctx.Process(target=_child, args=(endpoint, requests, count, warmup, horizon, action_dim,
                                              c * 7, barrier, queue)) for c in range(clients)]
    for p in procs:
        p.start()
    try:
        results = [queue.get(timeout=600) for _ in procs]
    finally:
        for p in procs:
            p.join(timeout=10)
            if p.is_alive():
                p.kill()
    failed = [r["exception"] for r in results if "exception" in r]
    if failed:
        raise RuntimeError(f"{len(failed)} of {clients} clients failed: {failed[0]}")
    merged = {"roundtrip_ms": [], "infer_ms": [], "errors": {}}
    for r in results:
        merged["roundtrip_ms"] += r["roundtrip_ms"]
        merged["infer_ms"] += r["infer_ms"]
        for code, n in r["errors"].items():
            merged["errors"][code] = merged["errors"].get(code, 0) + n
    wall_s = (max(r["end_ns"] for r in results) - min(r["start_ns"] for r in results)) / 1e9
    return merged, wall_s


def pct(values, q):
    return float(np.percentile(values, q)) if len(values) else None


def summarize(result, wall_s=None):
    rt = np.asarray(result["roundtrip_ms"])
    inf = np.asarray(result["infer_ms"])
    over = rt - inf
    out = {"requests": int(rt.size), "errors": result["errors"],
           "overhead_ms": {"p50": pct(over, 50), "p99": pct(over, 99), "mean": float(over.mean()) if rt.size else None,
                           "max": float(over.max()) if rt.size else None},
           "roundtrip_ms": {"p50": pct(rt, 50), "p99": pct(rt, 99)},
           "infer_ms": {"p50": pct(inf, 50), "p99": pct(inf, 99)}}
    if wall_s:
        out["throughput_rps"] = rt.size / wall_s
    return out


def measure_v2_breakdown(endpoint, requests, count, warmup):
    """Where the server's share of the overhead goes: v2 replies carry server.{queue_ms,
    decode_ms, infer_ms, encode_ms}; `rest` = round trip - their sum (transport, the ZeroMQ I/O,
    the client's reply decode)."""
    ctx = zmq.Context()
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, 30000)
    sock.connect(endpoint)
    rows = {"roundtrip_ms": [], "queue_ms": [], "decode_ms": [], "infer_ms": [], "encode_ms": [], "rest_ms": []}
    errors = {}
    try:
        gc.disable()
        for k in range(warmup + count):
            t0 = time.perf_counter_ns()
            sock.send(requests[k % len(requests)], copy=False)
            reply = msgpack.unpackb(sock.recv(), raw=False)
            if reply.get("status") != "ok":
                code = str(reply.get("code", "?"))
                errors[code] = errors.get(code, 0) + 1
                continue
            a = reply["actions"]
            np.load(io.BytesIO(a["data"] if isinstance(a, dict) else a), allow_pickle=False)
            rt = (time.perf_counter_ns() - t0) / 1e6
            if k < warmup:
                continue
            srv = reply.get("server", {})
            parts = [float(srv.get(f, float("nan"))) for f in ("queue_ms", "decode_ms", "infer_ms", "encode_ms")]
            rows["roundtrip_ms"].append(rt)
            for f, v in zip(("queue_ms", "decode_ms", "infer_ms", "encode_ms"), parts):
                rows[f].append(v)
            rows["rest_ms"].append(rt - sum(parts))
    finally:
        gc.enable()
        sock.close()
        ctx.term()
    out = {f: {"p50": pct(v, 50), "p99": pct(v, 99)} for f, v in rows.items()}
    out["requests"], out["errors"] = len(rows["roundtrip_ms"]), errors
    out["overhead_ms"] = {"p50": pct(np.subtract(rows["roundtrip_ms"], rows["infer_ms"]), 50),
                          "p99": pct(np.subtract(rows["roundtrip_ms"], rows["infer_ms"]), 99)}
    return out


def pillow_decode_floor(observations, quality, repeats=4):
    """In-process Pillow decode of one request's cameras (ms): what any server that decodes the
    JPEGs pays before the model, measured here for context."""
    blobs = [[jpeg_bytes(img, quality) for img in images.values()] for images, _ in observations]
    times = []
    for _ in range(repeats):
        for cams in blobs:
            t0 = time.perf_counter_ns()
            for b in cams:
                with Image.open(io.BytesIO(b)) as im:
                    np.asarray(im.convert("RGB"))
            times.append((time.perf_counter_ns() - t0) / 1e6)
    return {"p50": pct(times, 50), "p99": pct(times, 99)}


def ping_roundtrip(endpoint, count=200):
    ctx = zmq.Context()
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, 10000)
    sock.connect(endpoint)
    msg = msgpack.packb({"endpoint": "ping"})
    times = []
    try:
        for k in range(count + 20):
            t0 = time.perf_counter_ns()
            sock.send(msg)
            msgpack.unpackb(sock.recv(), raw=False)
            if k >= 20:
                times.append((time.perf_counter_ns() - t0) / 1e6)
    finally:
        sock.close()
        ctx.term()
    return {"p50": pct(times, 50), "p99": pct(times, 99)}


# ---- main ---------------------------------------------------------------------------------------

def metadata_layout(meta, artifact):
    """Camera keys, state_dim, H, D from a get_metadata reply (docs/serving.md); a field the reply
    lacks is taken from the artifact's manifest and named in the second value."""
    keys = [k for k in meta.get("observation_keys", []) if k.startswith("observation.images.")]
    if not keys and "cameras" in meta:
        keys = [c if c.startswith("observation.images.") else f"observation.images.{c}" for c in meta["cameras"]]
    fallback = manifest_layout(artifact)
    layout = [keys or None, meta.get("state_dim"), meta.get("action_horizon"), meta.get("action_dim")]
    missing = [name for name, v in zip(("cameras", "state_dim", "action_horizon", "action_dim"), layout) if v is None]
    layout = [v if v is not None else f for v, f in zip(layout, fallback)]
    return (layout[0], int(layout[1]), int(layout[2]), int(layout[3])), missing


def manifest_layout(artifact):
    env = json.loads((artifact / "manifest.json").read_text())["info"]["model_env"]
    return list(env["cameras"]), int(env["state_dim"]), int(env["action_horizon"]), int(env["action_dim"])


def loadavg():
    try:
        return pathlib.Path("/proc/loadavg").read_text().split()[:3]
    except OSError:
        return None


def machine_info():
    cpu = platform.processor()
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu_count": os.cpu_count(), "cpu": cpu, "platform": platform.platform(),
            "python": platform.python_version(), "pyzmq": zmq.__version__, "libzmq": zmq.zmq_version(),
            "msgpack": ".".join(map(str, msgpack.version)), "numpy": np.__version__, "pillow": PIL.__version__,
            "loadavg_before": loadavg()}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fluxvla", type=pathlib.Path, default=ROOT / "build" / "apps" / "fluxvla" / "fluxvla",
                    help="the fluxvla binary (default: build/apps/fluxvla/fluxvla)")
    ap.add_argument("--artifact", type=pathlib.Path, default=ROOT / "runs" / "mlp_camera_lift_cube" / "artifact",
                    help="the artifact `fluxvla serve` runs (default: runs/mlp_camera_lift_cube/artifact)")
    ap.add_argument("--servers", default="ours,python",
                    help="comma-separated subset of ours,python for the single-client comparison")
    ap.add_argument("--requests", type=int, default=500, help="measured requests, single client (default 500)")
    ap.add_argument("--warmup", type=int, default=50, help="warm-up requests per client, not measured (default 50)")
    ap.add_argument("--concurrency", default="1,4,16",
                    help="client counts for the concurrency run on ours ('' to skip; default 1,4,16)")
    ap.add_argument("--concurrency-server", choices=["ours", "python"], default="ours",
                    help="the server of the concurrency run (default ours)")
    ap.add_argument("--concurrent-requests", type=int, default=200,
                    help="measured requests per client in the concurrency run (default 200)")
    ap.add_argument("--breakdown-requests", type=int, default=200,
                    help="v2 requests to ours whose server timing splits the overhead (0 to skip; default 200)")
    ap.add_argument("--image-size", type=int, default=224, help="camera frame width = height (default 224)")
    ap.add_argument("--jpeg-quality", type=int, default=95)
    ap.add_argument("--observations", type=int, default=32, help="distinct pre-encoded observations cycled")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--serve-arg", action="append", default=[],
                    help="extra argument for `fluxvla serve` (repeatable), e.g. --serve-arg=--queue=64")
    ap.add_argument("--startup-timeout", type=float, default=60.0, help="seconds to wait for a server's ping")
    ap.add_argument("--out", type=pathlib.Path, default=ROOT / "bench" / "results" / "serve_overhead.json")
    args = ap.parse_args()

    servers = [s for s in args.servers.split(",") if s]
    if any(s not in ("ours", "python") for s in servers):
        ap.error(f"--servers: {args.servers!r}: expected a subset of ours,python")
    counts = [int(c) for c in args.concurrency.split(",") if c]
    need_ours = "ours" in servers or (counts and args.concurrency_server == "ours")
    if need_ours and not args.fluxvla.exists():
        sys.exit(f"--fluxvla {args.fluxvla}: no such file (build it, or use --servers python "
                 "--concurrency-server python)")
    if need_ours and not (args.artifact / "manifest.json").exists():
        sys.exit(f"--artifact {args.artifact}: no manifest.json (train configs/mlp/mlp_camera_lift_cube.yaml)")

    # Relative to the repository root (the servers run there): no path of this machine in the results.
    artifact = args.artifact.resolve()
    artifact_arg = artifact.relative_to(ROOT) if artifact.is_relative_to(ROOT) else artifact

    def start(name):
        port = free_port()
        endpoint = f"tcp://127.0.0.1:{port}"
        if name == "ours":
            cmd = [args.fluxvla, "serve", artifact_arg, "--bind", endpoint, *args.serve_arg]
        else:
            cmd = [sys.executable, REFERENCE_SERVER, "--bind", endpoint, "--horizon", layout[2],
                   "--action-dim", layout[3], "--cameras", ",".join(layout[0]), "--state-dim", layout[1]]
        return Server(name, cmd, endpoint, args.startup_timeout)

    layout = None
    metadata = None
    results = {"benchmark": "serve_overhead", "machine": machine_info(),
               "config": {"requests": args.requests, "warmup": args.warmup, "concurrent_requests": args.concurrent_requests,
                          "image_size": [args.image_size, args.image_size], "jpeg_quality": args.jpeg_quality,
                          "observations": args.observations, "seed": args.seed, "protocol": 1,
                          "timed": "send -> reply received -> msgpack + np.load of action_data; "
                                   "overhead = that - the reply's infer_time",
                          "client": "pyzmq REQ, one socket per client; concurrent clients are processes",
                          "artifact": str(artifact_arg), "serve_args": args.serve_arg},
               "goals": {"overhead_p50_ms_max": GOAL_P50_MS, "overhead_p99_ms_max": GOAL_P99_MS,
                         "python_over_ours_min": GOAL_RATIO},
               "single_client": {}, "concurrency": {"server": args.concurrency_server, "clients": {}}}
    ours = None
    try:
        if need_ours:
            ours = start("ours")
            metadata = call(zmq.Context.instance(), ours.endpoint, {"endpoint": "get_metadata"}, timeout_ms=10000)
            if metadata is None or "error" in metadata:
                sys.exit(f"get_metadata failed: {metadata!r}")
            layout, missing = metadata_layout(metadata, args.artifact)
            results["metadata"] = metadata
            if missing:
                results["metadata_fields_missing"] = missing  # taken from the manifest instead
                print(f"warning: get_metadata lacks {missing}; using the artifact's manifest", file=sys.stderr)
        else:
            layout = manifest_layout(args.artifact) if (args.artifact / "manifest.json").exists() else (
                ["observation.images.agentview", "observation.images.wrist"], 8, 10, 7)
        cameras, state_dim, horizon, action_dim = layout
        observations = make_observations(cameras, state_dim, args.observations, args.image_size, args.seed)
        requests, encode_ms = encode_all(observations, args.jpeg_quality, repeats=4)
        results["client_encode_ms"] = {"p50": pct(encode_ms, 50), "p99": pct(encode_ms, 99),
                                       "what": "2 JPEG encodes (Pillow) + npy + 2 msgpack packs per request"}
        results["request_kb"] = {"mean": float(np.mean([len(r) for r in requests]) / 1024)}
        results["pillow_decode_both_cameras_ms"] = pillow_decode_floor(observations, args.jpeg_quality)

        for name in servers:
            server = ours if name == "ours" else start(name)
            try:
                r = measure(server.endpoint, requests, args.requests, args.warmup, horizon, action_dim)
                results["single_client"][name] = {**summarize(r), "ping_roundtrip_ms": ping_roundtrip(server.endpoint),
                                                  "command": " ".join(str(c).replace(str(ROOT) + "/", "")
                                                                      for c in server.cmd)}
            finally:
                if server is not ours:
                    server.stop()

        if "ours" in servers and args.breakdown_requests > 0:
            v2_requests = [encode_v2_request(images, state, "pick up the red cube", args.jpeg_quality, k)
                           for k, (images, state) in enumerate(observations)]
            results["ours_v2_breakdown"] = measure_v2_breakdown(ours.endpoint, v2_requests, args.breakdown_requests,
                                                                args.warmup)

        if counts:
            if args.concurrency_server == "ours":
                server, owned = ours, False
            else:
                server, owned = start("python"), True
            try:
                for n in counts:
                    merged, wall_s = measure_concurrent(server.endpoint, requests, n, args.concurrent_requests,
                                                        args.warmup, horizon, action_dim)
                    results["concurrency"]["clients"][str(n)] = summarize(merged, wall_s)
            finally:
                if owned:
                    server.stop()
    finally:
        if ours is not None:
            ours.stop()

    single = results["single_client"]
    goals = {}
    if "ours" in single:
        o = single["ours"]["overhead_ms"]
        goals["overhead_p50"] = {"value_ms": o["p50"], "max_ms": GOAL_P50_MS, "met": o["p50"] <= GOAL_P50_MS}
        goals["overhead_p99"] = {"value_ms": o["p99"], "max_ms": GOAL_P99_MS, "met": o["p99"] <= GOAL_P99_MS}
    if "ours" in single and "python" in single:
        o, p = single["ours"]["overhead_ms"], single["python"]["overhead_ms"]
        r50 = p["p50"] / o["p50"] if o["p50"] > 0 else float("inf")
        r99 = p["p99"] / o["p99"] if o["p99"] > 0 else float("inf")
        results["ratio_python_over_ours"] = {"p50": r50, "p99": r99}
        goals["python_over_ours_p50"] = {"value": r50, "min": GOAL_RATIO, "met": r50 >= GOAL_RATIO}
        goals["python_over_ours_p99"] = {"value": r99, "min": GOAL_RATIO, "met": r99 >= GOAL_RATIO}
    results["machine"]["loadavg_after"] = loadavg()
    results["goals_met"] = goals
    results["all_goals_met"] = bool(goals) and all(g["met"] for g in goals.values())

    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.name + ".tmp")
    tmp.write_text(json.dumps(results, indent=1) + "\n")
    os.replace(tmp, args.out)

    def f(v):
        return "-" if v is None else f"{v:8.3f}"
    print(f"client encode (2 x {args.image_size}x{args.image_size} JPEG q{args.jpeg_quality} + state): "
          f"p50 {results['client_encode_ms']['p50']:.3f} ms, p99 {results['client_encode_ms']['p99']:.3f} ms; "
          f"request {results['request_kb']['mean']:.1f} KiB")
    print(f"{'server':<22}{'clients':>8}{'ovh p50':>10}{'ovh p99':>10}{'rt p50':>10}{'rt p99':>10}"
          f"{'infer p50':>10}{'errors':>8}")
    for name, s in single.items():
        print(f"{name:<22}{1:>8}{f(s['overhead_ms']['p50']):>10}{f(s['overhead_ms']['p99']):>10}"
              f"{f(s['roundtrip_ms']['p50']):>10}{f(s['roundtrip_ms']['p99']):>10}{f(s['infer_ms']['p50']):>10}"
              f"{sum(s['errors'].values()):>8}")
    for n, s in results["concurrency"]["clients"].items():
        print(f"{args.concurrency_server + ' (concurrent)':<22}{n:>8}{f(s['overhead_ms']['p50']):>10}"
              f"{f(s['overhead_ms']['p99']):>10}{f(s['roundtrip_ms']['p50']):>10}{f(s['roundtrip_ms']['p99']):>10}"
              f"{f(s['infer_ms']['p50']):>10}{sum(s['errors'].values()):>8}")
    if "ours_v2_breakdown" in results:
        b = results["ours_v2_breakdown"]
        print("ours, v2, p50 ms: " + ", ".join(f"{f[:-3]} {b[f]['p50']:.3f}" for f in
                                               ("roundtrip_ms", "queue_ms", "decode_ms", "infer_ms", "encode_ms", "rest_ms")))
    print(f"Pillow decode of both cameras in-process: p50 {results['pillow_decode_both_cameras_ms']['p50']:.3f} ms")
    for name, g in goals.items():
        value = g.get("value_ms", g.get("value"))
        bound = f"<= {g['max_ms']} ms" if "max_ms" in g else f">= {g['min']}x"
        print(f"goal {name}: {value:.3f} (want {bound}): {'met' if g['met'] else 'NOT met'}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
