"""Policy serving (docs/serving.md) checked from Python: `fluxvla serve` against a pyzmq client
that speaks the original FluxVLA client's wire format, and against the protocol's version 2.

The artifact is a camera MlpPolicy (agent view + wrist, 32 x 32, plus the robot state) trained
for 30 steps on 3 scripted-expert demos of lift_cube in the module fixture (a few seconds).

Checked: a version-1 predict_action decodes to float32 [1, H, D] bitwise equal to
`fluxvla artifact predict` on the same obs_data bytes with seed 0 (the first answer after a reset);
ping, reset, get_status and get_metadata against the artifact's manifest; version-2 ids,
sessions, noise seeds and timing; every documented error code for malformed requests with the
server answering ping afterwards; tiny deadlines under concurrent DEALER load; 16 concurrent
clients getting the answers a single client gets; a lazy-pirate client surviving a server
SIGKILL + restart on the same port; `fluxvla infer --remote`; CURVE (allowed key, wrong key,
no CURVE, the non-loopback bind refusal, kill's permission).

Where the test depends on a name docs/serving.md does not pin down, the test says so:
`fluxvla artifact predict` (--observation, --seed, --out), `fluxvla infer --remote` replacing --artifact,
`fluxvla serve --max-message-mb / --allow-kill / --secret-key / --allow`, `fluxvla serve keygen`,
`fluxvla serve status`.
"""
import io
import json
import os
import signal
import socket
import subprocess
import threading
import time

import msgpack
import numpy as np
import pytest
import zmq
from PIL import Image

from conftest import SOURCE_DIR

CAMERA_CONFIG = SOURCE_DIR / "configs" / "mlp" / "mlp_camera_lift_cube.yaml"
RUNTIME_CONFIG = SOURCE_DIR / "configs" / "runtime" / "sim_lift_cube.yaml"
CAMERAS = ["observation.images.agentview", "observation.images.wrist"]
STATE_DIM = 8
TIMEOUT_MS = 20000  # a reply that takes longer is a hang, not slowness


def run(cmd, check=True, timeout=300):
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, cwd=SOURCE_DIR, timeout=timeout)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(map(str, cmd))} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return proc


# ---- the wire form (the original FluxVLA client's) --------------------------------------------

def jpeg(img, quality=95):
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="JPEG", quality=quality)
    return buf.getvalue()


def npy(arr):
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=False)
    return buf.getvalue()


def load_npy(value):
    """A reply array: npy bytes (v1 action_data, as the original client reads it) or, for the v2
    fields, either that or the {"__ndarray__": true, "data": npy} map (docs/serving.md does not
    say which of the two "npy float32 [H, D]" means there)."""
    if isinstance(value, dict) and value.get("__ndarray__"):
        value = value["data"]
    assert isinstance(value, bytes), type(value)
    return np.load(io.BytesIO(value), allow_pickle=False)


def smooth_image(rng, height, width):
    y, x = np.mgrid[0:height, 0:width].astype(np.float32)
    y, x = y / height, x / width
    chans = [128 + a * x + b * y + 30 * np.sin(6 * x + 4 * y + p)
             for a, b, p in rng.uniform([-100, -100, 0], [100, 100, 6], (3, 3))]
    return np.clip(np.stack(chans, -1) + rng.normal(0, 5, (height, width, 3)), 0, 255).astype(np.uint8)


def make_observation(seed, width=64, height=48):
    """{key: value} in the original client's wire form: JPEG q95 cameras, npy state, task."""
    rng = np.random.default_rng(seed)
    obs = {cam: {"__jpeg__": True, "data": jpeg(smooth_image(rng, height, width))} for cam in CAMERAS}
    obs["observation.state"] = {"__ndarray__": True, "data": npy(rng.normal(0, 1, STATE_DIM).astype(np.float32))}
    obs["task"] = "pick up the red cube"
    return obs


def v1_predict(obs_data):
    return msgpack.packb({"endpoint": "predict_action", "data": {"obs_data": obs_data, "unnorm_key": "lift_cube"}},
                         use_bin_type=True)


def v2(endpoint, id_, data=None, **fields):
    msg = {"version": 2, "id": id_, "endpoint": endpoint, **fields}
    if data is not None:
        msg["data"] = data
    return msgpack.packb(msg, use_bin_type=True)


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


CTX = zmq.Context.instance()


def apply_curve(sock, curve):
    if curve:
        sock.curve_serverkey = curve["server"].encode()
        sock.curve_publickey = curve["public"].encode()
        sock.curve_secretkey = curve["secret"].encode()


