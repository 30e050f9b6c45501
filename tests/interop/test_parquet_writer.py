"""Files our ParquetWriter produces, read by pyarrow: identical values, the intended schema
(LeRobot's layout: nullable fields, 3-level lists with `element`), the `huggingface` metadata,
statistics pyarrow agrees with, and dictionary encoding where it pays."""
import json
import math
import subprocess

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

from conftest import BUILD_DIR


@pytest.fixture(scope="module")
def write_tool():
    path = BUILD_DIR / "tests" / "io" / "parquet_write_tool"
    if not path.exists():
        pytest.skip(f"parquet_write_tool not built at {path}")
    return path


def write(tool, tmp_path, columns, row_groups, **options):
    out = tmp_path / "ours.parquet"
    spec = {"path": str(out), "columns": columns, "row_groups": row_groups, **options}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    proc = subprocess.run([str(tool), str(tmp_path / "spec.json")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return out


def random_groups(seed, groups=3, rows=400):
    rng = np.random.default_rng(seed)
    out = []
    start = 0
    for g in range(groups):
        n = rows + g * 17
        out.append({
            "observation.state": [rng.normal(size=14).astype(np.float32).tolist() for _ in range(n)],
            "action": [rng.normal(size=14).astype(np.float32).tolist() for _ in range(n)],
            "timestamp": [float(np.float32(i / 30)) for i in range(n)],
            "index": list(range(start, start + n)),
            "episode_index": [g] * n,
            "frame_index": list(range(n)),
            "task_index": [int(x) for x in rng.integers(0, 3, size=n)],
            "next.done": [i == n - 1 for i in range(n)],
            "small": [int(x) for x in rng.integers(-128, 127, size=n)],
            "task": [None if i % 13 == 0 else f"task {i % 4}" for i in range(n)],
            "maybe": [None if i % 7 == 0 else float(i) * 0.5 for i in range(n)],
            "ragged": [None if i % 9 == 0 else rng.normal(size=rng.integers(0, 4)).tolist() for i in range(n)],
            "image": [None if i % 50 == 0 else {"bytes": bytes([i % 256, 7]).hex(), "path": f"f{i}.png"} for i in range(n)],
            "tasks": [None if i % 31 == 0 else [f"t{j}" for j in range(i % 3)] for i in range(n)],
        })
        start += n
    return out


COLUMNS = [
    {"name": "observation.state", "kind": "list", "dtype": "float32", "list_length": 14},
    {"name": "action", "kind": "list", "dtype": "float32", "list_length": 14},
    {"name": "timestamp", "kind": "scalar", "dtype": "float32"},
    {"name": "index", "kind": "scalar", "dtype": "int64"},
    {"name": "episode_index", "kind": "scalar", "dtype": "int64"},
    {"name": "frame_index", "kind": "scalar", "dtype": "int64"},
    {"name": "task_index", "kind": "scalar", "dtype": "int64"},
    {"name": "next.done", "kind": "scalar", "dtype": "bool"},
    {"name": "small", "kind": "scalar", "dtype": "int8"},
    {"name": "task", "kind": "string"},
    {"name": "maybe", "kind": "scalar", "dtype": "float64"},
    {"name": "ragged", "kind": "list", "dtype": "float64"},
    {"name": "image", "kind": "image"},
    {"name": "tasks", "kind": "string_list"},
]


def expected_rows(groups, name):
    values = [v for g in groups for v in g[name]]
    if name == "image":
        return [None if v is None else {"bytes": bytes.fromhex(v["bytes"]), "path": v["path"]} for v in values]
    return values


@pytest.mark.parametrize("codec", ["SNAPPY", "NONE", "ZSTD", "GZIP"])
@pytest.mark.parametrize("dictionary", [True, False])
def test_pyarrow_reads_our_files_identically(tmp_path, write_tool, codec, dictionary):
    groups = random_groups(seed=len(codec) + dictionary)
    path = write(write_tool, tmp_path, COLUMNS, groups, codec=codec, dictionary=dictionary, page_size=4096,
                 huggingface=True)
    table = pq.read_table(path)
    assert table.num_rows == sum(len(g["index"]) for g in groups)
    for column in COLUMNS:
        got = table.column(column["name"]).to_pylist()
        assert got == expected_rows(groups, column["name"]), column["name"]
    meta = pq.ParquetFile(path).metadata
    assert meta.num_row_groups == 3
    assert meta.row_group(0).column(0).compression == (codec if codec != "NONE" else "UNCOMPRESSED")


def test_schema_is_lerobot_layout(tmp_path, write_tool):
    path = write(write_tool, tmp_path, COLUMNS, random_groups(1, groups=1, rows=50), huggingface=True)
    schema = pq.read_schema(path)
    assert schema.field("action").type == pa.list_(pa.field("element", pa.float32()))
    assert schema.field("timestamp").type == pa.float32() and schema.field("timestamp").nullable
    assert schema.field("small").type == pa.int8()
    assert schema.field("next.done").type == pa.bool_()
    assert schema.field("task").type == pa.string()
    assert schema.field("image").type == pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    assert schema.field("tasks").type == pa.list_(pa.field("element", pa.string()))
    parquet_schema = pq.ParquetFile(path).schema
    assert parquet_schema.column(0).path == "observation.state.list.element"
    hf = json.loads(pq.ParquetFile(path).metadata.metadata[b"huggingface"])
    features = hf["info"]["features"]
    assert features["action"] == {"feature": {"dtype": "float32", "_type": "Value"}, "length": 14, "_type": "Sequence"}
    assert features["image"] == {"_type": "Image"}
    assert features["task"] == {"dtype": "string", "_type": "Value"}


def test_statistics_match_pyarrows_view(tmp_path, write_tool):
    groups = random_groups(3, groups=2, rows=300)
    path = write(write_tool, tmp_path, COLUMNS, groups)
    meta = pq.ParquetFile(path).metadata
    names = [meta.schema.column(i).path for i in range(meta.num_columns)]
    for g in range(meta.num_row_groups):
        for name in ["index", "timestamp", "small", "task", "maybe", "observation.state.list.element"]:
            stats = meta.row_group(g).column(names.index(name)).statistics
            assert stats is not None and stats.has_min_max, name
            top = name.split(".list.")[0]
            values = groups[g][top]
            flat = [x for v in values if v is not None for x in (v if isinstance(v, list) else [v])]
            assert stats.min == min(flat) and stats.max == max(flat), name
            assert stats.null_count == sum(v is None for v in values), name


def test_dictionary_where_it_pays(tmp_path, write_tool):
    path = write(write_tool, tmp_path, COLUMNS, random_groups(4, groups=1, rows=2000))
    meta = pq.ParquetFile(path).metadata
    names = [meta.schema.column(i).path for i in range(meta.num_columns)]
    def encodings(name):
        return set(meta.row_group(0).column(names.index(name)).encodings)
    assert "RLE_DICTIONARY" in encodings("episode_index")
    assert "RLE_DICTIONARY" in encodings("task")
    assert "RLE_DICTIONARY" not in encodings("action.list.element")  # random floats: PLAIN pays


def test_pandas_and_datasets_style_reading(tmp_path, write_tool):
    """LeRobot reads episode files through HF datasets (pyarrow) and pandas; both work."""
    pd = pytest.importorskip("pandas")
    path = write(write_tool, tmp_path, COLUMNS, random_groups(5, groups=1, rows=20), huggingface=True)
    frame = pd.read_parquet(path)
    assert list(frame.columns) == [c["name"] for c in COLUMNS]
    assert len(frame["action"][0]) == 14
