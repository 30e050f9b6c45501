"""The configuration system against independent references.

- PyYAML reads the same YAML files as our parser (on documents PyYAML itself wrote, which avoid
  the few YAML 1.1 vs 1.2 differences), and reads our dumps back to the same values.
- mmengine (OpenMMLab's Config, which defined the `_base_` / `_delete_` conventions) merges the
  same inheritance trees to the same result, on trees whose bases do not overlap (mmengine
  rejects overlapping bases; we allow them, see docs/configuration.md).
"""
import json
import math
import random

import pytest
import yaml

SEEDS = range(40)


def random_scalar(rng):
    kind = rng.randrange(7)
    if kind == 0:
        return None
    if kind == 1:
        return rng.random() < 0.5
    if kind == 2:
        return rng.randint(-10**12, 10**12)
    if kind == 3:
        return rng.choice([0.0, -1.5, 1e-4, 3.0e10, 2.5e-12, rng.uniform(-1e3, 1e3)])
    words = ["x", "224", "true", "null", "yes", "on", "a: b", "#c", "- d", "e f", "${h}", "", " lead",
             "quote\"d", "new\nline", "1e5", "1_000", "017", "1:20", "ümlaut", "tab\there", "~"]
    return rng.choice(words)


# Strings whose meaning differs between YAML 1.1 (PyYAML) and 1.2 (ours) when written unquoted.
# PyYAML leaves them unquoted because to it they are strings; documented in docs/configuration.md.
YAML11_VS_12 = {"1e5"}


def random_tree(rng, depth, avoid=frozenset()):
    kind = rng.randrange(9 if depth > 0 else 7)
    if kind < 7:
        value = random_scalar(rng)
        return "plain" if value in avoid else value
    if kind == 7:
        return {f"k{i}_{rng.choice(['a', 'b', 'yes', '1'])}": random_tree(rng, depth - 1, avoid)
                for i in range(rng.randrange(4))}
    return [random_tree(rng, depth - 1, avoid) for _ in range(rng.randrange(4))]


def normalize(value):
    """JSON view of a value, floats rounded to what both sides print exactly."""
    if isinstance(value, float):
        return ("float", repr(value)) if math.isfinite(value) else ("float", str(value))
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, list):
        return [normalize(v) for v in value]
    if isinstance(value, dict):
        return {k: normalize(v) for k, v in value.items()}
    raise TypeError(type(value))


@pytest.mark.parametrize("seed", SEEDS)
def test_pyyaml_written_files_parse_identically(tmp_path, run_fluxvla, seed):
    rng = random.Random(seed)
    tree = {"root": random_tree(rng, 4, YAML11_VS_12), "list": [random_tree(rng, 2, YAML11_VS_12) for _ in range(3)]}
    path = tmp_path / "doc.yaml"
    path.write_text(yaml.safe_dump(tree, default_flow_style=rng.random() < 0.3, allow_unicode=True))
    ours = json.loads(run_fluxvla("config", "resolve", path, "--raw", "--format", "json").stdout)
    assert normalize(ours) == normalize(yaml.safe_load(path.read_text())), f"seed {seed}"


@pytest.mark.parametrize("seed", SEEDS)
def test_our_dumps_read_back_identically_in_pyyaml(tmp_path, run_fluxvla, seed):
    rng = random.Random(1000 + seed)
    tree = {"root": random_tree(rng, 4)}
    path = tmp_path / "doc.yaml"
    path.write_text(yaml.safe_dump(tree))
    dumped = run_fluxvla("config", "resolve", path, "--raw").stdout
    as_json = json.loads(run_fluxvla("config", "resolve", path, "--raw", "--format", "json").stdout)
    assert normalize(yaml.safe_load(dumped)) == normalize(as_json), f"seed {seed}\n{dumped}"


def write(path, data):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))


def random_inheritance_tree(rng, tmp_path):
    """A top file with 1-3 bases (some with their own base), disjoint top-level keys per base,
    overlapping keys between each base and the top file, some `_delete_`."""
    names = [f"s{i}" for i in range(6)]
    rng.shuffle(names)
    bases = []
    for b in range(rng.randint(1, 3)):
        section = names[b]
        content = {section: {"a": rng.randint(0, 9), "nested": {"x": rng.randint(0, 9), "y": [1, 2]}, "lst": [b]}}
        if rng.random() < 0.5:
            grand = {section + "_g": {"deep": {"v": rng.randint(0, 9)}}}
            write(tmp_path / f"_base_/g{b}.yaml", grand)
            content["_base_"] = [f"g{b}.yaml"]
        write(tmp_path / f"_base_/b{b}.yaml", content)
        bases.append(section)
    top = {"_base_": [f"_base_/b{b}.yaml" for b in range(len(bases))]}
    for section in bases:
        choice = rng.randrange(3)
        if choice == 0:
            top[section] = {"nested": {"y": [9], "z": "new"}}
        elif choice == 1:
            top[section] = {"_delete_": True, "only": rng.randint(0, 9)}
        else:
            top[section] = {"a": "replaced", "lst": []}
    top["own"] = {"k": rng.randint(0, 9)}
    write(tmp_path / "top.yaml", top)
    return tmp_path / "top.yaml"


@pytest.mark.parametrize("seed", range(25))
def test_inheritance_matches_mmengine(tmp_path, run_fluxvla, seed):
    mmengine = pytest.importorskip("mmengine")
    rng = random.Random(seed)
    top = random_inheritance_tree(rng, tmp_path)
    ours = json.loads(run_fluxvla("config", "resolve", top, "--format", "json").stdout)
    theirs = mmengine.Config.fromfile(str(top)).to_dict()
    assert ours == theirs, f"seed {seed}"


def test_resolve_errors_name_file_and_path(tmp_path, run_fluxvla):
    (tmp_path / "bad.yaml").write_text("model:\n  width: 3\ndata:\n  dim: ${model.widht}\n")
    proc = run_fluxvla("config", "resolve", tmp_path / "bad.yaml", check=False)
    assert proc.returncode == 1
    assert "data.dim" in proc.stderr and "bad.yaml:4" in proc.stderr and "did" not in proc.stdout
    assert "'model' has no key 'widht'" in proc.stderr