class Client:
    """A REQ client (one connection = one v1 session); call() returns the decoded reply or None
    after `timeout_ms` (the socket is then replaced: lazy pirate)."""

    def __init__(self, endpoint, curve=None, timeout_ms=TIMEOUT_MS):
        self.endpoint, self.curve, self.timeout_ms = endpoint, curve, timeout_ms
        self.reconnects = 0
        self._connect()

    def _connect(self):
        self.sock = CTX.socket(zmq.REQ)
        self.sock.setsockopt(zmq.LINGER, 0)
        apply_curve(self.sock, self.curve)
        self.sock.connect(self.endpoint)

    def call_raw(self, payload, timeout_ms=None):
        self.sock.send(payload)
        if not self.sock.poll(self.timeout_ms if timeout_ms is None else timeout_ms):
            self.sock.close()
            self.reconnects += 1
            self._connect()
            return None
        return self.sock.recv()

    def call(self, payload, timeout_ms=None):
        if isinstance(payload, dict):
            payload = msgpack.packb(payload, use_bin_type=True)
        raw = self.call_raw(payload, timeout_ms)
        return None if raw is None else msgpack.unpackb(raw, raw=False)

    def close(self):
        self.sock.close()


def ping_ok(endpoint, curve=None, timeout_ms=TIMEOUT_MS):
    c = Client(endpoint, curve, timeout_ms)
    try:
        reply = c.call({"endpoint": "ping"})
        return reply is not None and reply.get("status") == "ok"
    finally:
        c.close()


# ---- servers ----------------------------------------------------------------------------------

class Served:
    """`fluxvla serve ARTIFACT --bind tcp://127.0.0.1:PORT EXTRA...`, ready once it answers ping."""

    def __init__(self, fluxvla_bin, artifact, log_dir, *extra, port=None, curve=None, ready_timeout_s=60):
        self.port = port or free_port()
        self.endpoint = f"tcp://127.0.0.1:{self.port}"
        self.cmd = [str(fluxvla_bin), "serve", str(artifact), "--bind", self.endpoint, *map(str, extra)]
        self.log_path = log_dir / f"serve-{self.port}-{time.monotonic_ns()}.log"
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen(self.cmd, stdout=self.log, stderr=subprocess.STDOUT, cwd=SOURCE_DIR)
        deadline = time.monotonic() + ready_timeout_s
        while not ping_ok(self.endpoint, curve, timeout_ms=300):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise AssertionError(f"{' '.join(self.cmd)} did not answer ping (exit {self.proc.returncode}):\n"
                                     f"{self.output()[-3000:]}")

    def output(self):
        self.log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self, sig=signal.SIGTERM):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()


@pytest.fixture(scope="module")
def artifact(fluxvla_bin, tmp_path_factory):
    help_proc = run([fluxvla_bin, "serve", "--help"], check=False)
    assert help_proc.returncode == 0 and "fluxvla serve" in help_proc.stdout, "this fluxvla has no `serve` command"
    tmp = tmp_path_factory.mktemp("serve")
    datagen = tmp / "datagen.yaml"
    datagen.write_text(
        "datagen:\n"
        f"  tasks: [{SOURCE_DIR / 'configs' / 'sim' / 'tasks' / 'lift_cube.yaml'}]\n"
        "  episodes: 3\n  workers: 1\n  image_width: 32\n  image_height: 32\n  codec: h264\n  progress: false\n"
        f"  out: {tmp / 'demos'}\n")
    run([fluxvla_bin, "datagen", "sim", datagen])
    run([fluxvla_bin, "train", CAMERA_CONFIG, "--run-dir", tmp / "run", "--no-eval", "--set", f"dataset_root={tmp / 'demos'}",
         "--set", "train.max_steps=30", "--set", "train.checkpoint.every_steps=30", "--set", "train.log_every_steps=30",
         "--set", "data.loader.batch_size=8"])
    return tmp / "run" / "artifact"


@pytest.fixture(scope="module")
def manifest_env(artifact):
    return json.loads((artifact / "manifest.json").read_text())["info"]["model_env"]


@pytest.fixture(scope="module")
def server(fluxvla_bin, artifact, tmp_path_factory):
    s = Served(fluxvla_bin, artifact, tmp_path_factory.mktemp("serve-logs"))
    yield s
    s.stop()


@pytest.fixture
def serve(fluxvla_bin, artifact, tmp_path):
    """Starts extra servers for one test; all are stopped when it ends."""
    started = []

    def start(*extra, **kw):
        s = Served(fluxvla_bin, artifact, tmp_path, *extra, **kw)
        started.append(s)
        return s
    yield start
    for s in started:
        s.stop()


@pytest.fixture
def client(server):
    c = Client(server.endpoint)
    yield c
    c.close()


