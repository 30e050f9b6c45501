#!/usr/bin/env python3
"""The controlled RTC study (issue 16; docs/rtc.md): closed-loop success, chunk-boundary
discontinuity and time to success of six execution methods, over injected inference delays d and
execution horizons s, on a dynamic and a static task of the built-in simulator.

Every cell is one `fluxvla eval` of a trained artifact in lock-step simulated time (the env
advances d control steps while a chunk is predicted; eval.inference_delay_steps), so cells are
exactly reproducible and independent of this machine's speed. Methods:
  sync           synchronous: the robot holds for d steps, then executes s rows of the new chunk
  naive_async    asynchronous: the previous chunk keeps executing; the new one replaces it, its
                 first d rows dropped as stale (no RTC)
  prefix         asynchronous + hard prefix mask (inpainting the committed rows) on the base model
  training_time  asynchronous + prefix conditioning on the model trained with simulated delays
  guidance_vjp   asynchronous + test-time guidance through the denoiser's VJP (pi0 RTC)
  guidance_direct asynchronous + test-time guidance with the error fed back directly

usage: bench/rtc/rtc_study.py [--trials N] [--workers N] [--out DIR] [--quick]
Artifacts: runs/flow_state_{moving_plate,lift_cube}[_rtc]/artifact (configs/flow/, docs/rtc.md).
Writes DIR/rtc_study.json, DIR/rtc_study.md (the table) and DIR/rtc_study_*.svg.
"""
import argparse
import json
import math
import pathlib
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]
FLUXVLA = ROOT / "build" / "apps" / "fluxvla" / "fluxvla"

TASKS = {  # task -> (base artifact, training-time RTC artifact, kind)
    "cube_on_moving_plate": ("runs/flow_state_moving_plate/artifact", "runs/flow_state_moving_plate_rtc/artifact",
                             "dynamic"),
    "lift_cube": ("runs/flow_state_lift_cube/artifact", "runs/flow_state_lift_cube_rtc/artifact", "static"),
}
METHODS = {  # name -> (asynchronous, rtc route, use the RTC-trained artifact)
    "sync": (False, "none", False),
    "naive_async": (True, "none", False),
    "prefix": (True, "prefix", False),
    "training_time": (True, "training_time", True),
    "guidance_vjp": (True, "guidance_vjp", False),
    "guidance_direct": (True, "guidance_direct", False),
}
COLORS = {"sync": "#7f7f7f", "naive_async": "#d62728", "prefix": "#ff7f0e", "training_time": "#2ca02c",
          "guidance_vjp": "#1f77b4", "guidance_direct": "#9467bd"}


def run_cell(task, method, d, s, trials, workers, out):
    base, rtc_art, _ = TASKS[task]
    asynchronous, route, use_rtc = METHODS[method]
    artifact = ROOT / (rtc_art if use_rtc else base)
    cell = out / "cells" / f"{task}_{method}_d{d}_s{s}"
    sets = [f"eval.tasks=[{task}]", f"eval.trials={trials}", f"eval.execute_steps={s}",
            f"eval.inference_delay_steps={d}", f"eval.asynchronous={'true' if asynchronous else 'false'}",
            f"eval.rtc.route={route}", "eval.videos=0", "eval.type=SimEvaluator", "eval.threads=1"]
    cmd = [str(FLUXVLA), "eval", str(artifact), "--out", str(cell), "--workers", str(workers), "--no-progress",
           "--set", *sets]
    if (cell / "tasks.json").exists():
        cmd.append("--resume")
    start = time.time()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"cell {cell.name} failed:\n{' '.join(cmd)}\n{proc.stderr[-3000:]}")
    t = json.loads((cell / "tasks.json").read_text())[0]
    t.update({"task": task, "method": method, "d": d, "s": s, "artifact": str(artifact.relative_to(ROOT)),
              "wall_s": time.time() - start, "command": " ".join([str(FLUXVLA.relative_to(ROOT)), "eval", str(artifact.relative_to(ROOT)), "--set", *sets])})
    return t


