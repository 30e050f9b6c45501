"""Our Parquet reader against pyarrow: files pyarrow writes with every encoding, codec, page
version, nullable and nested layout must read back with exactly the values pyarrow reads.

Values are compared through `fluxvla io inspect FILE --json --rows N`, one entry per leaf column
(struct fields and list elements are separate Parquet columns: `vec.list.element`, `img.bytes`).

Random tables take their seed from conftest's `seed` fixture (crc32 of the test id, parameters
included, or FLUXVLA_TEST_SEED to replay); a failure prints the seed.
"""
import json
import math

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")


def inspect(run_fluxvla, path, rows=10**9):
    return json.loads(run_fluxvla("io", "inspect", path, "--json", "--rows", rows).stdout)


def norm_scalar(v):
    if v is None:
        return None
    if isinstance(v, (bytes, bytearray)):
        return {"hex": bytes(v).hex()}
    if isinstance(v, bool):
        return v
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    if isinstance(v, (int, np.integer)):
        return int(v)
    return v


def leaves_of(name, arrow_type, value):
    """{parquet leaf name: nested python value} for one row of one top-level field."""
    t = arrow_type
    if pa.types.is_list(t) or pa.types.is_large_list(t) or pa.types.is_fixed_size_list(t):
        child_names = None
        items = [] if value is None else list(value)
        per_child = [leaves_of(name + ".list.element", t.value_type, v) for v in items]
        child_names = list(leaves_of(name + ".list.element", t.value_type, None).keys())
        return {c: (None if value is None else [p[c] for p in per_child]) for c in child_names}
    if pa.types.is_map(t):
        pairs = [] if value is None else list(value)
        out = {}
        keys = leaves_of(name + ".key_value.key", t.key_type, None).keys()
        vals = leaves_of(name + ".key_value.value", t.item_type, None).keys()
        for k in keys:
            out[k] = None if value is None else [leaves_of(name + ".key_value.key", t.key_type, p[0])[k] for p in pairs]
        for k in vals:
            out[k] = None if value is None else [leaves_of(name + ".key_value.value", t.item_type, p[1])[k] for p in pairs]
        return out
    if pa.types.is_struct(t):
        out = {}
        for f in t:
            sub = None if value is None else value.get(f.name)
            out.update(leaves_of(name + "." + f.name, f.type, sub))
        return out
    return {name: norm_scalar(value)}


def expected_values(table):
    out = {}
    for field in table.schema:
        rows = table.column(field.name).to_pylist()
        per_row = [leaves_of(field.name, field.type, v) for v in rows]
        for leaf in leaves_of(field.name, field.type, None):
            out[leaf] = [r[leaf] for r in per_row]
    return out


def check_roundtrip(run_fluxvla, path, table):
    ours = inspect(run_fluxvla, path)
    assert ours["num_rows"] == table.num_rows
    expected = expected_values(table)
    assert sorted(ours["values"]) == sorted(expected)
    for leaf, values in expected.items():
        assert ours["values"][leaf] == values, f"column {leaf} differs in {path.name}"
    return ours