def predict_locally(run_fluxvla, artifact, obs_data, tmp_path, seed=0):
    """`fluxvla artifact predict ARTIFACT --observation OBS.msgpack --seed S --out actions.npy` (option names
    from the lead's brief; docs/serving.md only names `--observation OBS --seed 0`)."""
    obs_path, out = tmp_path / f"obs-{seed}.msgpack", tmp_path / f"actions-{seed}.npy"
    obs_path.write_bytes(obs_data)
    run_fluxvla("artifact", "predict", artifact, "--observation", obs_path, "--seed", seed, "--out", out)
    return np.load(out, allow_pickle=False)


# ---- version 1 --------------------------------------------------------------------------------

@pytest.mark.parametrize("width, height", [(32, 32), (224, 160)])  # the model's size, and one it resizes
def test_v1_predict_is_bitwise_the_local_prediction(client, artifact, manifest_env, run_fluxvla, tmp_path,
                                                    width, height):
    obs_data = msgpack.packb(make_observation(width + height, width, height), use_bin_type=True)
    assert client.call({"endpoint": "reset"}) == {"status": "ok"}
    raw = client.call_raw(v1_predict(obs_data))
    reply = msgpack.unpackb(raw, raw=False)
    assert "error" not in reply, reply
    assert set(reply) >= {"action_data", "infer_time"}
    assert isinstance(reply["action_data"], bytes)  # npy bytes, as the original client np.load()s them
    actions = np.load(io.BytesIO(reply["action_data"]), allow_pickle=False)
    H, D = manifest_env["action_horizon"], manifest_env["action_dim"]
    assert actions.dtype == np.float32 and actions.shape == (1, H, D)
    assert np.isfinite(actions).all()
    assert isinstance(reply["infer_time"], float) and 0 < reply["infer_time"] < 10
    local = predict_locally(run_fluxvla, artifact, obs_data, tmp_path)
    assert local.dtype == np.float32 and local.size == H * D
    assert local.reshape(H, D).tobytes() == actions[0].tobytes()  # bit for bit


def test_v1_ping_reset_status_and_metadata(client, manifest_env):
    assert client.call({"endpoint": "ping"}) == {"status": "ok"}
    assert client.call({"endpoint": "reset"}) == {"status": "ok"}
    before = client.call({"endpoint": "get_status"})
    assert before["status"] == "ok"
    for key in ("uptime_s", "total_requests", "avg_infer_time", "requests", "errors", "queue_depth",
                "queue_capacity", "sessions", "infer_ms", "server_ms"):
        assert key in before, key
    assert before["uptime_s"] >= 0 and isinstance(before["total_requests"], int)
    assert set(before["infer_ms"]) >= {"p50", "p99"} and set(before["server_ms"]) >= {"p50", "p99"}
    assert isinstance(before["requests"], dict) and isinstance(before["errors"], dict)
    assert 0 <= before["queue_depth"] <= before["queue_capacity"]
    reply = client.call_raw(v1_predict(msgpack.packb(make_observation(1), use_bin_type=True)))
    assert "error" not in msgpack.unpackb(reply, raw=False)
    after = client.call({"endpoint": "get_status"})
    assert after["total_requests"] >= before["total_requests"] + 1
    assert after["requests"].get("predict_action", 0) >= 1
    assert after["avg_infer_time"] > 0 and after["infer_ms"]["p99"] >= after["infer_ms"]["p50"] > 0
    assert after["uptime_s"] >= before["uptime_s"]

    meta = client.call({"endpoint": "get_metadata"})
    assert "error" not in meta, meta
    assert meta["protocol_versions"] == [1, 2]
    assert meta["action_horizon"] == manifest_env["action_horizon"]
    assert meta["action_dim"] == manifest_env["action_dim"]
    assert meta["model_action_dim"] == manifest_env["action_dim"]  # MlpPolicy: the action space itself
    assert meta["state_dim"] == manifest_env["state_dim"] == STATE_DIM
    cameras = [c if c.startswith("observation.images.") else f"observation.images.{c}" for c in meta["cameras"]]
    assert cameras == manifest_env["cameras"] == CAMERAS
    assert set(meta["observation_keys"]) >= set(CAMERAS) | {"observation.state"}
    for cam, size in meta["image_sizes"].items():
        assert size == [manifest_env["image_width"], manifest_env["image_height"]], cam
    assert len(meta["image_sizes"]) == len(CAMERAS)
    assert isinstance(meta["name"], str) and meta["fps"] > 0
    assert isinstance(meta["normalization_keys"], list)
    assert set(meta["rtc"]) >= {"prefix", "guidance", "trained_max_delay"}


