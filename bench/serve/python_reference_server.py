#!/usr/bin/env python3
"""The Python reference policy server for bench/serve/serve_bench.py: the request path of a
Python ZeroMQ policy server (the original FluxVLA's shape: pyzmq REP + msgpack + numpy +
Pillow) with the inference left out, so that round trip - infer_time measures what the
serving layer itself costs.

Per predict_action request (protocol version 1, docs/serving.md): msgpack-decode the request,
msgpack-decode its obs_data, JPEG-decode every {"__jpeg__"} camera with Pillow into a uint8
[H, W, 3] array, np.load every {"__ndarray__"} value (allow_pickle=False), then "infer" (a
no-op timed with perf_counter, reported as infer_time), and encode a zero float32 [1, H, D]
chunk with np.save into the v1 reply {"action_data": <npy bytes>, "infer_time": seconds}.
ping, reset, get_status and get_metadata are answered too, so the bench's client code is the
same for this server and `fluxvla serve`; kill stops the server.

usage: python_reference_server.py --bind tcp://127.0.0.1:5556 --horizon 10 --action-dim 7 \
           --cameras observation.images.agentview,observation.images.wrist --state-dim 8
"""
import argparse
import io
import time

import msgpack
import numpy as np
import zmq
from PIL import Image


def decode_value(value):
    if isinstance(value, dict):
        if value.get("__jpeg__"):
            with Image.open(io.BytesIO(value["data"])) as im:
                return np.asarray(im.convert("RGB"))
        if value.get("__ndarray__"):
            return np.load(io.BytesIO(value["data"]), allow_pickle=False)
    return value


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bind", default="tcp://127.0.0.1:5556")
    ap.add_argument("--horizon", type=int, default=10, help="H of the [1, H, D] reply chunk")
    ap.add_argument("--action-dim", type=int, default=7, help="D of the [1, H, D] reply chunk")
    ap.add_argument("--cameras", default="observation.images.agentview,observation.images.wrist",
                    help="comma-separated camera keys (reported by get_metadata)")
    ap.add_argument("--state-dim", type=int, default=8, help="reported by get_metadata")
    args = ap.parse_args()

    ctx = zmq.Context()
    sock = ctx.socket(zmq.REP)
    sock.setsockopt(zmq.LINGER, 0)
    sock.bind(args.bind)
    cameras = [c for c in args.cameras.split(",") if c]
    metadata = {"status": "ok", "protocol_versions": [1], "name": "python_reference_server",
                "action_horizon": args.horizon, "action_dim": args.action_dim,
                "model_action_dim": args.action_dim, "cameras": cameras,
                "observation_keys": cameras + ["observation.state", "task"], "state_dim": args.state_dim}
    started = time.time()
    total = 0
    infer_sum = 0.0
    while True:
        raw = sock.recv()
        total += 1
        try:
            req = msgpack.unpackb(raw, raw=False)
            endpoint = req.get("endpoint", "predict_action")
            if endpoint == "predict_action":
                data = req["data"]
                obs = msgpack.unpackb(data["obs_data"], raw=False)
                obs = {k: decode_value(v) for k, v in obs.items()}
                t0 = time.perf_counter()
                chunk = np.zeros((1, args.horizon, args.action_dim), np.float32)  # "inference": a no-op
                infer_time = time.perf_counter() - t0
                infer_sum += infer_time
                buf = io.BytesIO()
                np.save(buf, chunk, allow_pickle=False)
                reply = {"action_data": buf.getvalue(), "infer_time": infer_time}
            elif endpoint in ("ping", "reset", "kill"):
                reply = {"status": "ok"}
            elif endpoint == "get_status":
                reply = {"status": "ok", "uptime_s": time.time() - started, "total_requests": total,
                         "avg_infer_time": infer_sum / max(total, 1)}
            elif endpoint == "get_metadata":
                reply = metadata
            else:
                reply = {"error": f"unknown endpoint {endpoint!r}", "code": "unknown_endpoint"}
        except Exception as e:  # noqa: BLE001 - a server answers every request
            reply = {"error": f"{type(e).__name__}: {e}", "code": "bad_request"}
            endpoint = None
        sock.send(msgpack.packb(reply, use_bin_type=True))
        if endpoint == "kill":
            break
    sock.close()
    ctx.term()


if __name__ == "__main__":
    main()
