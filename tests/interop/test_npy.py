"""npy: files numpy writes read identically in ours (`fluxvla io inspect --json --rows N`), and
files ours writes (tests/io/tools/media_tool write-npy) are byte-identical to np.save's."""
import io
import json
import subprocess

import numpy as np
import pytest

from conftest import BUILD_DIR


@pytest.fixture(scope="module")
def media_tool():
    path = BUILD_DIR / "tests" / "io" / "media_tool"
    if not path.exists():
        pytest.skip(f"media_tool not built at {path}")
    return path


def inspect_json(run_fluxvla, path):
    return json.loads(run_fluxvla("io", "inspect", path, "--json", "--rows", "1000000").stdout)


def to_numpy(got, dtype):
    values = [float(v) if isinstance(v, str) else v for v in got["values"]]
    return np.array(values, dtype=dtype).reshape(got["values_shape"])


ARRAYS = {
    "bool": np.array([[True, False, True]]),
    "uint8": np.arange(250, 256, dtype=np.uint8),
    "int8": np.array([-128, 0, 127], dtype=np.int8),
    "int16": np.arange(-6, 6, dtype=np.int16).reshape(3, 4),
    "int32": np.array([-2**31, 2**31 - 1], dtype=np.int32),
    "int64": np.array([-2**63, 2**63 - 1, 0], dtype=np.int64),
    "float16": np.array([0.5, -2.0, 65504.0, np.inf], dtype=np.float16),
    "float32": np.linspace(-1, 1, 24, dtype=np.float32).reshape(2, 3, 4),
    "float64": np.array([np.pi, -1e-300, np.nan]),
    "big_endian_int32": np.array([1, -2, 3], dtype=">i4"),
    "big_endian_float64": np.array([1.5, -2.25], dtype=">f8"),
    "scalar": np.array(7.5, dtype=np.float32),
    "empty": np.zeros((0, 5), dtype=np.float32),
}


@pytest.mark.parametrize("name", sorted(ARRAYS))
@pytest.mark.parametrize("version", [(1, 0), (2, 0), (3, 0)])
def test_numpy_files_read_identically(tmp_path, run_fluxvla, name, version):
    array = ARRAYS[name]
    path = tmp_path / f"{name}.npy"
    with open(path, "wb") as f:
        np.lib.format.write_array(f, array, version=version)
    got = inspect_json(run_fluxvla, path)
    assert got["version"] == f"{version[0]}.{version[1]}"
    assert got["shape"] == list(array.shape)
    assert got["descr"] == array.dtype.str
    assert got["fortran_order"] is False
    native = array.astype(array.dtype.newbyteorder("="))
    if array.ndim == 0:
        np.testing.assert_array_equal(to_numpy(got, native.dtype).reshape(()), native)
    else:
        np.testing.assert_array_equal(to_numpy(got, native.dtype), native)


def test_our_files_are_byte_identical_to_np_save(tmp_path, media_tool):
    subprocess.run([str(media_tool), "write-npy", str(tmp_path)], check=True)
    files = sorted(tmp_path.glob("*.npy"))
    assert len(files) == 11  # every tensor of media_tool's set except bf16
    for path in files:
        ours = path.read_bytes()
        array = np.load(path)
        buffer = io.BytesIO()
        np.save(buffer, array)
        assert ours == buffer.getvalue(), path.name


@pytest.mark.parametrize("make,needle", [
    (lambda: np.asfortranarray(np.arange(6, dtype=np.float32).reshape(2, 3)), "fortran_order"),
    (lambda: np.array([{"a": 1}, None], dtype=object), "pickled"),
    (lambda: np.zeros(2, dtype=[("x", "<f4"), ("y", "<i4")]), "structured"),
    (lambda: np.zeros(2, dtype=np.complex64), "unsupported npy descr '<c8'"),
    (lambda: np.array(["ab", "c"]), "unsupported npy descr '<U2'"),
])
def test_unsupported_numpy_files_are_clear_errors(tmp_path, run_fluxvla, make, needle):
    path = tmp_path / "bad.npy"
    np.save(path, make(), allow_pickle=True)
    proc = run_fluxvla("io", "inspect", path, "--rows", "1", check=False)
    assert proc.returncode == 1, proc.stdout
    assert needle in proc.stderr and "bad.npy" in proc.stderr, proc.stderr
