"""Parity of fluxvla::models blocks with HF transformers (random weights, float32, CPU).

Runs in the torch venv (scripts/test: build/venv-torch, Debian's python3-torch 1.13 + pinned
transformers 4.46.3, tests/interop/requirements-torch.txt); skips elsewhere. Each case builds a
tiny HF model with random weights, saves it with save_pretrained (safetensors shards + index, or a
torch.save pickle), runs tests/models/tools/model_parity_tool on the same inputs and compares.
LoRA cases compare with HF peft (tests/interop/requirements-torch-nodeps.txt) and skip without it.
The measured max abs differences are written to build/tests/models/parity_report.json.
"""
import json
import math
import subprocess

import pytest

torch = pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")
np = pytest.importorskip("numpy")
from safetensors.torch import save_file  # noqa: E402

from conftest import BUILD_DIR  # noqa: E402

TOOL = BUILD_DIR / "tests" / "models" / "model_parity_tool"
REPORT = BUILD_DIR / "tests" / "models" / "parity_report.json"
TOLERANCE = 1e-5  # float32
SEED = 20240611
_results = {}


@pytest.fixture(scope="module")
def tool():
    if not TOOL.exists():
        pytest.skip(f"model_parity_tool not built at {TOOL}")
    torch.set_num_threads(1)
    yield TOOL
    REPORT.parent.mkdir(parents=True, exist_ok=True)
    REPORT.write_text(json.dumps(_results, indent=2, sort_keys=True) + "\n")