def test_serve_status_prints_json(server, run_fluxvla, manifest_env):
    # `fluxvla serve status ENDPOINT [--metadata]`: get_status / get_metadata as JSON.
    status = json.loads(run_fluxvla("serve", "status", server.endpoint).stdout)
    assert status["status"] == "ok" and status["uptime_s"] >= 0
    meta = json.loads(run_fluxvla("serve", "status", server.endpoint, "--metadata").stdout)
    assert meta["action_horizon"] == manifest_env["action_horizon"]
    proc = run_fluxvla("serve", "status", f"tcp://127.0.0.1:{free_port()}", "--timeout-ms", "300", check=False)
    assert proc.returncode != 0  # nobody there: an error, not a hang


# ---- version 2 --------------------------------------------------------------------------------

def test_v2_echoes_ids_and_reports_timing(client, artifact, manifest_env, run_fluxvla, tmp_path):
    obs = make_observation(2)
    sent = time.time()
    reply = client.call(v2("predict_action", 41, {"observation": obs, "noise_seed": 0}, session="v2-timing",
                           sent_unix_s=sent))
    assert reply["version"] == 2 and reply["id"] == 41 and reply["status"] == "ok", reply
    assert reply["sent_unix_s"] == sent
    assert set(reply["server"]) >= {"received_unix_s", "queue_ms", "decode_ms", "infer_ms", "encode_ms"}
    assert abs(reply["server"]["received_unix_s"] - sent) < 60
    assert set(reply["timing"]) >= {"preprocess_s", "model_s", "denormalize_s"}
    assert reply["noise_seed"] == 0
    H, D = manifest_env["action_horizon"], manifest_env["action_dim"]
    actions, model_actions = load_npy(reply["actions"]), load_npy(reply["model_actions"])
    assert actions.dtype == np.float32 and actions.shape == (H, D)
    assert model_actions.dtype == np.float32 and model_actions.shape == (H, manifest_env["action_dim"])
    assert not np.array_equal(actions, model_actions)  # robot units vs normalized
    local = predict_locally(run_fluxvla, artifact, msgpack.packb(obs, use_bin_type=True), tmp_path)
    assert local.reshape(H, D).tobytes() == actions.tobytes()
    without_server = []
    for k, endpoint in enumerate(["ping", "reset", "get_status", "get_metadata"]):
        r = client.call(v2(endpoint, 100 + k, session="v2-timing"))
        assert r["version"] == 2 and r["id"] == 100 + k and r["status"] == "ok", (endpoint, r)
        if "server" not in r:
            without_server.append(endpoint)
    assert client.call(v2("get_metadata", 7))["action_horizon"] == H
    # docs/serving.md: "Every v2 reply has version, id, status and server: {...}".
    assert not without_server, f"v2 replies without `server`: {without_server}"


# ---- errors -----------------------------------------------------------------------------------

def _with(obs, key, value):
    return {**obs, key: value}


OBS = make_observation(3)
VALID_V1 = v1_predict(msgpack.packb(OBS, use_bin_type=True))
ERROR_CASES = [
    # name, request bytes, code, words the message must contain (docs: "each message names the field")
    ("not msgpack", b"\xc1garbage", "bad_request", []),
    ("truncated msgpack", VALID_V1[:-7], "bad_request", []),
    ("array not map", msgpack.packb([1, 2, 3]), "bad_request", []),
    ("empty message", b"", "bad_request", []),
    ("obs_data an int", msgpack.packb({"endpoint": "predict_action", "data": {"obs_data": 5, "unnorm_key": "k"}}),
     "bad_request", ["obs_data"]),
    ("obs_data not msgpack", msgpack.packb({"endpoint": "predict_action", "data": {"obs_data": b"\xc1\xc1"}},
                                           use_bin_type=True), "bad_request", ["obs_data"]),
    ("data missing", msgpack.packb({"endpoint": "predict_action"}), "bad_request", ["data"]),
    ("endpoint an int", msgpack.packb({"endpoint": 5}), "bad_request", ["endpoint"]),
    ("corrupt npy", v1_predict(msgpack.packb(_with(OBS, "observation.state",
                                                   {"__ndarray__": True, "data": b"\x93NUMPY garbage"}),
                                             use_bin_type=True)), "bad_request", ["observation.state"]),
    ("pickled npy", v1_predict(msgpack.packb(_with(OBS, "observation.state", {"__ndarray__": True, "data": (
        lambda b: (np.save(b, np.array([{"a": 1}], dtype=object), allow_pickle=True), b.getvalue())[1])(io.BytesIO())}),
        use_bin_type=True)), "bad_request", ["observation.state"]),
    ("corrupt jpeg", v1_predict(msgpack.packb(_with(OBS, CAMERAS[1], {"__jpeg__": True, "data": b"\xff\xd8\xffjunk"}),
                                              use_bin_type=True)), "bad_request", [CAMERAS[1]]),
    ("jpeg data an int", v1_predict(msgpack.packb(_with(OBS, CAMERAS[0], {"__jpeg__": True, "data": 3}),
                                                    use_bin_type=True)), "bad_request", [CAMERAS[0]]),
    ("unknown endpoint", msgpack.packb({"endpoint": "fly"}), "unknown_endpoint", ["fly"]),
    ("version 3", msgpack.packb({"version": 3, "id": 1, "endpoint": "ping"}), "unsupported_version", []),
    ("missing camera", v1_predict(msgpack.packb({k: v for k, v in OBS.items() if k != CAMERAS[1]},
                                                use_bin_type=True)), "policy_error", [CAMERAS[1]]),
    ("wrong state shape", v1_predict(msgpack.packb(_with(OBS, "observation.state", {
        "__ndarray__": True, "data": npy(np.zeros(3, np.float32))}), use_bin_type=True)), "policy_error",
     ["observation.state"]),
    ("kill unauthenticated", msgpack.packb({"endpoint": "kill"}), "forbidden", []),
]


