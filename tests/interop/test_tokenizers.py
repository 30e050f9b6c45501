"""Our tokenizers against the reference Python packages, id for id.

- SentencePiece (libsentencepiece through SentencePieceTokenizer) vs the `sentencepiece` package:
  unigram and BPE models (one with byte fallback and split digits, Llama style) trained here on a
  generated corpus.
- ByteLevelBPE (in-house) vs the `tokenizers` package: tiny byte-level BPEs trained here in the
  GPT-2, SmolLM (Digits + ByteLevel), Qwen2 (NFC + Split regex + ByteLevel) and Llama 3
  (\\p{N}{1,3} regex, ignore_merges) styles, merges saved both as [a, b] lists and "a b" strings.
- ActionBinTokenizer vs OpenVLA's formula written in numpy (np.linspace / np.clip / np.digitize).

Texts: robot instructions, punctuation, digits, whitespace runs, newlines, tabs, contractions,
accents (composed and decomposed), CJK, emoji, special tokens, invalid-UTF-8-producing id runs.
The bar is exact equality of ids and decoded strings.
"""
import json
import random
import subprocess

import numpy as np
import pytest

from conftest import BUILD_DIR

spm = pytest.importorskip("sentencepiece")
tk = pytest.importorskip("tokenizers")
from tokenizers import Regex, Tokenizer, decoders, models, normalizers, pre_tokenizers, trainers  # noqa: E402

SEED = 20240611
QWEN2_REGEX = (r"""(?i:'s|'t|'re|'ve|'m|'ll|'d)|[^\r\n\p{L}\p{N}]?\p{L}+|\p{N}| ?[^\s\p{L}\p{N}]+[\r\n]*|"""
               r"""\s*[\r\n]+|\s+(?!\S)|\s+""")
LLAMA3_REGEX = QWEN2_REGEX.replace(r"\p{N}|", r"\p{N}{1,3}|")

VERBS = ["pick up", "place", "put", "open", "close", "push", "pull", "turn on", "stack", "move", "grasp", "lift"]
OBJECTS = ["the red cube", "a blue mug", "the drawer", "the top-left bowl", "cream cheese", "the ketchup bottle",
           "spoon #3", "the 2nd plate", "alphabet soup", "the stove", "bread", "green block"]
PLACES = ["in the basket", "on the plate", "into the sink", "next to the robot", "onto the shelf (left)",
          "behind the microwave", "at x=0.35, y=-1.2", "under the table"]
EXTRA = ["café", "naïve façade", "Ångström", "crème brûlée", "São Paulo", "Müller", "ñandú", "Ελληνικά", "русский",
         "日本語のテキスト", "把红色方块放进篮子里", "로봇 팔", "emoji 😀🤖👍🏽", "🇫🇷 flag", "ﬁ ligature", "x²+y³", "٣ arabic",
         "Ⅻ roman", "e\u0301 decomposed", "a\u0323\u0307 marks", "\u1100\u1161\u11a8 jamo", "tab\tsep", "it's", "DON'T",
         "we'll", "they're", "I'VE", "she'd", "'m", "long     spaces", "end.  ", "  lead", "line1\nline2",
         "crlf\r\nnext", "\n\n\npara", "!!!???...", "$12.50 or 3,000", "100%", "0.0001", "1234567890", "a_b-c/d\\e",
         "<html>", "x\u00a0nbsp", "em\u2003space", "zero\u200bwidth", "\u0085nel", "\x1c sep", "ſ long s", "it'ſ",
         "Kelvin \u212a", "Å vs \u212b", "ÀÉÎÕÜ", "ß straße", "İstanbul", "ǅ titlecase"]


