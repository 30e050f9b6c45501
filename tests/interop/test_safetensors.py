"""safetensors: files written by the `safetensors` package load identically in ours and vice versa.

Ours reads through `fluxvla io inspect --json --rows N` (names, dtypes, shapes, offsets, metadata
and every value); ours writes through tests/io/tools/media_tool. The reference reads with
safetensors.deserialize / safe_open (numpy has no bfloat16, so BF16 is compared by its bits).
"""
import json
import struct
import subprocess

import numpy as np
import pytest

from conftest import BUILD_DIR

safetensors = pytest.importorskip("safetensors")
from safetensors.numpy import save_file  # noqa: E402

DTYPES = {  # safetensors name -> numpy dtype
    "F64": np.float64, "F32": np.float32, "F16": np.float16, "I64": np.int64, "I32": np.int32,
    "I16": np.int16, "I8": np.int8, "U8": np.uint8, "BOOL": np.bool_,
}


@pytest.fixture(scope="module")
def media_tool():
    path = BUILD_DIR / "tests" / "io" / "media_tool"
    if not path.exists():
        pytest.skip(f"media_tool not built at {path}")
    return path


def bf16_bits_to_f32(bits):
    return (np.asarray(bits, dtype=np.uint32) << 16).view(np.float32)


def f32_to_bf16_bits(values):
    # round to nearest even, like ours and torch
    x = np.asarray(values, dtype=np.float32).view(np.uint32).astype(np.uint64)
    return ((x + 0x7FFF + ((x >> 16) & 1)) >> 16).astype(np.uint16)


def inspect_json(run_fluxvla, path):
    return json.loads(run_fluxvla("io", "inspect", path, "--json", "--rows", "1000000").stdout)


def reference_header(path):
    raw = path.read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    return json.loads(raw[8:8 + n]), 8 + n


def as_comparable(values, dtype):
    if dtype == "BOOL":
        return [bool(v) for v in values]
    if dtype.startswith("F") or dtype == "BF16":
        return [float("nan") if v == "nan" else float(v) for v in values]
    return [int(v) for v in values]


def test_reference_file_reads_identically(tmp_path, run_fluxvla):
    rng = np.random.default_rng(0)
    tensors = {
        "model.embed.weight": rng.standard_normal((7, 5)).astype(np.float32),
        "f64": rng.standard_normal(9),
        "f16": rng.standard_normal((3, 3)).astype(np.float16),
        "i64": rng.integers(-2**62, 2**62, size=4, dtype=np.int64),
        "i32": rng.integers(-2**31, 2**31 - 1, size=(2, 2), dtype=np.int32),
        "i16": rng.integers(-2**15, 2**15 - 1, size=3, dtype=np.int16),
        "i8": rng.integers(-128, 127, size=5, dtype=np.int8),
        "u8": rng.integers(0, 255, size=(2, 3, 2), dtype=np.uint8),
        "mask": rng.random(6) > 0.5,
        "scalar": np.array(3.25, dtype=np.float32),
        "empty": np.zeros((0, 4), dtype=np.float32),
    }
    path = tmp_path / "ref.safetensors"
    save_file(tensors, str(path), metadata={"format": "pt", "note": "written by safetensors"})
    # BF16 through the low-level serializer (numpy has no bfloat16).
    bf16_bits = f32_to_bf16_bits(np.linspace(-3, 3, 10, dtype=np.float32))
    bf16_path = tmp_path / "bf16.safetensors"
    spec = safetensors.TensorSpec(dtype="bfloat16", shape=[2, 5], data_ptr=bf16_bits.ctypes.data,
                                  data_len=bf16_bits.nbytes)
    safetensors.serialize_file({"w": spec}, str(bf16_path))

    got = inspect_json(run_fluxvla, path)
    header, data_offset = reference_header(path)
    assert got["metadata"] == header["__metadata__"]
    assert got["data_offset"] == data_offset
    assert {t["name"] for t in got["tensors"]} == set(tensors)
    for t in got["tensors"]:
        ref = header[t["name"]]
        assert t["dtype"] == ref["dtype"] and t["shape"] == ref["shape"] and t["data_offsets"] == ref["data_offsets"]
        expected = tensors[t["name"]]
        assert t["values_shape"] == list(expected.shape) or (expected.ndim == 0 and t["values_shape"] == [])
        values = as_comparable(t["values"], t["dtype"])
        np.testing.assert_array_equal(np.array(values, dtype=expected.dtype).reshape(expected.shape), expected)

    got_bf16 = inspect_json(run_fluxvla, bf16_path)["tensors"][0]
    assert got_bf16["dtype"] == "BF16" and got_bf16["shape"] == [2, 5]
    np.testing.assert_array_equal(np.array(got_bf16["values"], dtype=np.float32), bf16_bits_to_f32(bf16_bits))