@pytest.mark.parametrize("name, payload, code, words", ERROR_CASES, ids=[c[0] for c in ERROR_CASES])
def test_v1_errors_have_their_code_and_the_server_keeps_serving(server, name, payload, code, words):
    c = Client(server.endpoint)
    try:
        raw = c.call_raw(payload)
        assert raw is not None, f"{name}: no reply"
        reply = msgpack.unpackb(raw, raw=False)
        assert isinstance(reply, dict) and reply.get("code") == code, (name, reply)
        assert isinstance(reply["error"], str) and reply["error"]
        for w in words:
            assert w in reply["error"], (name, reply["error"])
        assert c.call({"endpoint": "ping"}) == {"status": "ok"}  # the same socket still works
    finally:
        c.close()
    assert ping_ok(server.endpoint)


V2_ERROR_CASES = [
    ("observation an int", v2("predict_action", 11, {"observation": 7}), "bad_request", ["observation"]),
    ("data missing", v2("predict_action", 12), "bad_request", ["data"]),
    ("noise_seed a string", v2("predict_action", 13, {"observation": OBS, "noise_seed": "x"}), "bad_request",
     ["noise_seed"]),
    ("unknown rtc route", v2("predict_action", 14, {"observation": OBS, "rtc": {"route": "teleport"}}),
     "bad_request", ["route"]),
    ("session an int", v2("ping", 15, session=3), "bad_request", ["session"]),
    ("deadline a string", v2("ping", 16, deadline_ms="soon"), "bad_request", ["deadline_ms"]),
    ("unknown endpoint", v2("fly", 17), "unknown_endpoint", ["fly"]),
    ("corrupt jpeg", v2("predict_action", 18, {"observation": _with(OBS, CAMERAS[0], {"__jpeg__": True,
                                                                                     "data": b"nope"})}),
     "bad_request", [CAMERAS[0]]),
    ("missing state", v2("predict_action", 19, {"observation": {k: v for k, v in OBS.items()
                                                                if k != "observation.state"}}),
     "policy_error", ["observation.state"]),
    ("kill unauthenticated", v2("kill", 20), "forbidden", []),
]


@pytest.mark.parametrize("name, payload, code, words", V2_ERROR_CASES, ids=[c[0] for c in V2_ERROR_CASES])
def test_v2_errors_echo_the_id(server, name, payload, code, words):
    reply = msgpack.unpackb(Client(server.endpoint).call_raw(payload), raw=False)
    expected_id = msgpack.unpackb(payload, raw=False)["id"]
    assert reply.get("code") == code, (name, reply)
    assert reply["version"] == 2 and reply["id"] == expected_id and reply["status"] == "error", reply
    assert isinstance(reply["error"], str)
    for w in words:
        assert w in reply["error"], (name, reply["error"])
    assert ping_ok(server.endpoint)