def make_texts(n, seed):
    rng = random.Random(seed)
    texts = ["", " ", "  ", "\n", "a", "pick up the red cube", "Pick Up The Red Cube.", "PICK UP THE RED CUBE!"]
    texts += EXTRA
    while len(texts) < n:
        kind = rng.randrange(5)
        if kind == 0:
            t = f"{rng.choice(VERBS)} {rng.choice(OBJECTS)} {rng.choice(PLACES)}"
        elif kind == 1:
            t = f"{rng.choice(VERBS).capitalize()} {rng.choice(OBJECTS)}{rng.choice(['.', '!', '?', ''])}"
        elif kind == 2:
            t = " ".join(rng.choice(EXTRA + OBJECTS) for _ in range(rng.randrange(1, 4)))
        elif kind == 3:
            seps = [" ", "  ", "\n", "\t", " \n ", "\r\n", "   ", ""]
            t = rng.choice(seps).join(rng.choice(VERBS + EXTRA) for _ in range(rng.randrange(2, 5)))
        else:
            t = f"step {rng.randrange(100000)}: {rng.choice(VERBS)} {rng.uniform(-5, 5):.3f} m"
        if rng.random() < 0.15:
            t = rng.choice([" ", "  ", "\n"]) + t
        if rng.random() < 0.15:
            t = t + rng.choice([" ", "\n", "  ", "\n\n"])
        texts.append(t)
    return texts


TEXTS = make_texts(420, SEED)


def corpus(n=3000, seed=SEED + 1):
    return make_texts(n, seed)


@pytest.fixture(scope="module")
def tool():
    path = BUILD_DIR / "tests" / "data" / "tokenizer_tool"
    if not path.exists():
        pytest.skip(f"tokenizer_tool not built at {path}")
    return path


def run_tool(tool, *args):
    proc = subprocess.run([str(tool), *map(str, args)], capture_output=True, text=True, encoding="utf-8")
    assert proc.returncode == 0, proc.stderr
    return [json.loads(line) for line in proc.stdout.split("\n") if line]  # not splitlines(): U+0085 etc.


def write_lines(path, items):
    path.write_text("".join(json.dumps(x) + "\n" for x in items), encoding="ascii")
    return path


def ours_encode(tool, tmp_path, type_name, asset, texts, *flags):
    texts_file = write_lines(tmp_path / "texts.jsonl", texts)
    out = run_tool(tool, "encode", type_name, asset, texts_file, *flags)
    assert len(out) == len(texts)
    return out


def mismatches(texts, ours, ref_ids, ref_decoded):
    bad = []
    for t, o, ids, dec in zip(texts, ours, ref_ids, ref_decoded):
        if "error" in o:
            bad.append((t, o["error"]))
        elif o["ids"] != ids or o["decoded"] != dec:
            bad.append((t, o["ids"], ids, o["decoded"], dec))
    return bad


# ---------------------------------------------------------------------------------------------
# SentencePiece


SP_VARIANTS = {
    "unigram": dict(model_type="unigram", vocab_size=400),
    "bpe": dict(model_type="bpe", vocab_size=400),
    "bpe_llama": dict(model_type="bpe", vocab_size=400, byte_fallback=True, split_digits=True,
                      character_coverage=0.9995, allow_whitespace_only_pieces=True, remove_extra_whitespaces=False),
}


@pytest.fixture(scope="module", params=sorted(SP_VARIANTS))
def sp_model(request, tmp_path_factory):
    d = tmp_path_factory.mktemp(f"sp_{request.param}")
    text = d / "corpus.txt"
    text.write_text("\n".join(t.replace("\n", " ") for t in corpus()) + "\n", encoding="utf-8")
    prefix = d / "m"
    spm.SentencePieceTrainer.train(input=str(text), model_prefix=str(prefix), minloglevel=2,
                                   bos_id=1, eos_id=2, unk_id=0, pad_id=3, **SP_VARIANTS[request.param])
    return prefix.with_suffix(".model")


def test_sentencepiece_ids_and_decode_match(tool, tmp_path, sp_model):
    sp = spm.SentencePieceProcessor(model_file=str(sp_model))
    ours = ours_encode(tool, tmp_path, "SentencePiece", sp_model, TEXTS)
    ref_ids = [sp.encode(t) for t in TEXTS]
    bad = mismatches(TEXTS, ours, ref_ids, [sp.decode(i) for i in ref_ids])
    assert not bad, f"{len(bad)}/{len(TEXTS)} texts differ, first: {bad[:3]}"


