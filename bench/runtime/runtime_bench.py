#!/usr/bin/env python3
"""Control-loop timing of the deployment runner (issue 16 acceptance: period jitter p99 <= 0.5 ms
at 50 Hz with asynchronous inference), side by side with a Python control loop of the kind
LeRobot's record / eval loops use (time.sleep to the next period; inference on a worker thread).

Ours: `fluxvla infer` of the bimanual ALOHA MLP policy (14 joints, 50 Hz) against the real-time
simulated robot (MuJoCo physics on the operator's thread), asynchronous, a request every
`execute_steps` ticks, joint-MPC post-processing of every chunk. Reference: a Python loop at
50 Hz that, every `execute_steps` ticks, hands the state to a worker thread running a numpy MLP of
the same shape (3 x 256 hidden, chunk of 50 x 14), then waits for the next period with
time.sleep. Both report |wake - scheduled tick| (jitter) and wake-to-wake periods. Ours runs
three ways: sleep only (like for like with the Python loop), the default 0.2 ms busy-wait before
each tick, and that with SCHED_FIFO priority 50 for the control thread.

usage: build/venv/bin/python bench/runtime/runtime_bench.py [--duration S] [--out JSON]
"""
import argparse
import json
import pathlib
import subprocess
import sys
import threading
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
FLUXVLA = ROOT / "build" / "apps" / "fluxvla" / "fluxvla"
ARTIFACT = ROOT / "runs" / "mlp_state_aloha_transfer_cube" / "artifact"
CONFIG = ROOT / "configs" / "runtime" / "sim_aloha_transfer_cube.yaml"


def ours(duration, execute_steps, priority, spin, out_dir):
    out_dir.mkdir(parents=True, exist_ok=True)
    cmd = [str(FLUXVLA), "infer", str(CONFIG), "--artifact", str(ARTIFACT), "--out", str(out_dir),
           "--duration", str(duration), "--set", f"runtime.execute_steps={execute_steps}",
           f"runtime.realtime_priority={priority}", f"runtime.spin_s={spin}"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
    p = json.loads((out_dir / "profile.json").read_text())
    st = p["stages"]
    return {"command": " ".join(str(c).replace(str(ROOT) + "/", "") for c in cmd), "ticks": p["ticks"], "missed_ticks": p["missed_ticks"],
            "chunks": p["schedule"]["chunks"], "stale_commands_executed": p["stale_commands_executed"],
            "jitter_p50_ms": st["tick_jitter"]["p50_ms"], "jitter_p99_ms": st["tick_jitter"]["p99_ms"],
            "jitter_max_ms": st["tick_jitter"]["max_ms"], "period_p99_ms": st["tick_period"]["p99_ms"],
            "predict_p50_ms": st["predict"]["p50_ms"], "postprocess_p50_ms": st["postprocess"]["p50_ms"],
            "delay_p50_ms": st["delay"]["p50_ms"]}


def python_loop(duration, execute_steps, hz=50.0):
    rng = np.random.default_rng(0)
    ws = [rng.normal(size=(28, 256)).astype(np.float32), rng.normal(size=(256, 256)).astype(np.float32),
          rng.normal(size=(256, 256)).astype(np.float32), rng.normal(size=(256, 50 * 14)).astype(np.float32)]
    job = threading.Event()
    stop = threading.Event()
    chunks = [0]

    def worker():
        while not stop.is_set():
            if not job.wait(0.1):
                continue
            job.clear()
            x = rng.normal(size=(1, 28)).astype(np.float32)
            for w in ws[:-1]:
                x = np.maximum(x @ w, 0)
            (x @ ws[-1]).reshape(50, 14)
            chunks[0] += 1

    t = threading.Thread(target=worker)
    t.start()
    dt = 1.0 / hz
    jitter, periods = [], []
    t0 = time.monotonic()
    last = None
    k = 0
    while True:
        tick = t0 + k * dt
        now = time.monotonic()
        if tick > now:
            time.sleep(tick - now)
        wake = time.monotonic()
        jitter.append(abs(wake - tick))
        if last is not None:
            periods.append(wake - last)
        last = wake
        if wake - t0 >= duration:
            break
        if k % execute_steps == 0:
            job.set()
        k += 1
    stop.set()
    t.join()
    j = np.array(jitter) * 1e3
    p = np.array(periods) * 1e3
    return {"ticks": len(jitter), "chunks": chunks[0], "jitter_p50_ms": float(np.percentile(j, 50)),
            "jitter_p99_ms": float(np.percentile(j, 99)), "jitter_max_ms": float(j.max()),
            "period_p99_ms": float(np.percentile(p, 99))}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "runtime_jitter.json"))
    a = ap.parse_args()
    if not ARTIFACT.exists():
        sys.exit(f"{ARTIFACT} missing: fluxvla datagen sim configs/sim/datagen/aloha_transfer_cube_states.yaml; "
                 "fluxvla train configs/mlp/mlp_state_aloha_transfer_cube.yaml")
    results = {"machine": "2-core VM (shared)", "hz": 50, "duration_s": a.duration, "cases": []}
    for s in (10, 1):
        # (SCHED_FIFO priority, busy-wait before each tick): sleep only as the Python loop does;
        # the default 0.2 ms spin; the spin with SCHED_FIFO.
        for priority, spin in ((0, 0.0), (0, 0.0002), (50, 0.0002)):
            o = ours(a.duration, s, priority, spin, ROOT / "runs" / "bench_runtime" / f"s{s}_p{priority}_spin{spin}")
            r = python_loop(a.duration, s)
            case = {"execute_steps": s, "realtime_priority": priority, "spin_s": spin, "ours": o, "python": r,
                    "jitter_p99_ratio_python_over_ours": r["jitter_p99_ms"] / max(o["jitter_p99_ms"], 1e-9)}
            results["cases"].append(case)
            print(f"execute_steps {s:2d} priority {priority:2d} spin {spin * 1e3:.1f} ms: ours jitter p50 {o['jitter_p50_ms']:.3f} "
                  f"p99 {o['jitter_p99_ms']:.3f} max {o['jitter_max_ms']:.3f} ms ({o['ticks']} ticks, {o['chunks']} "
                  f"chunks, missed {o['missed_ticks']}); python p50 {r['jitter_p50_ms']:.3f} p99 "
                  f"{r['jitter_p99_ms']:.3f} max {r['jitter_max_ms']:.3f} ms; ratio "
                  f"{case['jitter_p99_ratio_python_over_ours']:.2f}", flush=True)
    pathlib.Path(a.out).write_text(json.dumps(results, indent=1) + "\n")
    ok = all(c["ours"]["jitter_p99_ms"] <= 0.5 and c["ours"]["stale_commands_executed"] == 0 for c in results["cases"])
    results["goal_met"] = ok
    print(f"wrote {a.out}; goal p99 <= 0.5 ms: {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