def test_oversized_message_is_refused_and_the_server_keeps_serving(serve):
    s = serve("--max-message-mb", 1)
    c = Client(s.endpoint)
    try:
        big = msgpack.packb({"endpoint": "predict_action", "data": {"obs_data": b"\0" * 1_500_000}}, use_bin_type=True)
        reply = c.call(big)
        assert reply is not None and reply.get("code") == "message_too_large", reply
        reply = c.call(VALID_V1)  # a normal request on the same connection
        assert "action_data" in reply, reply
        big2 = msgpack.packb({"version": 2, "id": 9, "endpoint": "ping", "pad": b"\0" * 1_500_000}, use_bin_type=True)
        reply2 = c.call(big2)
        assert reply2["code"] == "message_too_large", reply2
    finally:
        c.close()
    assert ping_ok(s.endpoint)
    status = Client(s.endpoint).call({"endpoint": "get_status"})
    assert status["errors"].get("message_too_large", 0) == 2, status["errors"]
    # docs/serving.md: an error reply to a v2 request also has version 2, id, status "error".
    assert reply2.get("version") == 2 and reply2.get("id") == 9 and reply2.get("status") == "error", reply2


# ---- deadlines, concurrency --------------------------------------------------------------------

def test_tiny_deadlines_under_load_are_deadline_exceeded_not_a_crash(server):
    dealers = []
    for _ in range(8):
        d = CTX.socket(zmq.DEALER)
        d.setsockopt(zmq.LINGER, 0)
        d.connect(server.endpoint)
        dealers.append(d)
    try:
        time.sleep(0.2)  # let every connection finish its handshake, so the requests arrive together
        sent = {}
        for k, d in enumerate(dealers):
            for j in range(8):
                rid = 1000 + 8 * k + j
                sent[rid] = k
                d.send_multipart([b"", v2("predict_action", rid, {"observation": OBS, "noise_seed": j},
                                          session=f"dl{k}", deadline_ms=0.001)])
        codes, got = {}, {}
        poller = zmq.Poller()
        for d in dealers:
            poller.register(d, zmq.POLLIN)
        deadline = time.monotonic() + 60
        while len(got) < len(sent) and time.monotonic() < deadline:
            for sock, _ in poller.poll(1000):
                frames = sock.recv_multipart()
                assert frames[0] == b"" and len(frames) == 2, frames[:1]  # the REQ-style envelope comes back
                reply = msgpack.unpackb(frames[1], raw=False)
                got[reply["id"]] = dealers.index(sock)
                status = "ok" if reply["status"] == "ok" else reply["code"]
                codes[status] = codes.get(status, 0) + 1
        assert got == sent  # every request answered once, on its own connection
        assert codes.get("deadline_exceeded", 0) >= 1, codes
        assert set(codes) <= {"ok", "deadline_exceeded", "overloaded"}, codes
    finally:
        for d in dealers:
            d.close()
    assert ping_ok(server.endpoint)
    # A generous deadline is met.
    reply = Client(server.endpoint).call(v2("predict_action", 5, {"observation": OBS}, deadline_ms=30000))
    assert reply["status"] == "ok", reply


def test_a_dealer_without_an_empty_delimiter_is_answered(server):
    # docs/serving.md: "the server answers with the routing envelope it received".
    d = CTX.socket(zmq.DEALER)
    d.setsockopt(zmq.LINGER, 0)
    d.connect(server.endpoint)
    try:
        d.send(v2("ping", 77))
        assert d.poll(TIMEOUT_MS), "no reply"
        frames = d.recv_multipart()
        assert len(frames) == 1, frames
        reply = msgpack.unpackb(frames[0], raw=False)
        assert reply["id"] == 77 and reply["status"] == "ok"
    finally:
        d.close()


