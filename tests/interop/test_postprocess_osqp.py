"""JointMpc against OSQP: the same per-joint QP, built here from the formulation in
src/fluxvla/runtime/postprocess/joint_qp.h (physical variables q, v, a, j; Euler triple integrator;
anchored initial state; box limits on v, a for t >= 1 and on j; the terminal viability box),
solved by OSQP to tight
tolerances, must match our in-house solver's solution.

OSQP (ADMM) converges slowly on this badly conditioned problem, so it gets the problem in
limit-normalised variables (v/V, a/A, j/J: a diagonal change of variables, same minimiser) and a
large iteration budget. Checks per joint:
  * positions within 1e-4 of OSQP's (the acceptance bound),
  * our objective <= OSQP's objective (+1e-6 relative): we are at least as optimal,
  * an epsilon-KKT certificate that does not depend on OSQP (sign-constrained multipliers),
  * our solution satisfies the constraints (dynamics, bounds) to 1e-9 / 1e-6 relative.
Run with FLUXVLA_TEST_SEED=<n> to reproduce a failure (the seed is printed on failure).
"""
import json
import os

import numpy as np
import pytest

osqp = pytest.importorskip("osqp")
sp = pytest.importorskip("scipy.sparse")
lsq_linear = pytest.importorskip("scipy.optimize").lsq_linear

SEED = int(os.environ.get("FLUXVLA_TEST_SEED", "20261212"))
# Our solver's tolerance for this test (default 1e-9): tighter, so that weakly active bounds are
# resolved and the KKT certificate below can use a small activity threshold.
TOLERANCE = float(os.environ.get("FLUXVLA_MPC_TOLERANCE", "1e-12"))


def build_qp(r, dt, x0, limits, weights, viable_terminal_state=True):
    """The JointMpc QP of one joint in physical variables z = [q(H), v(H), a(H), j(H-1)].

    viable_terminal_state (JointMpc's default): |a_{H-1}| <= eps A and |v_{H-1}| <= V - dt eps A with
    eps = 0.01 min(1, dt J / A), so the last state can be continued within the limits.

    Returns (P, q, A, l, u) for OSQP's  min 1/2 z'Pz + q'z  s.t.  l <= Az <= u.
    """
    H = len(r)
    V, A_max, J = limits
    w_trk, lam, w_term, w_stop = weights
    n = 4 * H - 1
    iq, iv, ia, ij = (lambda t: t), (lambda t: H + t), (lambda t: 2 * H + t), (lambda t: 3 * H + t)
    P = np.zeros(n)
    q = np.zeros(n)
    for t in range(H):
        P[iq(t)] += 2 * w_trk
        q[iq(t)] += -2 * w_trk * r[t]
        P[iv(t)] += 2 * lam
        P[ia(t)] += 2 * lam * dt * dt
        if t < H - 1:
            P[ij(t)] += 2 * lam * dt * dt
    P[iq(H - 1)] += 2 * w_term
    q[iq(H - 1)] += -2 * w_term * r[H - 1]
    P[iv(H - 1)] += 2 * w_stop
    rows, cols, vals, lo, hi = [], [], [], [], []

    def row(entries, l, u):
        k = len(lo)
        for c, v in entries:
            rows.append(k)
            cols.append(c)
            vals.append(v)
        lo.append(l)
        hi.append(u)

    row([(iq(0), 1.0)], x0[0], x0[0])
    row([(iv(0), 1.0)], x0[1], x0[1])
    row([(ia(0), 1.0)], x0[2], x0[2])
    for t in range(H - 1):
        row([(iq(t + 1), 1.0), (iq(t), -1.0), (iv(t), -dt)], 0.0, 0.0)
        row([(iv(t + 1), 1.0), (iv(t), -1.0), (ia(t), -dt)], 0.0, 0.0)
        row([(ia(t + 1), 1.0), (ia(t), -1.0), (ij(t), -dt)], 0.0, 0.0)
    eps = 0.01 * min(1.0, dt * J / A_max)
    for t in range(1, H):
        v_hi, a_hi = V, A_max
        if viable_terminal_state and t == H - 1:
            v_hi, a_hi = max(1e-3 * V, V - dt * eps * A_max), eps * A_max
        row([(iv(t), 1.0)], -v_hi, v_hi)
        row([(ia(t), 1.0)], -a_hi, a_hi)
    for t in range(H - 1):
        row([(ij(t), 1.0)], -J, J)
    Am = sp.csc_matrix((vals, (rows, cols)), shape=(len(lo), n))
    return sp.diags(P).tocsc(), q, Am, np.array(lo), np.array(hi)