def run_tool(tool, block, config, weights, inputs, out_dir):
    proc = subprocess.run([str(tool), block, str(config), str(weights), str(inputs), str(out_dir)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, f"model_parity_tool {block} failed ({proc.returncode}):\n{proc.stderr}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


def randomize(model, std):
    """HF's init (std 0.02, norms at 1 or 0) makes nearly trivial outputs; use larger weights."""
    gen = torch.Generator().manual_seed(SEED)
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * std)


def record(name, diff, **extra):
    _results[name] = {"max_abs_diff": float(diff), **extra}
    print(f"{name}: max abs diff {diff:.3g}")


DECODERS = {
    # Gemma: MQA (1 kv head), head_dim != hidden / heads, (1 + w) norms, sqrt(D) embedding scale.
    "gemma": lambda: transformers.GemmaConfig(
        vocab_size=128, hidden_size=64, intermediate_size=96, num_hidden_layers=2, num_attention_heads=4,
        num_key_value_heads=1, head_dim=24, hidden_activation="gelu_pytorch_tanh", attn_implementation="eager"),
    # Llama: GQA (2 kv heads of 4), SiLU.
    "llama": lambda: transformers.LlamaConfig(
        vocab_size=128, hidden_size=64, intermediate_size=96, num_hidden_layers=2, num_attention_heads=4,
        num_key_value_heads=2, rms_norm_eps=1e-5, attn_implementation="eager"),
    # Qwen2: q/k/v biases, rope_theta 1e6.
    "qwen2": lambda: transformers.Qwen2Config(
        vocab_size=128, hidden_size=64, intermediate_size=96, num_hidden_layers=2, num_attention_heads=4,
        num_key_value_heads=2, rope_theta=1e6, attn_implementation="eager"),
}
MODELS = {"gemma": "GemmaModel", "llama": "LlamaModel", "qwen2": "Qwen2Model"}


# Every family from save_pretrained shards; the torch.save (pickle) import path once.
@pytest.mark.parametrize("family,storage", [(f, "shards") for f in sorted(DECODERS)] + [("llama", "pickle")])
def test_decoder_matches_hf(tool, tmp_path, family, storage):
    torch.manual_seed(SEED)
    config = DECODERS[family]()
    model = getattr(transformers, MODELS[family])(config).eval()
    randomize(model, 0.15)
    if storage == "shards":
        model.save_pretrained(tmp_path / "hf", max_shard_size="100KB", safe_serialization=True)
        weights = tmp_path / "hf"
        assert (weights / "model.safetensors.index.json").exists()
        num_shards = len(list(weights.glob("model-*.safetensors")))
        assert num_shards > 1
    else:
        # torch.save(model.state_dict()) (an OrderedDict), read by our restricted unpickler
        # (src/fluxvla/models/torch_pickle.h); a plain dict gives the same outputs (checked below).
        weights = tmp_path / "model.pth"
        torch.save(model.state_dict(), weights)
        num_shards = 0
        torch.save(dict(model.state_dict()), tmp_path / "plain.pth")
    cfg = config.to_dict()
    cfg["cache_split"] = 6
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    ids = torch.randint(0, 128, (2, 10))
    mask = torch.ones(2, 10, dtype=torch.int64)
    mask[1, 7:] = 0  # right padding
    save_file({"input_ids": ids, "attention_mask": mask}, tmp_path / "inputs.safetensors")
    with torch.no_grad():
        want = model(input_ids=ids, attention_mask=mask).last_hidden_state.numpy()
    report = run_tool(tool, "decoder", tmp_path / "config.json", weights, tmp_path / "inputs.safetensors",
                      tmp_path / "out")
    assert report["missing"] == [] and report["unexpected"] == []
    if storage == "pickle":
        plain = run_tool(tool, "decoder", tmp_path / "config.json", tmp_path / "plain.pth",
                         tmp_path / "inputs.safetensors", tmp_path / "out2")
        assert plain["missing"] == [] and plain["unexpected"] == []
        assert np.array_equal(np.load(tmp_path / "out2" / "last_hidden_state.npy"),
                              np.load(tmp_path / "out" / "last_hidden_state.npy"))
    valid = mask.numpy().astype(bool)
    got = np.load(tmp_path / "out" / "last_hidden_state.npy")
    cached = np.load(tmp_path / "out" / "cached.npy")
    diff = np.abs(got - want)[valid].max()
    diff_cached = np.abs(cached - want)[valid].max()
    scale = float(np.abs(want[valid]).max())
    record(f"{family}_model_{storage}", diff, cached_max_abs_diff=float(diff_cached), output_max_abs=scale,
           shards=num_shards, transformers=transformers.__version__, torch=torch.__version__)
    assert diff < TOLERANCE * max(1.0, scale)
    assert diff_cached < TOLERANCE * max(1.0, scale)


# LoRA vs HF peft (an independent reference for models::Linear's adapter: names, init shapes,
# alpha / r scaling, merge). peft's checkpoints load through the tool's "mapping" (weights.h
# NameMapping) without renaming code: the saved adapter (save_pretrained: adapter_model.safetensors,
# "base_model.model.<layer>.lora_A.weight") beside the base model's shards, or the whole
# PeftModel.state_dict() ("<layer>.base_layer.weight", "<layer>.lora_A.default.weight").
LORA = {"targets": ["q_proj", "v_proj", "up_proj"], "rank": 4, "alpha": 8}
LORA_MAPPINGS = {
    "adapter": {"prefix_rewrites": [["base_model.model.", ""]]},
    "peft_state": {"prefix_rewrites": [["base_model.model.", ""]],
                   "patterns": [["**.base_layer.*", "**.*"], ["**.lora_*.default.weight", "**.lora_*.weight"]]},
}


def max_diff(a, b):
    return float((a.double() - b.double()).abs().max())


# Llama: no biases; Qwen2: q/k/v biases (q_proj / v_proj adapted with a base_layer.bias).
@pytest.mark.parametrize("family,storage", [(f, s) for f in ("llama", "qwen2") for s in sorted(LORA_MAPPINGS)])
def test_lora_decoder_matches_peft(tool, tmp_path, family, storage):
    peft = pytest.importorskip("peft")
    from safetensors.torch import load_file
    torch.manual_seed(SEED)
    config = DECODERS[family]()
    model = getattr(transformers, MODELS[family])(config).eval()
    randomize(model, 0.15)
    ids = torch.randint(0, 128, (2, 10))
    mask = torch.ones(2, 10, dtype=torch.int64)
    mask[1, 7:] = 0
    save_file({"input_ids": ids, "attention_mask": mask}, tmp_path / "inputs.safetensors")
    with torch.no_grad():
        base_out = model(input_ids=ids, attention_mask=mask).last_hidden_state
    if storage == "adapter":
        model.save_pretrained(tmp_path / "hf", safe_serialization=True)
    lora_config = peft.LoraConfig(r=LORA["rank"], lora_alpha=LORA["alpha"], target_modules=LORA["targets"],
                                  lora_dropout=0.0, init_lora_weights=True)
    peft_model = peft.get_peft_model(model, lora_config).eval()
    # peft initializes lora_A Kaiming-uniform (kept) and lora_B to zero: randomize B so it matters.
    gen = torch.Generator().manual_seed(SEED + 1)
    with torch.no_grad():
        for name, p in peft_model.named_parameters():
            if ".lora_B." in name:
                p.copy_(torch.randn(p.shape, generator=gen) * 0.15)
    with torch.no_grad():
        want = peft_model(input_ids=ids, attention_mask=mask).last_hidden_state
    cfg = config.to_dict()
    cfg.update(cache_split=6, mapping=LORA_MAPPINGS[storage], lora={**LORA, "merge": True})
    if storage == "adapter":
        # What PeftModel.save_pretrained writes as adapter_model.safetensors (save_pretrained
        # itself also writes a model card, which needs Jinja2).
        adapter = tmp_path / "adapter_model.safetensors"
        save_file(peft.get_peft_model_state_dict(peft_model, save_embedding_layers=False), adapter,
                  metadata={"format": "pt"})
        names = list(load_file(adapter))
        assert names and all(n.startswith("base_model.model.") and ".default." not in n for n in names)
        cfg["lora"]["weights"] = str(adapter)
        weights = tmp_path / "hf"
    else:
        weights = tmp_path / "peft_state.safetensors"
        save_file({k: v.contiguous() for k, v in peft_model.state_dict().items()}, weights)
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    report = run_tool(tool, "decoder", tmp_path / "config.json", weights, tmp_path / "inputs.safetensors",
                      tmp_path / "out")
    num_adapted = config.num_hidden_layers * len(LORA["targets"])
    assert report["missing"] == [] and report["unexpected"] == []
    assert report["adapted"] == num_adapted and report["merged"] == num_adapted
    assert report["loaded"] == len(peft_model.state_dict())
    # peft's merge (float32, W += B A * alpha / r) vs ours (float64, cast back): same tensors.
    with torch.no_grad():
        merged_model = peft_model.merge_and_unload()
        merged_want = merged_model(input_ids=ids, attention_mask=mask).last_hidden_state
    peft_merged = merged_model.state_dict()
    ours_merged = load_file(tmp_path / "out" / "merged.safetensors")
    ours_merged_state = load_file(tmp_path / "out" / "merged_state.safetensors")
    assert set(ours_merged) == set(peft_merged) == set(ours_merged_state)
    diff_weights = max(max_diff(ours_merged[k], peft_merged[k]) for k in peft_merged)
    diff_state = max(max_diff(ours_merged_state[k], peft_merged[k]) for k in peft_merged)
    valid = mask.numpy().astype(bool)
    want, merged_want, base_out = want.numpy(), merged_want.numpy(), base_out.numpy()
    got = np.load(tmp_path / "out" / "last_hidden_state.npy")
    cached = np.load(tmp_path / "out" / "cached.npy")
    merged_got = np.load(tmp_path / "out" / "merged_last_hidden_state.npy")
    diff = np.abs(got - want)[valid].max()
    diff_cached = np.abs(cached - want)[valid].max()
    diff_merged = np.abs(merged_got - merged_want)[valid].max()
    effect = float(np.abs(want - base_out)[valid].max())
    scale = float(np.abs(want[valid]).max())
    record(f"lora_{family}_{storage}", diff, cached_max_abs_diff=float(diff_cached),
           merged_output_max_abs_diff=float(diff_merged), merged_weight_max_abs_diff=diff_weights,
           merged_state_dict_max_abs_diff=diff_state, adapter_effect_max_abs=effect, output_max_abs=scale,
           peft=peft.__version__, transformers=transformers.__version__, torch=torch.__version__)
    assert effect > 0.1 * scale  # the adapter changes the output, so the comparison tests it
    for d in (diff, diff_cached, diff_merged):
        assert d < TOLERANCE * max(1.0, scale)
    assert diff_weights < 1e-6 and diff_state < 1e-6


def test_siglip_vision_matches_hf(tool, tmp_path):
    torch.manual_seed(SEED)
    config = transformers.SiglipVisionConfig(
        hidden_size=64, intermediate_size=96, num_hidden_layers=2, num_attention_heads=4, image_size=32,
        patch_size=8, attn_implementation="eager")
    model = transformers.SiglipVisionModel(config).eval()
    randomize(model, 0.1)
    model.save_pretrained(tmp_path / "hf", max_shard_size="100KB", safe_serialization=True)
    (tmp_path / "config.json").write_text(json.dumps(config.to_dict()))
    pixels = torch.randn(2, 3, 32, 32)
    save_file({"pixel_values": pixels}, tmp_path / "inputs.safetensors")
    with torch.no_grad():
        want = model(pixel_values=pixels).last_hidden_state.numpy()
    report = run_tool(tool, "siglip_vision", tmp_path / "config.json", tmp_path / "hf",
                      tmp_path / "inputs.safetensors", tmp_path / "out")
    assert report["missing"] == [] and report["unexpected"] == []
    has_head = any(k.startswith("vision_model.head.") for k in model.state_dict())
    assert report["ignored"] == (sum(k.startswith("vision_model.head.") for k in model.state_dict()))
    got = np.load(tmp_path / "out" / "last_hidden_state.npy")
    diff = np.abs(got - want).max()
    record("siglip_vision_model", diff, output_max_abs=float(np.abs(want).max()), head_ignored=has_head,
           transformers=transformers.__version__, torch=torch.__version__)
    assert diff < TOLERANCE * max(1.0, float(np.abs(want).max()))


def pi0_posemb(t, dim, min_period=4e-3, max_period=4.0):
    """openpi's posemb_sincos, in float64."""
    fraction = np.linspace(0.0, 1.0, dim // 2)
    period = min_period * (max_period / min_period) ** fraction
    arg = t[:, None] * (1.0 / period * 2 * math.pi)[None, :]
    return np.concatenate([np.sin(arg), np.cos(arg)], axis=-1)


def diffusers_timestep_embedding(t, dim, flip_sin_to_cos, shift, max_period=10000.0):
    """diffusers' get_timestep_embedding (even dim), in float64."""
    half = dim // 2
    freqs = np.exp(-math.log(max_period) * np.arange(half) / (half - shift))
    arg = t[:, None] * freqs[None, :]
    emb = np.concatenate([np.sin(arg), np.cos(arg)], axis=-1)
    return np.concatenate([emb[:, half:], emb[:, :half]], axis=-1) if flip_sin_to_cos else emb


@pytest.mark.parametrize("convention", ["pi0", "diffusers_gr00t"])
def test_time_embedding_matches_reference_formula(tool, tmp_path, convention):
    if convention == "pi0":
        t = np.array([0.0, 1e-3, 0.5, 0.999, 1.0])
        cfg = {"convention": "pi0", "dim": 32}
        want = pi0_posemb(t, 32)
        tolerance = 1e-6
    else:
        t = np.array([0.0, 1.0, 250.0, 999.0])
        cfg = {"convention": "diffusers", "dim": 256, "flip_sin_to_cos": True, "downscale_freq_shift": 1.0}
        want = diffusers_timestep_embedding(t, 256, True, 1.0)
        tolerance = 1e-6
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    save_file({"t": torch.tensor(t, dtype=torch.float64)}, tmp_path / "inputs.safetensors")
    run_tool(tool, "time_embedding", tmp_path / "config.json", "-", tmp_path / "inputs.safetensors", tmp_path / "out")
    got = np.load(tmp_path / "out" / "embedding.npy")
    diff = np.abs(got - want).max()
    record(f"time_embedding_{convention}", diff)
    assert diff < tolerance