def test_16_concurrent_clients_get_what_a_single_client_gets(server):
    clients, per_client = 16, 3
    # Image sizes differ between clients (a session keeps one size: the policy refuses a change).
    observations = {(c, k): make_observation(100 + 10 * c + k, 40 + 8 * (c % 4), 32 + 4 * c) for c in range(clients)
                    for k in range(per_client)}

    def request(cl, c, k, session):
        reply = cl.call(v2("predict_action", 10 * c + k, {"observation": observations[c, k], "noise_seed": 1000 + c},
                           session=session))
        assert reply is not None and reply["status"] == "ok" and reply["id"] == 10 * c + k, reply
        return load_npy(reply["actions"]).tobytes()

    single = Client(server.endpoint)
    expected = {(c, k): request(single, c, k, f"seq-{c}") for c in range(clients) for k in range(per_client)}
    single.close()
    assert len(set(expected.values())) == clients * per_client  # the observations really differ

    got, failures = {}, []
    barrier = threading.Barrier(clients)

    def worker(c):
        cl = Client(server.endpoint)
        try:
            barrier.wait(timeout=30)
            for k in range(per_client):
                got[c, k] = request(cl, c, k, f"par-{c}")
        except Exception as e:  # noqa: BLE001 - reported below
            failures.append(f"client {c}: {e!r}")
        finally:
            cl.close()
    threads = [threading.Thread(target=worker, args=(c,)) for c in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not failures, failures
    assert got == expected


# ---- restarts, the runtime's remote policy ------------------------------------------------------

def test_a_lazy_pirate_client_survives_a_server_restart(fluxvla_bin, artifact, tmp_path):
    port = free_port()
    first = Served(fluxvla_bin, artifact, tmp_path, port=port)
    second = None
    c = Client(first.endpoint, timeout_ms=1500)

    def predict(seed, tries=20):
        obs_data = msgpack.packb(make_observation(seed), use_bin_type=True)
        for _ in range(tries):
            reply = c.call(v1_predict(obs_data))
            if reply is not None:
                assert "error" not in reply, reply
                return load_npy(reply["action_data"])
        raise AssertionError(f"no reply after {tries} tries")
    try:
        before = [predict(s) for s in range(3)]
        first.stop(signal.SIGKILL)
        assert first.proc.returncode == -signal.SIGKILL
        # A request while the server is down times out; the client reconnects and retries.
        assert c.call(v1_predict(msgpack.packb(make_observation(0), use_bin_type=True)), timeout_ms=300) is None
        second = Served(fluxvla_bin, artifact, tmp_path, port=port)
        after = [predict(s) for s in range(3)]
        assert c.reconnects >= 1
        for a, b in zip(before, after):
            assert a.tobytes() == b.tobytes()  # the same policy answers the same observation
        status = c.call({"endpoint": "get_status"})
        assert status["uptime_s"] < 60 and status["requests"].get("predict_action", 0) >= 3
    finally:
        c.close()
        first.stop()
        if second is not None:
            second.stop()


def test_infer_runs_a_deployment_through_the_server(server, run_fluxvla, tmp_path):
    # `fluxvla infer CONFIG --remote ENDPOINT` (docs/serving.md) in place of --artifact; profile.json
    # carries the remote policy's per-request profile (roundtrip_ms, network_ms, ... percentiles).
    before = Client(server.endpoint).call({"endpoint": "get_status"})["requests"].get("predict_action", 0)
    run_fluxvla("infer", RUNTIME_CONFIG, "--remote", server.endpoint, "--duration", "2", "--out", tmp_path)
    p = json.loads((tmp_path / "profile.json").read_text())
    assert p["stop_reason"] == "duration"
    assert 35 <= p["ticks"] <= 42  # 2 s at 20 Hz
    assert p["stale_commands_executed"] == 0
    assert p["schedule"]["chunks"] >= 5
    text = json.dumps(p)
    for field in ("roundtrip_ms", "network_ms", "server_infer_ms"):
        assert field in text, field
    after = Client(server.endpoint).call({"endpoint": "get_status"})["requests"].get("predict_action", 0)
    assert after - before >= p["schedule"]["chunks"]


def test_the_robot_side_build_deploys_through_the_server(server, tmp_path):
    # The robot-side fluxvla (FLUXVLA_WITH_TORCH=OFF, scripts/test stage robot-side, which runs
    # before this stage) has no local policy; --remote is how it deploys.
    robot_bin = SOURCE_DIR / "build-robot" / "apps" / "fluxvla" / "fluxvla"
    if not robot_bin.exists():
        pytest.skip(f"the robot-side build is not at {robot_bin} (scripts/test builds it)")
    proc = run([robot_bin, "infer", RUNTIME_CONFIG, "--artifact", tmp_path], check=False)
    assert proc.returncode != 0 and "--remote" in proc.stderr, proc.stderr
    run([robot_bin, "infer", RUNTIME_CONFIG, "--remote", server.endpoint, "--duration", "1", "--out", tmp_path])
    p = json.loads((tmp_path / "profile.json").read_text())
    assert p["stop_reason"] == "duration" and p["schedule"]["chunks"] >= 3
    assert p["remote"]["requests"] >= p["schedule"]["chunks"]


# ---- CURVE ------------------------------------------------------------------------------------

Z85 = set("0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ.-:+=^!/*?&<>()[]{}@%$#")


def read_key(path):
    """The one Z85 key of a key file (40 Z85 characters on a line; comment lines have spaces)."""
    keys = [ln.strip() for ln in path.read_text().splitlines() if len(ln.strip()) == 40 and set(ln.strip()) <= Z85]
    assert len(keys) == 1, (path, path.read_text())
    return keys[0]


@pytest.fixture(scope="module")
def keys(fluxvla_bin, tmp_path_factory):
    d = tmp_path_factory.mktemp("keys")
    for name in ("server", "robot1", "intruder"):
        run([fluxvla_bin, "serve", "keygen", "--out", d, "--name", name])
    allowed = d / "allowed"
    allowed.mkdir()
    (allowed / "robot1.key").write_text((d / "robot1.key").read_text())
    k = {name: {"public": read_key(d / f"{name}.key"), "secret": read_key(d / f"{name}.key_secret")}
         for name in ("server", "robot1", "intruder")}
    for name, pair in k.items():
        assert zmq.curve_public(pair["secret"].encode()).decode() == pair["public"], name
    assert oct((d / "server.key_secret").stat().st_mode & 0o777) == oct(0o600)
    return {"dir": d, "allowed": allowed, **k}


def curve_for(keys, client):
    return {"server": keys["server"]["public"], "public": keys[client]["public"], "secret": keys[client]["secret"]}


def test_curve_lets_in_allowed_clients_only(serve, keys):
    s = serve("--secret-key", keys["dir"] / "server.key_secret", "--allow", keys["dir"] / "robot1.key",
              curve=curve_for(keys, "robot1"))
    good = Client(s.endpoint, curve_for(keys, "robot1"))
    try:
        assert good.call({"endpoint": "ping"}) == {"status": "ok"}
        reply = good.call(VALID_V1)
        assert load_npy(reply["action_data"]).shape[0] == 1
        # Authenticated but no --allow-kill: forbidden.
        assert good.call({"endpoint": "kill"})["code"] == "forbidden"
        assert good.call(v2("kill", 3))["code"] == "forbidden"
    finally:
        good.close()
    for curve in (curve_for(keys, "intruder"), None):
        c = Client(s.endpoint, curve, timeout_ms=1500)
        try:
            assert c.call({"endpoint": "ping"}) is None, "a client not on the allow-list got a reply"
        finally:
            c.close()
    assert s.proc.poll() is None
    assert ping_ok(s.endpoint, curve_for(keys, "robot1"))


def test_curve_allow_list_folder(serve, keys):
    s = serve("--secret-key", keys["dir"] / "server.key_secret", "--allow", keys["allowed"],
              curve=curve_for(keys, "robot1"))
    c = Client(s.endpoint, curve_for(keys, "intruder"), timeout_ms=1500)
    try:
        assert c.call({"endpoint": "ping"}) is None
    finally:
        c.close()


def test_kill_needs_allow_kill_and_an_authenticated_client(serve, keys):
    s = serve("--secret-key", keys["dir"] / "server.key_secret", "--allow", keys["dir"] / "robot1.key",
              "--allow-kill", curve=curve_for(keys, "robot1"))
    c = Client(s.endpoint, curve_for(keys, "robot1"))
    try:
        assert c.call({"endpoint": "kill"}) == {"status": "ok"}
    finally:
        c.close()
    assert s.proc.wait(timeout=20) == 0
    # Without CURVE, --allow-kill does not let anyone stop the server.
    plain = serve("--allow-kill")
    reply = Client(plain.endpoint).call({"endpoint": "kill"})
    assert reply["code"] == "forbidden", reply
    time.sleep(0.2)
    assert plain.proc.poll() is None and ping_ok(plain.endpoint)


def test_a_non_loopback_bind_without_keys_is_refused(fluxvla_bin, artifact):
    port = free_port()
    proc = subprocess.Popen([str(fluxvla_bin), "serve", str(artifact), "--bind", f"tcp://0.0.0.0:{port}"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise AssertionError("fluxvla serve --bind tcp://0.0.0.0 without keys kept running")
    assert proc.returncode != 0
    assert "--allow-insecure-bind" in out, out


def test_infer_through_a_curve_server(serve, keys, run_fluxvla, tmp_path):
    # `fluxvla infer --remote ... --server-key FILE --client-key FILE` (the option names of
    # `fluxvla infer --help`; docs/serving.md shows the same).
    s = serve("--secret-key", keys["dir"] / "server.key_secret", "--allow", keys["dir"] / "robot1.key",
              curve=curve_for(keys, "robot1"))
    run_fluxvla("infer", RUNTIME_CONFIG, "--remote", s.endpoint, "--server-key", keys["dir"] / "server.key",
                "--client-key", keys["dir"] / "robot1.key_secret", "--duration", "1", "--out", tmp_path)
    p = json.loads((tmp_path / "profile.json").read_text())
    assert p["stop_reason"] == "duration" and p["schedule"]["chunks"] >= 3
    # The intruder's key is refused: infer fails after its tries instead of hanging.
    proc = run_fluxvla("infer", RUNTIME_CONFIG, "--remote", s.endpoint, "--server-key", keys["dir"] / "server.key",
                       "--client-key", keys["dir"] / "intruder.key_secret", "--duration", "1", "--timeout-ms", "500",
                       "--out", tmp_path / "refused", check=False)
    assert proc.returncode != 0
    assert s.endpoint in proc.stderr, proc.stderr[-2000:]