def rng_table(seed, n=2500, nulls=True):
    rng = np.random.default_rng(seed)
    def maybe_null(values, p=0.1):
        return [None if nulls and rng.random() < p else v for v in values]
    return pa.table({
        "index": pa.array(np.arange(n, dtype=np.int64)),
        "episode_index": pa.array(np.repeat(np.arange(n // 100 + 1), 100)[:n].astype(np.int64)),
        "timestamp": pa.array((np.arange(n) % 100 / 30.0).astype(np.float32)),
        "f64": pa.array(maybe_null(rng.normal(size=n).tolist()), type=pa.float64()),
        "i32": pa.array(maybe_null(rng.integers(-2**31, 2**31 - 1, size=n).tolist()), type=pa.int32()),
        "i8": pa.array(rng.integers(-128, 127, size=n).astype(np.int8)),
        "i16": pa.array(rng.integers(-2**15, 2**15 - 1, size=n).astype(np.int16)),
        "u8": pa.array(rng.integers(0, 255, size=n).astype(np.uint8)),
        "u32": pa.array(rng.integers(0, 2**32 - 1, size=n, dtype=np.uint64).astype(np.uint32)),
        "flag": pa.array(maybe_null((rng.random(n) < 0.3).tolist()), type=pa.bool_()),
        "state": pa.array([rng.normal(size=14).astype(np.float32) for _ in range(n)], type=pa.list_(pa.float32(), 14)),
        "action64": pa.array([rng.normal(size=7) for _ in range(n)], type=pa.list_(pa.float64(), 7)),
        "ids": pa.array([rng.integers(0, 10**12, size=3) for _ in range(n)], type=pa.list_(pa.int64(), 3)),
        "ragged": pa.array(maybe_null([rng.normal(size=rng.integers(0, 5)).astype(np.float32).tolist() for _ in range(n)]),
                           type=pa.list_(pa.float32())),
        "task": pa.array(maybe_null([f"pick cube {i % 7}" for i in range(n)])),
        "blob": pa.array(maybe_null([bytes(rng.integers(0, 255, size=rng.integers(0, 20)).astype(np.uint8)) for _ in range(n)]),
                         type=pa.binary()),
    })


CODECS = ["NONE", "SNAPPY", "ZSTD", "GZIP"]


@pytest.mark.parametrize("codec", CODECS)
@pytest.mark.parametrize("page_version", ["1.0", "2.0"])
@pytest.mark.parametrize("dictionary", [True, False])
def test_codecs_page_versions_dictionary(tmp_path, run_fluxvla, seed, codec, page_version, dictionary):
    table = rng_table(seed=seed)
    path = tmp_path / "t.parquet"
    pq.write_table(table, path, compression=codec, data_page_version=page_version, use_dictionary=dictionary,
                   row_group_size=700, data_page_size=2048)
    ours = check_roundtrip(run_fluxvla, path, table)
    assert len(ours["row_groups"]) == 4
    pages = ours["row_groups"][0]["columns"][0]["pages"]
    assert ("DATA_PAGE_V2" if page_version == "2.0" else "DATA_PAGE") in pages


@pytest.mark.parametrize("encoding,columns", [
    ("DELTA_BINARY_PACKED", ["index", "episode_index", "i32", "i8", "i16", "u8", "u32"]),
    ("DELTA_LENGTH_BYTE_ARRAY", ["task", "blob"]),
    ("DELTA_BYTE_ARRAY", ["task", "blob"]),
    ("BYTE_STREAM_SPLIT", ["timestamp", "f64", "state", "action64"]),
])
@pytest.mark.parametrize("page_version", ["1.0", "2.0"])
def test_non_default_encodings(tmp_path, run_fluxvla, seed, encoding, columns, page_version):
    table = rng_table(seed=seed).select(columns)
    path = tmp_path / "t.parquet"
    pq.write_table(table, path, use_dictionary=False, column_encoding={c: encoding for c in columns},
                   data_page_version=page_version, row_group_size=1000, data_page_size=4096)
    ours = check_roundtrip(run_fluxvla, path, table)
    used = {e for g in ours["row_groups"] for c in g["columns"] for e in c["page_encodings"]}
    assert encoding in used


def test_nested_layouts(tmp_path, run_fluxvla, seed):
    rng = np.random.default_rng(seed)
    n = 400
    nested = [None if i % 17 == 0 else [None if j % 5 == 4 else rng.normal(size=rng.integers(0, 4)).tolist()
                                        for j in range(rng.integers(0, 4))] for i in range(n)]
    table = pa.table({
        "list_of_lists": pa.array(nested, type=pa.list_(pa.list_(pa.float64()))),
        "grid": pa.array([rng.normal(size=(2, 3)).astype(np.float32).tolist() for _ in range(n)],
                         type=pa.list_(pa.list_(pa.float32(), 3), 2)),
        "image": pa.array([None if i % 11 == 0 else {"bytes": bytes([i % 256, 1, 2]), "path": f"frame_{i:06d}.png"}
                           for i in range(n)], type=pa.struct([("bytes", pa.binary()), ("path", pa.string())])),
        "list_of_struct": pa.array([[{"a": j, "b": str(j)} for j in range(i % 3)] for i in range(n)],
                                   type=pa.list_(pa.struct([("a", pa.int64()), ("b", pa.string())]))),
        "mapping": pa.array([[(f"k{j}", float(j)) for j in range(i % 4)] if i % 9 else None for i in range(n)],
                            type=pa.map_(pa.string(), pa.float64())),
        "nullable_elements": pa.array([[1, None, 3] if i % 2 else [] for i in range(n)], type=pa.list_(pa.int32())),
    })
    for version in ["1.0", "2.0"]:
        path = tmp_path / f"nested_{version}.parquet"
        pq.write_table(table, path, data_page_version=version, row_group_size=150)
        check_roundtrip(run_fluxvla, path, table)


def test_float16_and_special_floats(tmp_path, run_fluxvla):
    values = np.array([0.0, -0.0, 1.5, -2.25, 65504.0, np.inf, -np.inf, np.nan, 6e-8], dtype=np.float16)
    table = pa.table({
        "half": pa.array(values, type=pa.float16()),
        "f32": pa.array([0.0, -0.0, np.inf, -np.inf, np.nan, 1e-45, 3.4e38, -1.0, 2.0], type=pa.float32()),
    })
    path = tmp_path / "f16.parquet"
    pq.write_table(table, path)
    check_roundtrip(run_fluxvla, path, table)


def test_many_row_groups_and_empty_ones(tmp_path, run_fluxvla, seed):
    table = rng_table(seed=seed, n=1000)
    path = tmp_path / "many.parquet"
    pq.write_table(table, path, row_group_size=37)
    ours = check_roundtrip(run_fluxvla, path, table)
    assert len(ours["row_groups"]) == math.ceil(1000 / 37)
    empty = tmp_path / "empty.parquet"
    pq.write_table(table.slice(0, 0), empty)
    assert inspect(run_fluxvla, empty)["num_rows"] == 0


def test_statistics_and_key_value_metadata(tmp_path, run_fluxvla, seed):
    table = rng_table(seed=seed, n=500, nulls=False).replace_schema_metadata({"huggingface": json.dumps({"info": {}})})
    path = tmp_path / "stats.parquet"
    pq.write_table(table, path, row_group_size=250)
    ours = inspect(run_fluxvla, path, rows=0)
    assert json.loads(ours["key_value_metadata"]["huggingface"]) == {"info": {}}
    meta = pq.ParquetFile(path).metadata
    names = [c["name"] for c in ours["columns"]]
    for g, group in enumerate(ours["row_groups"]):
        for c, chunk in enumerate(group["columns"]):
            theirs = meta.row_group(g).column(names.index(chunk["column"])).statistics
            if chunk["column"] in ("index", "episode_index", "i32"):
                assert int(chunk["statistics"]["min"]) == theirs.min
                assert int(chunk["statistics"]["max"]) == theirs.max
            if chunk["column"] == "task":
                assert chunk["statistics"]["min"] == theirs.min and chunk["statistics"]["max"] == theirs.max