def test_our_file_loads_identically_in_the_reference(tmp_path, media_tool):
    path = tmp_path / "ours.safetensors"
    subprocess.run([str(media_tool), "write-safetensors", str(path)], check=True)
    with safetensors.safe_open(str(path), framework="numpy") as f:
        assert f.metadata() == {"format": "np", "writer": "fluxvla"}
    loaded = dict(safetensors.deserialize(path.read_bytes()))
    i = np.arange(24)
    v = i * 0.5 - 3.0
    expected = {
        "f64": (v / 3.0).reshape(2, 3, 4),
        "f32": (v / 3.0).astype(np.float32).reshape(4, 6),
        "f16": v.astype(np.float16),
        "i64": i.astype(np.int64) * 1000000007 - 5,
        "i32": (i * 100003 - 7).astype(np.int32).reshape(3, 8),
        "i16": (i * 1000 - 12000).astype(np.int16).reshape(24, 1),
        "i8": (i * 10 - 120).astype(np.int8).reshape(2, 12),
        "u8": (i * 10).astype(np.uint8),
        "bool": i % 3 == 0,
        "scalar": np.array(2.5, dtype=np.float32),
        "empty": np.zeros((0, 3), dtype=np.float32),
    }
    assert set(loaded) == set(expected) | {"bf16"}
    for name, want in expected.items():
        spec = loaded[name]
        got = np.frombuffer(bytes(spec["data"]), dtype=DTYPES[spec["dtype"]]).reshape(spec["shape"])
        np.testing.assert_array_equal(got, want, err_msg=name)
        assert got.dtype == want.dtype, name
    spec = loaded["bf16"]
    assert spec["dtype"] == "BF16" and spec["shape"] == [6, 4]
    bits = np.frombuffer(bytes(spec["data"]), dtype=np.uint16)
    np.testing.assert_array_equal(bits, f32_to_bf16_bits(v.astype(np.float32)))


def test_our_file_is_aligned_like_the_reference(tmp_path, media_tool):
    path = tmp_path / "ours.safetensors"
    subprocess.run([str(media_tool), "write-safetensors", str(path)], check=True)
    header, data_offset = reference_header(path)
    assert data_offset % 8 == 0
    for name, entry in header.items():
        if name == "__metadata__":
            continue
        size = {"F64": 8, "I64": 8, "F32": 4, "I32": 4, "F16": 2, "BF16": 2, "I16": 2}.get(entry["dtype"], 1)
        assert (data_offset + entry["data_offsets"][0]) % size == 0, name


@pytest.mark.parametrize("header,needle", [
    (b'{"a":{"dtype":"F32","shape":[2],"data_offsets":[0,4]}}', "needs 8 bytes"),
    (b'{"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},"b":{"dtype":"F32","shape":[1],"data_offsets":[2,6]}}',
     "overlap"),
    (b'{"a":', "not valid JSON"),
])
def test_reference_rejects_what_we_reject(tmp_path, run_fluxvla, header, needle):
    path = tmp_path / "bad.safetensors"
    path.write_bytes(struct.pack("<Q", len(header)) + header + b"\0" * 8)
    with pytest.raises(Exception):
        safetensors.deserialize(path.read_bytes())
    proc = run_fluxvla("io", "inspect", path, check=False)
    assert proc.returncode == 1 and needle in proc.stderr and "bad.safetensors" in proc.stderr
