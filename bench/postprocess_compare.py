#!/usr/bin/env python3
"""Trajectory post-processing benchmark: our JointMpc and JerkLimitedFilter against OSQP and
Ruckig on the same inputs, in one run, written as one JSON with ratios.

Setting (the seed's): 12 joints, 50-step horizon, tracking mode, warm solvers; the limits are the
ones `fluxvla postprocess bench` reports in its JSON (`setting.limits`, read from the built
processors' options, never assumed here); a synthetic rolling reference stream (two sinusoids +
noise per joint, each chunk 10 steps after the previous one, period 1/30 s). One repeat:
  1. `fluxvla postprocess bench --dump-problems` times our two backends (per-call latency of the
     12-joint call) with num_threads 1 and, separately, 2; each run writes the reference stream
     and our outputs.
  2. OSQP solves the same per-joint QPs (built from the formulation in joint_qp.h), one cached
     solver per joint updated in place and warm-started with the reference as the original does;
     its own reported solve time (info.solve_time) is summed over the 12 joints per call. Twice:
     with the original's settings (eps_abs 1e-2, max_iter 2000, no polishing) and with tight
     settings (eps 1e-6, max_iter 20000); each is compared with our solution (max |dq|). Once more
     with the original's settings on the original's problem (without our terminal viability box).
  3. Ruckig (12 DoF, no synchronization: joints independent) steps the same references waypoint to
     waypoint with zero target velocity/acceleration; its own calculation_duration is summed
     over the 49 steps per call. Its positions are compared with our filter's.
Repeats alternate the sides (ABBA: even repeats run ours first, odd repeats the references
first). Reported per side: the median over repeats of each run's p50, and the min-max of those p50s.

THE ratios (`ratios_p50`) are like for like: OSQP and Ruckig are single-threaded, so they are
divided by our num_threads 1 run. Our 2-thread run is reported separately, labelled
(`ratios_p50_ours_2_threads`); it is not what a 1-thread reference is comparable with.

Agreement (the run exits 1 after writing its JSON when a check fails; `agreement` records all):
  - Ruckig's positions vs our filter's, every step of every timed call: <= 1e-6 (the interop
    test's tolerance, tests/interop/test_postprocess_ruckig.py; both compute the same time-optimal
    profile, so only round-off separates them: measured 2.2e-14, 9.3e-13 before the closed-form
    profile selection).
  - OSQP tight vs our MPC, over the joint solves OSQP reports `solved` (3477 of 3600 at
    --calls 300; the other 123 stop at max_iter 20000): max |dq| <= 1e-3 rad. OSQP's eps 1e-6
    bounds its residuals, not its distance to the optimum; on this badly conditioned QP (a triple
    integrator) a residual-converged ADMM iterate still sits away from it. Measured (2026-12-17,
    every run identical): 1.05e-4 rad over the solved joints (1.2e-3 including the max_iter ones),
    so the tolerance leaves ~10x margin; a wrong formulation on either side moves q by far more
    (the original's problem without our viability box: 1.9e-1 rad; OSQP at the original's loose
    eps_abs 1e-2: 3.1e-2). Those two are recorded, not gated.
  - Our runs agree with each other (1 and 2 threads, every repeat): identical positions, since the
    joints are solved independently and deterministically.
  - Ours: no fallbacks, limits held (max limit ratio <= 1 + 1e-9).
  `--perturb-ours X` adds X to our dumped MPC and filter positions before the comparisons: a
  planted disagreement to show that the run then fails (not for measurements).
Usage: python3 bench/postprocess_compare.py --fluxvla build/apps/fluxvla/fluxvla --output out.json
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
import osqp
import ruckig
import scipy.sparse as sp

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests" / "interop"))
from test_postprocess_osqp import build_qp  # noqa: E402  (the same QP the interop test checks)

RUCKIG_TOLERANCE = 1e-6
OSQP_TIGHT_TOLERANCE = 1e-3  # rad; measured 1.05e-4 (see the docstring)
LIMIT_RATIO_TOLERANCE = 1e-9


def summary_ms(samples_s):
    a = np.array(samples_s) * 1e3
    return {"count": int(a.size), "mean_ms": float(a.mean()), "p50_ms": float(np.median(a)),
            "p90_ms": float(np.percentile(a, 90)), "min_ms": float(a.min()), "max_ms": float(a.max())}


def per_joint(value, joints):
    """A limit from the bench JSON as one value per joint (a scalar, a one-entry list or a list)."""
    v = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if v.size == 1:
        v = np.full(joints, v[0])
    if v.size < joints:
        raise SystemExit(f"postprocess_compare: limit {value!r} has fewer entries than {joints} joints")
    return v[:joints]


def limits_of(setting):
    lim, D = setting["limits"], setting["joints"]
    return (per_joint(lim["max_velocity"], D), per_joint(lim["max_acceleration"], D), per_joint(lim["max_jerk"], D))


def run_ours(fluxvla, calls, warmup, threads, dump):
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "ours.json"
        cmd = [fluxvla, "postprocess", "bench", "--calls", str(calls), "--warmup", str(warmup), "--threads",
               str(threads), "--output", str(out), "--dump-problems", str(dump)]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        return json.loads(out.read_text())


def run_osqp(problems, setting, eps_abs, eps_rel, max_iter, polishing, viable=True):
    H, D, dt = setting["horizon"], setting["joints"], setting["period_s"]
    V, A, J = limits_of(setting)
    weights = (3.0, 1e-4, 0.0, 0.0)
    # The original's variables: q, v, a*dt, j*dt (a diagonal rescaling of ours; same minimiser).
    scale = np.concatenate([np.ones(2 * H), np.full(H, 1 / dt), np.full(H - 1, 1 / dt)])
    S = sp.diags(scale)
    solvers = []
    first = np.array(problems[0]["reference"])
    for d in range(D):
        P, q, Am, l, u = build_qp(first[:, d], dt, (first[0, d], 0, 0), (V[d], A[d], J[d]), weights, viable)
        m = osqp.OSQP()
        m.setup((S @ P @ S).tocsc(), scale * q, (Am @ S).tocsc(), l, u, eps_abs=eps_abs, eps_rel=eps_rel,
                max_iter=max_iter, polishing=polishing, warm_starting=True, verbose=False)
        solvers.append(m)
    per_call, iters, worst, worst_solved, not_solved = [], [], 0.0, 0.0, 0
    for p in problems:
        ref = np.array(p["reference"])
        ours = np.array(p["solution_q"])
        total = 0.0
        for d in range(D):
            _, q, _, l, u = build_qp(ref[:, d], dt, (ref[0, d], 0, 0), (V[d], A[d], J[d]), weights, viable)
            m = solvers[d]
            m.update(q=scale * q, l=l, u=u)
            x0 = np.zeros(4 * H - 1)
            x0[:H] = ref[:, d]  # the original's warm start: primal = reference
            m.warm_start(x=x0)
            res = m.solve(raise_error=False)
            total += res.info.solve_time
            iters.append(res.info.iter)
            diff = float(np.max(np.abs(res.x[:H] - ours[:, d])))
            worst = max(worst, diff)
            if res.info.status == "solved":
                worst_solved = max(worst_solved, diff)
            else:
                not_solved += 1
        per_call.append(total)
    r = summary_ms(per_call)
    r.update({"settings": {"eps_abs": eps_abs, "eps_rel": eps_rel, "max_iter": max_iter, "polishing": polishing,
                           "viable_terminal_state": viable},
              "mean_iterations_per_joint": float(np.mean(iters)), "max_iterations_per_joint": int(np.max(iters)),
              "joint_solves_not_solved": int(not_solved), "max_abs_q_diff_vs_ours": worst,
              "max_abs_q_diff_vs_ours_solved_only": worst_solved})
    return r


def run_ruckig(problems, setting):
    H, D, dt = setting["horizon"], setting["joints"], setting["period_s"]
    V, A, J = limits_of(setting)
    otg = ruckig.Ruckig(D, dt)
    inp, out = ruckig.InputParameter(D), ruckig.OutputParameter(D)
    inp.synchronization = ruckig.Synchronization.No
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(V), list(A), list(J)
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


def load_dump(path, perturb):
    data = json.loads(pathlib.Path(path).read_text())
    for p in data["problems"]:
        if perturb:
            p["solution_q"] = (np.array(p["solution_q"]) + perturb).tolist()
            p["filter_q"] = (np.array(p["filter_q"]) + perturb).tolist()
    return data


def positions(data):
    return (np.array([p["solution_q"] for p in data["problems"]]), np.array([p["filter_q"] for p in data["problems"]]))


def median_and_spread(runs, key="p50_ms"):
    values = [r[key] for r in runs]
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "runs": values}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fluxvla", default=os.environ.get("FLUXVLA_BIN", "build/apps/fluxvla/fluxvla"))
    ap.add_argument("--output", default="postprocess_bench.json")
    ap.add_argument("--calls", type=int, default=400)
    ap.add_argument("--warmup", type=int, default=50)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--perturb-ours", type=float, default=0.0,
                    help="add this to our dumped positions before the comparisons (plants a disagreement)")
    args = ap.parse_args()

    names = ["ours_mpc_threads1", "ours_filter_threads1", "ours_mpc_threads2", "ours_filter_threads2",
             "osqp_original_settings", "osqp_tight", "osqp_original_settings_original_problem", "ruckig"]
    runs = {k: [] for k in names}
    setting, reference_q, self_diff = None, None, 0.0
    ours_checks = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            def ours_side():
                nonlocal setting, reference_q, self_diff
                for threads in (1, 2):
                    dump = pathlib.Path(tmp) / f"problems_{r}_{threads}.json"
                    res = run_ours(args.fluxvla, args.calls, args.warmup, threads, dump)
                    if res["setting"]["threads"] != threads:
                        sys.exit(f"postprocess_compare: asked for {threads} threads, the run reports "
                                 f"{res['setting']['threads']}")
                    runs[f"ours_mpc_threads{threads}"].append(res["ours_mpc"])
                    runs[f"ours_filter_threads{threads}"].append(res["ours_filter"])
                    ours_checks.append({"repeat": r, "threads": threads, "setting_threads": res["setting"]["threads"],
                                        "mpc_fallbacks": res["ours_mpc"]["fallbacks"],
                                        "filter_fallbacks": res["ours_filter"]["fallbacks"],
                                        "mpc_max_limit_ratio": res["ours_mpc"]["max_limit_ratio"],
                                        "filter_max_limit_ratio": res["ours_filter"]["max_limit_ratio"]})
                    data = load_dump(dump, args.perturb_ours if (r, threads) == (0, 1) else 0.0)
                    if setting is None:
                        setting = data["setting"]
                        (pathlib.Path(tmp) / "reference.json").write_text(json.dumps(data))
                        reference_q = positions(data)
                    else:
                        q = positions(data)
                        self_diff = max(self_diff, float(np.max(np.abs(q[0] - reference_q[0]))),
                                        float(np.max(np.abs(q[1] - reference_q[1]))))

            def reference_side():
                # The references run on the first repeat's dump (the stream is the same every run).
                data = json.loads((pathlib.Path(tmp) / "reference.json").read_text())
                s, problems = data["setting"], data["problems"]
                runs["osqp_original_settings"].append(run_osqp(problems, s, 1e-2, 1e-3, 2000, False))
                runs["osqp_tight"].append(run_osqp(problems, s, 1e-6, 1e-6, 20000, False))
                # The original's problem (no terminal viability box; its q differs from ours by that box).
                runs["osqp_original_settings_original_problem"].append(
                    run_osqp(problems, s, 1e-2, 1e-3, 2000, False, viable=False))
                runs["ruckig"].append(run_ruckig(problems, s))

            if r % 2 == 0:  # the references need a dump, so repeat 0 starts with ours
                ours_side()
                reference_side()
            else:
                reference_side()
                ours_side()
            print(f"repeat {r}: ours mpc 1t {runs['ours_mpc_threads1'][-1]['p50_ms']:.3f} ms, "
                  f"osqp {runs['osqp_original_settings'][-1]['p50_ms']:.2f} ms, "
                  f"filter 1t {runs['ours_filter_threads1'][-1]['p50_ms']:.3f} ms, "
                  f"ruckig {runs['ruckig'][-1]['p50_ms']:.3f} ms", flush=True)

    med = {k: median_and_spread(v) for k, v in runs.items()}
    m = {k: v["median"] for k, v in med.items()}

    def ratio(num, den):
        paired = [a["p50_ms"] / b["p50_ms"] for a, b in zip(runs[num], runs[den])]
        return {"ratio_of_medians": m[num] / m[den], "per_repeat_min": min(paired), "per_repeat_max": max(paired)}

    worst = lambda k, field: max(x[field] for x in runs[k])  # noqa: E731
    agreement = {
        "ruckig_vs_our_filter_max_abs_q": {"value": worst("ruckig", "max_abs_q_diff_vs_our_filter"),
                                           "tolerance": RUCKIG_TOLERANCE},
        "osqp_tight_solved_vs_our_mpc_max_abs_q": {"value": worst("osqp_tight", "max_abs_q_diff_vs_ours_solved_only"),
                                                   "tolerance": OSQP_TIGHT_TOLERANCE},
        "our_runs_vs_each_other_max_abs_q": {"value": self_diff, "tolerance": 0.0},
        "ours_fallbacks": {"value": max(max(c["mpc_fallbacks"], c["filter_fallbacks"]) for c in ours_checks),
                           "tolerance": 0},
        "ours_max_limit_ratio_minus_1": {
            "value": max(max(c["mpc_max_limit_ratio"], c["filter_max_limit_ratio"]) for c in ours_checks) - 1.0,
            "tolerance": LIMIT_RATIO_TOLERANCE},
        "recorded_not_gated": {
            "osqp_original_settings_vs_our_mpc_max_abs_q": worst("osqp_original_settings", "max_abs_q_diff_vs_ours"),
            "osqp_tight_all_solves_vs_our_mpc_max_abs_q": worst("osqp_tight", "max_abs_q_diff_vs_ours"),
            "osqp_original_problem_vs_our_mpc_max_abs_q": worst("osqp_original_settings_original_problem",
                                                                "max_abs_q_diff_vs_ours")},
    }
    for k, v in agreement.items():
        if "tolerance" in v:
            v["ok"] = bool(v["value"] <= v["tolerance"])
    agreement["ok"] = all(v["ok"] for v in agreement.values() if isinstance(v, dict) and "ok" in v)
    if args.perturb_ours:
        agreement["planted_perturbation_of_our_positions"] = args.perturb_ours

    result = {
        "command": " ".join(sys.argv),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_average": os.getloadavg()},
        "setting": setting,
        "repeats": args.repeats,
        "order": "ABBA over repeats: even repeats ours (1 then 2 threads) then references, odd repeats the reverse",
        "threads": {"ours_mpc_threads1": 1, "ours_filter_threads1": 1, "ours_mpc_threads2": 2,
                    "ours_filter_threads2": 2, "osqp": 1, "ruckig": 1,
                    "note": "OSQP 1.1.3 (QDLDL) and Ruckig 0.19.4 have no threading; ours: num_threads of the "
                            "processors, as reported back in each run's setting.threads"},
        "setup": {
            "ours": "one fluxvla process per run; processors built once, 50 untimed warm-up calls, then --calls "
                    "timed 12-joint calls (wall clock per call)",
            "osqp": "one OSQP solver per joint set up once, updated in place and warm-started per call; its own "
                    "info.solve_time summed over the 12 joints (Python overhead excluded)",
            "ruckig": "one Ruckig instance for all 12 DoF; its own calculation_duration summed over the 49 steps "
                      "(Python binding overhead excluded; the wall time with it is reported too)"},
        "ours_thread_checks": ours_checks,
        "median_p50_ms": {k: v for k, v in med.items()},
        "runs": runs,
        "ratios_p50": {
            "osqp_original_settings_over_ours_mpc_threads1": ratio("osqp_original_settings", "ours_mpc_threads1"),
            "osqp_tight_over_ours_mpc_threads1": ratio("osqp_tight", "ours_mpc_threads1"),
            "osqp_original_settings_original_problem_over_ours_mpc_threads1":
                ratio("osqp_original_settings_original_problem", "ours_mpc_threads1"),
            "ruckig_over_ours_filter_threads1": ratio("ruckig", "ours_filter_threads1"),
            "ours_mpc_threads1_over_ours_filter_threads1": ratio("ours_mpc_threads1", "ours_filter_threads1"),
        },
        "ratios_p50_ours_2_threads": {
            "note": "ours on 2 threads against the 1-thread references: not like for like, for context only",
            "osqp_original_settings_over_ours_mpc_threads2": ratio("osqp_original_settings", "ours_mpc_threads2"),
            "ruckig_over_ours_filter_threads2": ratio("ruckig", "ours_filter_threads2"),
        },
        "agreement": agreement,
    }
    pathlib.Path(args.output).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: result[k] for k in ("ratios_p50", "agreement")}, indent=1))
    for k in names:
        print(f"{k:40s} median p50 {m[k]:.4f} ms  (runs {med[k]['min']:.4f} .. {med[k]['max']:.4f})")
    if not agreement["ok"]:
        print("postprocess_compare: the two sides disagree (see `agreement`)", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