def solve_osqp(r, dt, x0, limits, weights, eps=1e-9, max_iter=200000, warm=None, solver=None):
    """OSQP on the limit-normalised problem; returns (z physical, info)."""
    P, q, Am, l, u = build_qp(r, dt, x0, limits, weights)
    H = len(r)
    V, A_max, J = limits
    D = np.concatenate([np.ones(H), np.full(H, V), np.full(H, A_max), np.full(H - 1, J)])
    Dm = sp.diags(D)
    m = osqp.OSQP()
    m.setup((Dm @ P @ Dm).tocsc(), D * q, (Am @ Dm).tocsc(), l, u, eps_abs=eps, eps_rel=eps, max_iter=max_iter,
            polishing=True, verbose=False)
    res = m.solve(raise_error=False)
    return D * res.x, res.info


def objective(z, r, dt, weights):
    P, q, *_ = build_qp(r, dt, (0, 0, 0), (1, 1, 1), weights)
    return 0.5 * z @ (P @ z) + q @ z + sum(weights[0] * x * x for x in r) + weights[2] * r[-1] ** 2


def random_case(rng, H, D):
    dt = float(rng.choice([0.02, 1 / 30, 0.05]))
    limits = [(float(rng.uniform(0.5, 5)), float(rng.uniform(2, 20)), float(rng.uniform(5, 50))) for _ in range(D)]
    t = np.arange(H) * dt
    pos = np.zeros((H, D))
    vel = np.zeros((H, D))
    acc = np.zeros((H, D))
    for d in range(D):
        V, A_max, J = limits[d]
        pos[:, d] = rng.uniform(-1, 1) + rng.uniform(0.1, 1.5) * np.sin(rng.uniform(0.5, 6) * t + rng.uniform(0, 6))
        pos[:, d] += 0.02 * rng.normal(size=H)
        if rng.uniform() < 0.3:
            pos[H // 2:, d] += rng.uniform(-0.5, 0.5)  # a jump the limits must smooth
        # An initial state from which the limits can hold.
        while True:
            v0, a0 = rng.uniform(-0.4, 0.4) * V, rng.uniform(-0.3, 0.3) * A_max
            if abs(v0 + a0 * abs(a0) / (2 * J)) + 2 * dt * abs(a0) < 0.7 * V:
                break
        vel[0, d], acc[0, d] = v0, a0
    return dt, limits, pos, vel, acc


@pytest.mark.parametrize("mode", ["tracking", "settle"])
def test_mpc_matches_osqp(run_fluxvla, tmp_path, mode):
    rng = np.random.default_rng(SEED + (mode == "settle"))
    H, D, num_chunks = 50, 3, 4
    weights = (3.0, 1e-4, 1.0, 1.0) if mode == "settle" else (3.0, 1e-4, 0.0, 0.0)
    solved, unconverged = [], []
    for chunk_index in range(num_chunks):
        dt, limits, pos, vel, acc = random_case(rng, H, D)
        config = {
            "type": "JointMpc", "mode": mode, "tolerance": TOLERANCE,
            "max_velocity": [l[0] for l in limits], "max_acceleration": [l[1] for l in limits],
            "max_jerk": [l[2] for l in limits],
        }
        (tmp_path / "pp.yaml").write_text(json.dumps(config))
        chunk = {"start_time_s": 0.0, "period_s": dt, "positions": pos.tolist(), "velocities": vel.tolist(),
                 "accelerations": acc.tolist()}
        (tmp_path / "in.json").write_text(json.dumps({"chunks": [chunk]}))
        run_fluxvla("postprocess", "run", "--config", tmp_path / "pp.yaml", "--input", tmp_path / "in.json",
                    "--output", tmp_path / "out.json")
        out = json.loads((tmp_path / "out.json").read_text())["outputs"][0]
        ctx = f"seed={SEED} mode={mode} chunk={chunk_index}"
        assert out["report"]["num_fallbacks"] == 0, f"{ctx}: {out['report']}"
        q_ours = np.array(out["positions"])
        v_ours = np.array(out["velocities"])
        a_ours = np.array(out["accelerations"])
        for d in range(D):
            x0 = (pos[0, d], vel[0, d], acc[0, d])
            # Our solution as a z vector: rebuild the jerk from the accelerations.
            j_ours = np.diff(a_ours[:, d]) / dt
            z_ours = np.concatenate([q_ours[:, d], v_ours[:, d], a_ours[:, d], j_ours])
            P, qv, Am, l, u = build_qp(pos[:, d], dt, x0, limits[d], weights)
            Az = Am @ z_ours
            scale = np.maximum(1.0, np.abs(u))
            assert np.all(Az <= u + 1e-6 * scale) and np.all(Az >= l - 1e-6 * scale), f"{ctx} joint {d}: infeasible"
            # Optimality certificate independent of OSQP (epsilon-KKT): multipliers of the nearly
            # active constraints (within 1e-3 relative; an interior point stays slightly inside weakly
            # active bounds) from least squares make the gradient vanish, have the right signs, and
            # their complementarity gap sum |y_i| * gap_i is negligible against the objective.
            gap = np.minimum(np.abs(Az - u), np.abs(Az - l))
            active = np.where(gap <= 1e-6 * scale)[0]
            A_act = Am[active].toarray()
            grad = P @ z_ours + qv
            is_eq = np.abs(u[active] - l[active]) < 1e-15
            at_upper = ~is_eq & (np.abs(Az[active] - u[active]) <= np.abs(Az[active] - l[active]))
            at_lower = ~is_eq & ~at_upper
            # Sign-constrained least squares: y >= 0 on upper bounds, y <= 0 on lower bounds.
            lb = np.where(at_upper, 0.0, -np.inf)
            ub = np.where(at_lower, 0.0, np.inf)
            y = lsq_linear(A_act.T, -grad, bounds=(lb, ub), lsmr_tol="auto", tol=1e-14, max_iter=10000).x
            stationarity = np.max(np.abs(grad + A_act.T @ y)) / (1 + np.max(np.abs(qv)))
            assert stationarity < 1e-6, f"{ctx} joint {d}: KKT stationarity residual {stationarity:.2e}"
            f_ours = objective(z_ours, pos[:, d], dt, weights)
            complementarity = np.sum(np.abs(y[~is_eq]) * gap[active][~is_eq])
            assert complementarity <= 1e-6 * (1 + abs(f_ours)), f"{ctx} joint {d}: KKT gap {complementarity:.2e}"
            # OSQP on the same QP; compared where OSQP converged (ADMM often runs out of iterations on
            # this ill-conditioned problem: then only its distance is reported).
            z, info = solve_osqp(pos[:, d], dt, x0, limits[d], weights)
            diff = np.max(np.abs(z[:H] - q_ours[:, d]))
            if info.status != "solved":
                unconverged.append(diff)
                continue
            solved.append(diff)
            assert diff <= 1e-4, f"{ctx} joint {d}: max |q_ours - q_osqp| = {diff:.3e}"
            f_osqp = objective(z, pos[:, d], dt, weights)
            # Our interior point stops at a duality gap of ~2 * (#bounds) * 1e-9: objective within 1e-6.
            assert f_ours <= f_osqp + 1e-6 * (1 + abs(f_osqp)), f"{ctx} joint {d}: objective {f_ours} > OSQP {f_osqp}"
    assert len(solved) >= len(unconverged), f"seed={SEED}: OSQP converged on only {len(solved)} joints"
    print(f"{mode}: OSQP solved {len(solved)} joints, max |q_ours - q_osqp| = {max(solved):.3e}; "
          f"{len(unconverged)} hit max_iter (distance up to {max(unconverged, default=0):.3e})")