def svg_bars(rows, task, metric, title, out):
    cells = sorted({(r["d"], r["s"]) for r in rows if r["task"] == task})
    w, h, pad = 120 * len(cells) + 160, 300, 50
    bw = 14
    vals = [r[metric] for r in rows if r["task"] == task]
    top = max(1e-9, max(vals)) * 1.1 if metric != "success_rate" else 1.0
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" '
             f'font-size="11"><rect width="100%" height="100%" fill="white"/>',
             f'<text x="{pad}" y="18" font-size="13">{title}</text>']
    for ci, (d, s) in enumerate(cells):
        x0 = pad + ci * 120
        parts.append(f'<text x="{x0 + 10}" y="{h - 12}">d={d}, s={s}</text>')
        for mi, m in enumerate(METHODS):
            r = next((r for r in rows if r["task"] == task and r["method"] == m and r["d"] == d and r["s"] == s), None)
            if r is None:
                continue
            v = r[metric]
            bh = (h - 2 * pad) * v / top
            x = x0 + mi * (bw + 2)
            parts.append(f'<rect x="{x}" y="{h - pad - bh:.1f}" width="{bw}" height="{bh:.1f}" fill="{COLORS[m]}">'
                         f'<title>{m}: {v:.3f}</title></rect>')
            if metric == "success_rate":
                lo, hi = r["wilson95"]
                y_lo, y_hi = h - pad - (h - 2 * pad) * lo, h - pad - (h - 2 * pad) * hi
                parts.append(f'<line x1="{x + bw / 2}" x2="{x + bw / 2}" y1="{y_lo:.1f}" y2="{y_hi:.1f}" '
                             f'stroke="black"/>')
    for mi, m in enumerate(METHODS):
        parts.append(f'<rect x="{w - 150}" y="{40 + 16 * mi}" width="10" height="10" fill="{COLORS[m]}"/>'
                     f'<text x="{w - 135}" y="{49 + 16 * mi}">{m}</text>')
    parts.append(f'<line x1="{pad - 5}" x2="{w - 160}" y1="{h - pad}" y2="{h - pad}" stroke="black"/>')
    parts.append(f'<text x="5" y="{pad}">{top:.2f}</text><text x="5" y="{h - pad}">0</text></svg>')
    out.write_text("\n".join(parts) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "runs" / "rtc_study"))
    ap.add_argument("--grid", default="2:8,4:8,6:8,3:4", help="d:s cells (inference delay : execute horizon)")
    ap.add_argument("--tasks", default=",".join(TASKS))
    a = ap.parse_args()
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    grid = [tuple(int(x) for x in c.split(":")) for c in a.grid.split(",")]
    rows = []
    for task in a.tasks.split(","):
        for d, s in grid:
            for m in METHODS:
                r = run_cell(task, m, d, s, a.trials, a.workers, out)
                rows.append(r)
                lo, hi = r["wilson95"]
                print(f"{task:22s} d={d} s={s} {m:16s} {r['successes']:3d}/{r['episodes']} "
                      f"[{lo:.2f}, {hi:.2f}] |da| boundary {r['boundary_delta']:.3f} interior "
                      f"{r['interior_delta']:.3f} jerk boundary {r['boundary_jerk']:.3f} "
                      f"steps-to-success {r['mean_steps_to_success']:.1f} ({r['wall_s']:.0f} s)", flush=True)
    (out / "rtc_study.json").write_text(json.dumps({"trials": a.trials, "grid": grid, "cells": rows}, indent=1))
    lines = ["| task | d | s | method | success | Wilson 95% | boundary \\|Δa\\| | interior \\|Δa\\| | boundary jerk "
             "| interior jerk | steps to success |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lo, hi = r["wilson95"]
        lines.append(f"| {r['task']} | {r['d']} | {r['s']} | {r['method']} | {r['successes']}/{r['episodes']} | "
                     f"{lo:.2f}-{hi:.2f} | {r['boundary_delta']:.3f} | {r['interior_delta']:.3f} | "
                     f"{r['boundary_jerk']:.3f} | {r['interior_jerk']:.3f} | {r['mean_steps_to_success']:.1f} |")
    (out / "rtc_study.md").write_text("\n".join(lines) + "\n")
    for task in a.tasks.split(","):
        svg_bars(rows, task, "success_rate", f"{task}: success (Wilson 95%)", out / f"rtc_study_{task}_success.svg")
        svg_bars(rows, task, "boundary_delta", f"{task}: mean |Δa| at chunk boundaries",
                 out / f"rtc_study_{task}_boundary.svg")
    print(f"wrote {out / 'rtc_study.json'} and {out / 'rtc_study.md'}")


if __name__ == "__main__":
    main()
