"""The runtime's chunk schedule and RTC alignment (src/fluxvla/runtime/chunk_schedule.h, rtc.h)
against an independent numpy reimplementation of the formulas in DESIGN.md section 8, on random
schedules: random horizons, periods, execute horizons, observation ages and inference delays.

Formulas: delta = (t_query - t_ref) / dt; the aligned prefix row j is the previous chunk linearly
resampled at delta + j (clamped to its last row); `remaining` counts rows with delta + j <= H - 1;
the committed prefix d = ceil(max(last 8 delays) / dt), clamped to `remaining`. A row of a chunk
observed at t_obs is planned for t_obs + i dt and is stale when t_obs + (i + 1/2) dt < t_ready;
tick t executes row round((t - t_obs) / dt) of the newest chunk when it exists and is fresh.
"""
import json
import math
import subprocess

import numpy as np
import pytest

from conftest import BUILD_DIR

PROBE = BUILD_DIR / "tests" / "runtime" / "rtc_schedule_probe"


@pytest.fixture(scope="module")
def probe():
    if not PROBE.exists():
        pytest.skip(f"probe not built at {PROBE}")

    def run(spec):
        proc = subprocess.run([str(PROBE)], input=json.dumps(spec), capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout)

    return run


def align(prev, t_ref, t_query, dt, rows):
    h = prev.shape[0]
    delta = (t_query - t_ref) / dt
    shift = max(delta, 0.0)
    last = h - 1
    remaining = int(math.floor(last - shift + 1e-9)) + 1 if shift <= last + 1e-9 else 0
    x = np.minimum(shift + np.arange(rows), last)
    i0 = np.minimum(np.floor(x).astype(int), h - 1)
    i1 = np.minimum(i0 + 1, h - 1)
    frac = (x - i0)[:, None]
    out = prev[i0].astype(np.float64) + frac * (prev[i1].astype(np.float64) - prev[i0].astype(np.float64))
    return out.astype(np.float32), remaining, delta


class Schedule:
    """The reference model of ActionChunkSchedule."""

    def __init__(self, h, d, dt, s, asynchronous, route, prefix_steps):
        self.h, self.d, self.dt, self.s, self.asynchronous = h, d, dt, s, asynchronous
        self.route, self.prefix_steps = route, prefix_steps
        self.chunk = None
        self.delays = []
        self.last_request = 0.0
        self.executed_in_chunk = 0
        self.chunk_index = -1

    def row_at(self, t):
        return int(math.floor((t - self.t_obs) / self.dt + 0.5))

    def wants(self, t):
        if self.chunk is None:
            return True
        if self.asynchronous:
            return t - self.last_request >= (self.s - 0.5) * self.dt
        return self.executed_in_chunk >= self.s or self.row_at(t) >= self.h

    def rtc(self, t_obs):
        if self.route == "none" or self.chunk is None:
            return "none", 0, None
        prefix, remaining, _ = align(self.model, self.t_obs, t_obs, self.dt, self.h)
        if self.prefix_steps > 0:
            d = self.prefix_steps
        else:
            worst = max(self.delays)
            d = int(math.ceil(worst / self.dt - 1e-9)) if worst > 0 else 0
        return self.route, min(d, remaining), prefix

    def install(self, commands, model, t_obs, t_ready):
        self.chunk, self.model, self.t_obs, self.t_ready = commands, model, t_obs, t_ready
        stale = 0
        while stale < self.h and t_obs + (stale + 0.5) * self.dt < t_ready - 1e-9:
            stale += 1
        self.first_fresh = stale
        self.executed_in_chunk = 0
        self.chunk_index += 1
        self.delays = (self.delays + [t_ready - t_obs])[-8:]
        return stale

    def tick(self, t):
        if self.chunk is None:
            return None
        row = self.row_at(t)
        if row < self.first_fresh or row >= self.h or t < self.t_ready - 1e-9:
            return None
        self.executed_in_chunk += 1
        return row


