#!/usr/bin/env python3
"""Trajectory post-processing benchmark: our JointMpc and JerkLimitedFilter against OSQP and
Ruckig on the same inputs, in one run, written as one JSON with ratios.

Setting (the seed's): 12 joints, 50-step horizon, tracking mode, warm solvers; limits v/a/j =
5 / 20 / 20; a synthetic rolling reference stream (two sinusoids + noise per joint, each chunk 10
steps after the previous one, period 1/30 s). Steps:
  1. `fluxvla postprocess bench --dump-problems` times our two backends (per-call latency of the
     12-joint call, num_threads 1 and 2) and writes the reference stream and our outputs.
  2. OSQP solves the same per-joint QPs (built from the formulation in joint_qp.h), one cached
     solver per joint updated in place and warm-started with the reference as the original does;
     its own reported solve time (info.solve_time) is summed over the 12 joints per call. Twice:
     with the original's settings (eps_abs 1e-2, max_iter 2000, no polishing) and with tight
     settings (eps 1e-6, max_iter 20000); each is compared with our solution (max |dq|). Once more
     with the original's settings on the original's problem (without our terminal viability box).
  3. Ruckig (12 DoF, no synchronization: joints independent) steps the same references waypoint to
     waypoint with zero target velocity/acceleration; its own calculation_duration is summed
     over the 49 steps per call. Its positions are compared with our filter's.
Usage: python3 bench/postprocess_compare.py --fluxvla build/apps/fluxvla/fluxvla --output out.json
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
import osqp
import ruckig
import scipy.sparse as sp

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests" / "interop"))
from test_postprocess_osqp import build_qp  # noqa: E402  (the same QP the interop test checks)


def summary_ms(samples_s):
    a = np.array(samples_s) * 1e3
    return {"count": int(a.size), "mean_ms": float(a.mean()), "p50_ms": float(np.median(a)),
            "p90_ms": float(np.percentile(a, 90)), "min_ms": float(a.min()), "max_ms": float(a.max())}


def run_ours(fluxvla, calls, warmup, threads, dump=None):
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "ours.json"
        cmd = [fluxvla, "postprocess", "bench", "--calls", str(calls), "--warmup", str(warmup), "--threads",
               str(threads), "--output", str(out)]
        if dump:
            cmd += ["--dump-problems", str(dump)]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        return json.loads(out.read_text())


def run_osqp(problems, setting, eps_abs, eps_rel, max_iter, polishing, viable=True):
    H, D, dt = setting["horizon"], setting["joints"], setting["period_s"]
    lim = setting["limits"]
    limits = (lim["max_velocity"], lim["max_acceleration"], lim["max_jerk"])
    weights = (3.0, 1e-4, 0.0, 0.0)
    # The original's variables: q, v, a*dt, j*dt (a diagonal rescaling of ours; same minimiser).
    scale = np.concatenate([np.ones(2 * H), np.full(H, 1 / dt), np.full(H - 1, 1 / dt)])
    S = sp.diags(scale)
    solvers = []
    first = np.array(problems[0]["reference"])
    for d in range(D):
        P, q, A, l, u = build_qp(first[:, d], dt, (first[0, d], 0, 0), limits, weights, viable)
        m = osqp.OSQP()
        m.setup((S @ P @ S).tocsc(), scale * q, (A @ S).tocsc(), l, u, eps_abs=eps_abs, eps_rel=eps_rel,
                max_iter=max_iter, polishing=polishing, warm_starting=True, verbose=False)
        solvers.append(m)
    per_call, iters, worst, not_solved = [], [], 0.0, 0
    for p in problems:
        ref = np.array(p["reference"])
        ours = np.array(p["solution_q"])
        total = 0.0
        for d in range(D):
            _, q, _, l, u = build_qp(ref[:, d], dt, (ref[0, d], 0, 0), limits, weights, viable)
            m = solvers[d]
            m.update(q=scale * q, l=l, u=u)
            x0 = np.zeros(4 * H - 1)
            x0[:H] = ref[:, d]  # the original's warm start: primal = reference
            m.warm_start(x=x0)
            res = m.solve(raise_error=False)
            total += res.info.solve_time
            iters.append(res.info.iter)
            not_solved += res.info.status != "solved"
            worst = max(worst, float(np.max(np.abs(res.x[:H] - ours[:, d]))))
        per_call.append(total)
    r = summary_ms(per_call)
    r.update({"settings": {"eps_abs": eps_abs, "eps_rel": eps_rel, "max_iter": max_iter, "polishing": polishing,
                           "viable_terminal_state": viable},
              "mean_iterations_per_joint": float(np.mean(iters)), "max_iterations_per_joint": int(np.max(iters)),
              "joint_solves_not_solved": int(not_solved), "max_abs_q_diff_vs_ours": worst})
    return r


def run_ruckig(problems, setting):
    H, D, dt = setting["horizon"], setting["joints"], setting["period_s"]
    lim = setting["limits"]
    otg = ruckig.Ruckig(D, dt)
    inp, out = ruckig.InputParameter(D), ruckig.OutputParameter(D)
    inp.synchronization = ruckig.Synchronization.No
    inp.max_velocity = [lim["max_velocity"]] * D
    inp.max_acceleration = [lim["max_acceleration"]] * D
    inp.max_jerk = [lim["max_jerk"]] * D
    per_call, wall, worst = [], [], 0.0
    for p in problems:
        ref = np.array(p["reference"])
        ours = np.array(p["filter_q"])
        inp.current_position = list(ref[0])
        inp.current_velocity = [0.0] * D
        inp.current_acceleration = [0.0] * D
        total = 0.0
        t0 = time.perf_counter()
        q = [ref[0]]
        for k in range(1, H):
            inp.target_position = list(ref[k])
            inp.target_velocity = [0.0] * D
            inp.target_acceleration = [0.0] * D
            otg.update(inp, out)
            total += out.calculation_duration * 1e-6  # reported in microseconds
            q.append(np.array(out.new_position))
            out.pass_to_input(inp)
        wall.append(time.perf_counter() - t0)
        per_call.append(total)
        worst = max(worst, float(np.max(np.abs(np.array(q) - ours))))
    r = summary_ms(per_call)
    r["python_wall_per_call_ms_including_binding_overhead"] = summary_ms(wall)["p50_ms"]
    r["max_abs_q_diff_vs_our_filter"] = worst
    return r


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fluxvla", default=os.environ.get("FLUXVLA_BIN", "build/apps/fluxvla/fluxvla"))
    ap.add_argument("--output", default="postprocess_bench.json")
    ap.add_argument("--calls", type=int, default=400)
    ap.add_argument("--warmup", type=int, default=50)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        dump = pathlib.Path(tmp) / "problems.json"
        ours1 = run_ours(args.fluxvla, args.calls, args.warmup, 1, dump)
        ours2 = run_ours(args.fluxvla, args.calls, args.warmup, 2)
        data = json.loads(dump.read_text())
    setting, problems = data["setting"], data["problems"]
    osqp_orig = run_osqp(problems, setting, 1e-2, 1e-3, 2000, False)
    osqp_tight = run_osqp(problems, setting, 1e-6, 1e-6, 20000, False)
    # The original's problem (no terminal viability box; its q differs from ours by that box).
    osqp_orig_problem = run_osqp(problems, setting, 1e-2, 1e-3, 2000, False, viable=False)
    ruck = run_ruckig(problems, setting)
    result = {
        "command": " ".join(sys.argv),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_average": os.getloadavg()},
        "setting": setting,
        "ours_mpc_threads1": ours1["ours_mpc"], "ours_mpc_threads2": ours2["ours_mpc"],
        "ours_filter_threads1": ours1["ours_filter"], "ours_filter_threads2": ours2["ours_filter"],
        "osqp_original_settings": osqp_orig, "osqp_tight": osqp_tight,
        "osqp_original_settings_original_problem": osqp_orig_problem, "ruckig": ruck,
        "original_reported": ours1["original_reported"],
    }
    best_mpc = min(ours1["ours_mpc"]["p50_ms"], ours2["ours_mpc"]["p50_ms"])
    best_filter = min(ours1["ours_filter"]["p50_ms"], ours2["ours_filter"]["p50_ms"])
    result["ratios_p50"] = {
        "osqp_original_settings_over_ours_mpc": osqp_orig["p50_ms"] / best_mpc,
        "osqp_tight_over_ours_mpc": osqp_tight["p50_ms"] / best_mpc,
        "osqp_original_settings_original_problem_over_ours_mpc": osqp_orig_problem["p50_ms"] / best_mpc,
        "ruckig_over_ours_filter": ruck["p50_ms"] / best_filter,
        "ours_mpc_over_ours_filter": best_mpc / best_filter,
    }
    pathlib.Path(args.output).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: result[k] for k in ("ratios_p50",)}, indent=1))
    for k in ("ours_mpc_threads1", "ours_mpc_threads2", "ours_filter_threads1", "ours_filter_threads2",
              "osqp_original_settings", "osqp_tight", "osqp_original_settings_original_problem", "ruckig"):
        print(f"{k:28s} p50 {result[k]['p50_ms']:.4f} ms  mean {result[k]['mean_ms']:.4f} ms")


if __name__ == "__main__":
    main()