def test_sentencepiece_bos_eos_and_info(tool, tmp_path, sp_model):
    sp = spm.SentencePieceProcessor(model_file=str(sp_model))
    texts = TEXTS[:50]
    ours = ours_encode(tool, tmp_path, "SentencePiece", sp_model, texts, "--bos", "--eos")
    assert [o["ids"] for o in ours] == [sp.encode(t, add_bos=True, add_eos=True) for t in texts]
    info = run_tool(tool, "info", "SentencePiece", sp_model)[0]
    assert info["vocab_size"] == sp.get_piece_size()
    assert (info["bos_id"], info["eos_id"], info["pad_id"]) == (sp.bos_id(), sp.eos_id(), sp.pad_id())


def test_sentencepiece_decode_arbitrary_ids(tool, tmp_path, sp_model):
    sp = spm.SentencePieceProcessor(model_file=str(sp_model))
    rng = random.Random(SEED)
    seqs = [[rng.randrange(sp.get_piece_size()) for _ in range(rng.randrange(1, 12))] for _ in range(200)]
    out = run_tool(tool, "decode", "SentencePiece", sp_model, write_lines(tmp_path / "ids.jsonl", seqs))
    assert [o.get("decoded", o.get("error")) for o in out] == [sp.decode(s) for s in seqs]


# ---------------------------------------------------------------------------------------------
# Byte-level BPE


def train_bpe(style):
    specials = ["<|endoftext|>", "<|im_start|>", "<|im_end|>"]
    tok = Tokenizer(models.BPE(ignore_merges=(style == "llama3")))
    if style == "gpt2":
        tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    elif style == "gpt2_prefix":
        tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=True)
    elif style == "smollm":
        tok.pre_tokenizer = pre_tokenizers.Sequence([pre_tokenizers.Digits(individual_digits=True),
                                                     pre_tokenizers.ByteLevel(add_prefix_space=False)])
    elif style in ("qwen2", "llama3"):
        if style == "qwen2":
            tok.normalizer = normalizers.NFC()
        regex = QWEN2_REGEX if style == "qwen2" else LLAMA3_REGEX
        tok.pre_tokenizer = pre_tokenizers.Sequence([
            pre_tokenizers.Split(Regex(regex), behavior="isolated", invert=False),
            pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=False)])
    tok.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(vocab_size=700, special_tokens=specials, show_progress=False,
                                  initial_alphabet=pre_tokenizers.ByteLevel.alphabet())
    tok.train_from_iterator(corpus(), trainer=trainer)
    if style == "qwen2":
        tok.add_tokens(["robot arm", "<obj>"])  # non-special added tokens (normalized=True)
        tok.add_special_tokens([tk.AddedToken("<mask>", lstrip=True, rstrip=True, normalized=False)])
    return tok


BPE_STYLES = ["gpt2", "gpt2_prefix", "smollm", "qwen2", "llama3"]


@pytest.fixture(scope="module", params=[(s, f) for s in BPE_STYLES for f in ("list", "string")],
                ids=lambda p: f"{p[0]}-{p[1]}")
def bpe_file(request, tmp_path_factory):
    style, merges_form = request.param
    d = tmp_path_factory.mktemp(f"bpe_{style}_{merges_form}")
    tok = train_bpe(style)
    path = d / "tokenizer.json"
    tok.save(str(path))
    data = json.loads(path.read_text(encoding="utf-8"))
    if merges_form == "string":
        data["model"]["merges"] = [m if isinstance(m, str) else f"{m[0]} {m[1]}" for m in data["model"]["merges"]]
    else:
        data["model"]["merges"] = [m.split(" ") if isinstance(m, str) else m for m in data["model"]["merges"]]
    path.write_text(json.dumps(data, ensure_ascii=False), encoding="utf-8")
    return path


