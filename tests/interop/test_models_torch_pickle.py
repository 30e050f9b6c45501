"""Python torch.save checkpoints read by our restricted unpickler (src/fluxvla/models/torch_pickle.h).

Runs in the torch venv (scripts/test: build/venv-torch, Debian's python3-torch 1.13); skips elsewhere.
Each case writes a checkpoint with the real torch.save (or transformers' save_pretrained), runs
`model_parity_tool state_dict WEIGHTS OUT.safetensors` (read_state_dict + write_state_dict_safetensors)
and compares every tensor bit-exactly, in order, with what torch.load returns. Refusals (a forbidden
global in a hand-built pickle, the legacy format, truncation, a missing storage) must be clear errors
naming the file.
"""
import collections
import io
import json
import subprocess
import zipfile

import pytest

torch = pytest.importorskip("torch")
from safetensors.torch import load_file  # noqa: E402

from conftest import BUILD_DIR  # noqa: E402

TOOL = BUILD_DIR / "tests" / "models" / "model_parity_tool"


@pytest.fixture(scope="module")
def tool():
    if not TOOL.exists():
        pytest.skip(f"model_parity_tool not built at {TOOL}")
    return TOOL


def read(tool, weights, out):
    proc = subprocess.run([str(tool), "state_dict", str(weights), str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, f"model_parity_tool state_dict {weights} failed:\n{proc.stderr}"
    tensors = load_file(str(out))  # safetensors keeps no order: take it from the tool's report
    names = json.loads(proc.stdout.strip().splitlines()[-1])["tensors"]
    assert sorted(names) == sorted(tensors)
    return collections.OrderedDict((name, tensors[name]) for name in names)


def refused(tool, weights, tmp_path):
    proc = subprocess.run([str(tool), "state_dict", str(weights), str(tmp_path / "never.safetensors")],
                          capture_output=True, text=True)
    assert proc.returncode == 1, proc.stdout
    assert not (tmp_path / "never.safetensors").exists()
    return proc.stderr


def bits(t):
    """The tensor's values as integers of the same width (bit-exact comparison, NaN-safe)."""
    t = t.contiguous()
    if t.dtype.is_floating_point:
        return t.view({2: torch.int16, 4: torch.int32, 8: torch.int64}[t.element_size()])
    return t


def assert_same(got, want):
    """got: name -> tensor in our order; want: flattened torch.load tensors in pickle order."""
    assert list(got) == list(want)
    for name, w in want.items():
        g = got[name]
        assert g.dtype == w.dtype, name
        assert g.shape == w.shape, name
        assert torch.equal(bits(g), bits(w)), name


def flatten(obj, prefix=""):
    """Nested dicts / lists of tensors flattened like read_state_dict (non-tensor leaves skipped)."""
    out = collections.OrderedDict()
    if isinstance(obj, torch.Tensor):
        out[prefix] = obj
    elif isinstance(obj, dict):
        for k, v in obj.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            out.update(flatten(v, f"{prefix}.{i}" if prefix else str(i)))
    return out


class Small(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.fc = torch.nn.Linear(5, 3)
        self.head = torch.nn.Linear(5, 3, bias=False)
        self.head.weight = self.fc.weight  # tied: two names, one storage
        self.f16 = torch.nn.Parameter(torch.randn(4, 2).half())
        self.bf16 = torch.nn.Parameter(torch.randn(3).bfloat16())
        self.register_buffer("steps", torch.tensor([3, -(2 ** 40)], dtype=torch.int64))
        self.register_buffer("mask", torch.tensor([True, False, True]))
        base = torch.randn(4, 6, dtype=torch.float64)
        self.register_buffer("transposed", base.t())  # non-contiguous, saved as such
        self.register_buffer("row", base[2])  # a view at an offset into the same storage
        self.register_buffer("cols", base[:, 1:5:2])  # strided both ways
        self.register_buffer("special", torch.tensor([float("nan"), float("inf"), -0.0, 1e-45]))
        self.register_buffer("empty", torch.zeros(0, 3))
        self.register_buffer("scalar", torch.tensor(7, dtype=torch.int32))
        self.register_buffer("u8", torch.arange(250, 256, dtype=torch.uint8))
        self.register_buffer("chars", torch.tensor([-128, 127], dtype=torch.int8))
        self.register_buffer("shorts", torch.tensor([-32768, 5], dtype=torch.int16))


@pytest.mark.parametrize("protocol", [2, 4])
def test_module_state_dict(tool, tmp_path, protocol):
    torch.manual_seed(0)
    model = Small()
    state = model.state_dict()
    assert type(state) is collections.OrderedDict
    assert not state["transposed"].is_contiguous()
    assert state["row"].storage_offset() == 12
    assert state["head.weight"].data_ptr() == state["fc.weight"].data_ptr()
    path = tmp_path / "model.pt"
    torch.save(state, path, pickle_protocol=protocol)
    assert_same(read(tool, path, tmp_path / "out.safetensors"), flatten(torch.load(path)))


def test_nested_checkpoint_with_metadata_and_optimizer(tool, tmp_path):
    torch.manual_seed(1)
    model = Small()
    params = [p for p in model.parameters() if p.dtype == torch.float32]
    opt = torch.optim.Adam(params, lr=0.1)
    loss = sum((p.float() ** 2).sum() for p in params)
    loss.backward()
    opt.step()
    ckpt = {"model": model.state_dict(), "optimizer": opt.state_dict(), "epoch": 3, "name": "run-1",
            "lr": 0.1, "none": None, "big": 2 ** 70, "flags": [True, False], "dtype": torch.float16,
            "shape": torch.Size([2, 3]), "blob": b"\x00\x01"}
    path = tmp_path / "ckpt.pth"
    torch.save(ckpt, path)
    got = read(tool, path, tmp_path / "out.safetensors")
    want = flatten(torch.load(path))
    assert "optimizer.state.0.exp_avg" in want  # int keys become decimal names
    assert_same(got, want)


def test_one_entry_dict_parameters_and_plain_dict(tool, tmp_path):
    one = tmp_path / "one.pt"
    torch.save({"only": torch.arange(5.0)}, one)  # SETITEM (libtorch's pickle_load refuses it)
    assert_same(read(tool, one, tmp_path / "one.safetensors"), flatten(torch.load(one)))
    params = tmp_path / "params.pt"
    torch.save(dict(Small().named_parameters()), params)  # nn.Parameter: _rebuild_parameter
    assert_same(read(tool, params, tmp_path / "params.safetensors"), flatten(torch.load(params)))


def test_pytorch_model_bin_directories(tool, tmp_path):
    transformers = pytest.importorskip("transformers")
    config = transformers.LlamaConfig(vocab_size=64, hidden_size=32, intermediate_size=48, num_hidden_layers=2,
                                      num_attention_heads=4, num_key_value_heads=2)
    torch.manual_seed(2)
    model = transformers.LlamaModel(config)
    single, sharded = tmp_path / "single", tmp_path / "sharded"
    model.save_pretrained(single, safe_serialization=False)
    assert (single / "pytorch_model.bin").exists()
    assert_same(read(tool, single, tmp_path / "single.safetensors"), torch.load(single / "pytorch_model.bin"))
    model.save_pretrained(sharded, safe_serialization=False, max_shard_size="20KB")
    assert (sharded / "pytorch_model.bin.index.json").exists()
    shards = sorted(sharded.glob("pytorch_model-*.bin"))
    assert len(shards) > 1
    want = {}
    for shard in shards:
        want.update(torch.load(shard))
    want = collections.OrderedDict(sorted(want.items()))  # index order: sorted by name
    assert_same(read(tool, sharded, tmp_path / "sharded.safetensors"), want)


def zip_with_pickle(path, pickle_bytes, records=None):
    """A torch.save-layout zip around hand-built pickle bytes (never unpickled in Python)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as z:
        z.writestr("archive/data.pkl", pickle_bytes)
        z.writestr("archive/version", "3\n")
        for name, data in (records or {}).items():
            z.writestr(f"archive/{name}", data)
    return path


def test_refusals_are_clear_errors(tool, tmp_path):
    # What pickling an object whose __reduce__ returns (os.system, ("echo pwned",)) produces,
    # written byte by byte: PROTO 2, GLOBAL 'posix system', BINUNICODE, TUPLE1, REDUCE, STOP.
    arg = b"echo pwned"
    evil = b"\x80\x02cposix\nsystem\nq\x00X" + len(arg).to_bytes(4, "little") + arg + b"\x85q\x01Rq\x02."
    err = refused(tool, zip_with_pickle(tmp_path / "evil.pt", evil), tmp_path)
    assert "evil.pt" in err and "global 'posix.system' is not allowed" in err and "at byte 2" in err, err

    legacy = tmp_path / "legacy.pt"
    torch.save({"w": torch.ones(2)}, legacy, _use_new_zipfile_serialization=False)
    err = refused(tool, legacy, tmp_path)
    assert "legacy.pt" in err and "legacy torch.save format" in err, err

    good = tmp_path / "good.pt"
    torch.save({"w": torch.ones(2), "v": torch.zeros(3)}, good)
    data = good.read_bytes()
    cut = tmp_path / "cut.pt"
    cut.write_bytes(data[: len(data) // 2])
    err = refused(tool, cut, tmp_path)
    assert "cut.pt" in err and "cannot be read" in err, err

    # The same checkpoint without its second storage record.
    missing = tmp_path / "missing.pt"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(missing, "w", zipfile.ZIP_STORED) as dst:
        for info in src.infolist():
            if not info.filename.endswith("/data/1"):
                dst.writestr(info.filename.replace("good/", "archive/"), src.read(info))
    err = refused(tool, missing, tmp_path)
    assert "missing.pt" in err and "'data/1'" in err and "tensor 'v'" in err and "missing" in err, err

    bare = tmp_path / "bare.pt"
    torch.save(torch.ones(2), bare)
    err = refused(tool, bare, tmp_path)
    assert "bare.pt" in err and "a single tensor" in err, err

    # A pickled class instance inside an otherwise valid checkpoint.
    buf = io.BytesIO()
    torch.save({"w": torch.ones(1), "args": collections.Counter(a=1)}, buf)
    obj = tmp_path / "counter.pt"
    obj.write_bytes(buf.getvalue())
    err = refused(tool, obj, tmp_path)
    assert "counter.pt" in err and "collections.Counter" in err and "not allowed" in err, err