def random_schedule(rng, asynchronous, route):
    h = int(rng.integers(4, 24))
    d = int(rng.integers(1, 5))
    dt = float(rng.choice([0.02, 0.05, 0.1])) * float(rng.uniform(0.9, 1.1))
    s = int(rng.integers(1, h + 1))
    prefix_steps = int(rng.choice([0, 0, 2]))
    ref = Schedule(h, d, dt, s, asynchronous, route, prefix_steps)
    t0 = float(rng.uniform(0, 100))  # absolute clock offsets must not matter
    events, expected = [], []
    pending = None
    for k in range(int(rng.integers(20, 80))):
        t = t0 + k * dt
        if pending is not None and pending["t_ready"] <= t + 1e-12:
            model = pending["model"]
            if asynchronous:
                t_obs, t_ready = pending["t_obs"], pending["t_ready"]
            else:  # the robot waited: the chunk starts at this tick
                t_obs = t_ready = t
            events.append({"op": "install", "commands": pending["commands"], "model": model.tolist(),
                           "t_obs": t_obs, "t_ready": t_ready})
            expected.append(("install", ref.install(pending["commands"], model, t_obs, t_ready)))
            pending = None
        if pending is None:
            events.append({"op": "wants", "t": t})
            wants = ref.wants(t)
            expected.append(("wants", wants))
            if wants:
                t_obs = t - float(rng.uniform(0, dt))  # the observation's age
                events.append({"op": "rtc", "t_obs": t_obs})
                expected.append(("rtc", ref.rtc(t_obs)))
                events.append({"op": "request", "t": t, "t_obs": t_obs})
                expected.append(("request", None))
                ref.last_request = t
                delay = float(rng.uniform(0, min(s, h) * dt * 1.2))
                model = rng.normal(size=(h, 3)).astype(np.float32)
                commands = [i + 0.001 * j for i in range(h) for j in range(d)]  # row numbers
                pending = {"t_obs": t_obs, "t_ready": t_obs + delay, "model": model, "commands": commands}
        events.append({"op": "tick", "t": t})
        row = ref.tick(t)
        expected.append(("tick", row, t, getattr(ref, "t_obs", None), getattr(ref, "t_ready", None)))
    spec = {"horizon": h, "dim": d, "period": dt, "execute_steps": s, "asynchronous": asynchronous,
            "route": route, "prefix_steps": prefix_steps, "events": events}
    return spec, expected, ref


@pytest.mark.parametrize("seed", range(40))
def test_alignment_matches_the_formula(probe, seed):
    rng = np.random.default_rng(seed)
    h, dm = int(rng.integers(2, 30)), int(rng.integers(1, 9))
    prev = rng.normal(size=(h, dm)).astype(np.float32)
    dt = float(rng.uniform(0.005, 0.2))
    t_ref = float(rng.uniform(-5, 5))
    t_query = t_ref + float(rng.uniform(0, 1.3 * h)) * dt
    rows = int(rng.integers(1, 2 * h))
    out = probe({"events": [{"op": "align", "previous": prev.tolist(), "t_ref": t_ref, "t_query": t_query,
                             "period": dt, "rows": rows}]})["results"][0]
    want, remaining, delta = align(prev, t_ref, t_query, dt, rows)
    assert out["remaining"] == remaining
    assert out["delta"] == pytest.approx(delta, abs=1e-9)
    np.testing.assert_allclose(np.array(out["prefix"], dtype=np.float32), want, atol=2e-6)


@pytest.mark.parametrize("seed", range(30))
@pytest.mark.parametrize("asynchronous,route", [(True, "guidance_vjp"), (True, "none"), (False, "prefix")])
def test_random_schedules_match_the_reference(probe, seed, asynchronous, route):
    rng = np.random.default_rng(1000 + seed)
    spec, expected, ref = random_schedule(rng, asynchronous, route)
    got = probe(spec)
    assert len(got["results"]) == len(expected)
    executed = 0
    for i, ((kind, *want), res) in enumerate(zip(expected, got["results"])):
        where = f"event {i} ({kind}) of seed {seed}"
        if kind == "install":
            assert res["stale"] == want[0], where
        elif kind == "wants":
            assert res["wants"] == want[0], where
        elif kind == "rtc":
            w_route, w_len, w_prefix = want[0]
            assert res["route"] == w_route, where
            assert res["prefix_length"] == w_len, where
            if w_prefix is not None:
                np.testing.assert_allclose(np.array(res["prefix"], dtype=np.float32), w_prefix, atol=2e-6,
                                           err_msg=where)
        elif kind == "tick":
            row, t, t_obs, t_ready = want
            assert res["executed"] == (row is not None), where
            if row is not None:
                executed += 1
                assert res["row"] == row, where
                # The command is the row planned for this tick (commands encode their row), never a
                # stale one: planned within half a period of the tick, after its chunk arrived.
                assert res["command"][0] == pytest.approx(row), where
                assert abs(t_obs + row * spec["period"] - t) <= spec["period"] / 2 + 1e-9, where
                assert t >= t_ready - 1e-9, where
    assert got["stats"]["executed"] == executed