def bpe_texts():
    rng = random.Random(SEED + 2)
    texts = list(TEXTS)
    for i in range(60):  # special and added tokens inside text
        a, b = rng.choice(TEXTS), rng.choice(TEXTS)
        texts.append(f"<|im_start|>user\n{a}<|im_end|>\n<|im_start|>assistant\n{b}<|endoftext|>")
        texts.append(f"{a} robot arm <obj>{b}" if i % 2 else f"<|endoftext|><|endoftext|>{a}")
        texts.append(f"{a}  <mask>\n {b} <mask><mask>")
    texts.append("ca\u0301fe\u0301 robot arm")  # NFC composes before matching
    return texts


def test_byte_level_bpe_ids_and_decode_match(tool, tmp_path, bpe_file):
    ref = Tokenizer.from_file(str(bpe_file))
    texts = bpe_texts()
    ours = ours_encode(tool, tmp_path, "ByteLevelBPE", bpe_file, texts)
    ref_ids = [ref.encode(t, add_special_tokens=False).ids for t in texts]
    bad = mismatches(texts, ours, ref_ids, [ref.decode(i, skip_special_tokens=False) for i in ref_ids])
    assert not bad, f"{len(bad)}/{len(texts)} texts differ, first: {bad[:3]}"
    info = run_tool(tool, "info", "ByteLevelBPE", bpe_file)[0]
    assert info["vocab_size"] == ref.get_vocab_size(with_added_tokens=True)


def test_byte_level_bpe_decode_arbitrary_ids(tool, tmp_path, bpe_file):
    """Random id runs split UTF-8 sequences: both sides must substitute U+FFFD the same way."""
    ref = Tokenizer.from_file(str(bpe_file))
    rng = random.Random(SEED + 3)
    n = ref.get_vocab_size(with_added_tokens=True)
    seqs = [[rng.randrange(n) for _ in range(rng.randrange(1, 10))] for _ in range(300)]
    out = run_tool(tool, "decode", "ByteLevelBPE", bpe_file, write_lines(tmp_path / "ids.jsonl", seqs))
    assert [o.get("decoded", o.get("error")) for o in out] == [ref.decode(s, skip_special_tokens=False)
                                                                for s in seqs]


# ---------------------------------------------------------------------------------------------
# Action bins (OpenVLA)


def openvla_reference(values, vocab_size, n_bins):
    """prismatic/vla/action_tokenizer.py semantics, rewritten with numpy."""
    bins = np.linspace(-1.0, 1.0, n_bins)
    centers = (bins[:-1] + bins[1:]) / 2.0
    a = np.clip(np.asarray(values, dtype=np.float32), a_min=-1.0, a_max=1.0)
    ids = vocab_size - np.digitize(a, bins)
    disc = np.clip(vocab_size - ids - 1, a_min=0, a_max=centers.shape[0] - 1)
    return ids.tolist(), centers[disc].astype(np.float32).tolist()


@pytest.mark.parametrize("vocab_size,n_bins", [(32000, 256), (151936, 256), (257216, 1024), (300, 7)])
def test_action_bins_match_openvla(tool, tmp_path, vocab_size, n_bins):
    rng = np.random.default_rng(SEED)
    values = np.concatenate([rng.uniform(-1.3, 1.3, 3000), np.linspace(-1, 1, n_bins),  # every edge
                             [-1.0, 1.0, 0.0, -0.0, 5.0, -5.0, np.nextafter(1, 0), np.nextafter(-1, 0)]])
    values = values.astype(np.float32)
    path = tmp_path / "values.json"
    path.write_text(json.dumps([float(v) for v in values]))
    out = run_tool(tool, "action-bins", vocab_size, n_bins, "openvla", path)[0]
    ids, centers = openvla_reference(values, vocab_size, n_bins)
    assert out["ids"] == ids
    assert out["values"] == centers
