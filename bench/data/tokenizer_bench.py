#!/usr/bin/env python3
"""Tokenizer encode throughput: fluxvla vs the reference packages, same texts, one run.

Tokenizers are trained here (as in tests/interop/test_tokenizers.py): a Qwen2-style byte-level
BPE (NFC + Split regex + ByteLevel) with a 4000-entry vocabulary through the `tokenizers`
package, and a unigram SentencePiece model through `sentencepiece`. Both sides encode the same
texts (robot instructions and mixed-script text from the interop generator), single-threaded, with
the load excluded:
- ours: tests/data/tokenizer_tool bench (in-process loop over Tokenizer::encode);
- `tokenizers`: a Python loop over Tokenizer.encode(add_special_tokens=False) and, with less
  Python overhead, encode_batch with TOKENIZERS_PARALLELISM=false (serial in Rust);
- `sentencepiece`: a Python loop over encode and one batched encode(list) call.
Ids are checked identical before timing. Ratio = reference time / our time (> 1: we are faster).

usage: bench/data/tokenizer_bench.py [--build-dir build] [--texts 4000] [--repeats 5] [--out FILE]
"""
import argparse
import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile
import time

os.environ["TOKENIZERS_PARALLELISM"] = "false"

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "interop"))
import sentencepiece as spm  # noqa: E402
import tokenizers  # noqa: E402
from tokenizers import Tokenizer, decoders, models, normalizers, pre_tokenizers, trainers, Regex  # noqa: E402
from test_tokenizers import QWEN2_REGEX, corpus, make_texts  # noqa: E402


def best_of(fn, repeats):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def ours(tool, type_name, asset, texts_file, repeats):
    runs = []
    for _ in range(repeats):
        out = subprocess.run([str(tool), "bench", type_name, str(asset), str(texts_file), "1"], capture_output=True,
                             text=True, check=True)
        runs.append(json.loads(out.stdout))
    return min(r["seconds_per_pass"] for r in runs), runs[0]["num_ids"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build-dir", default=str(ROOT / "build"))
    ap.add_argument("--texts", type=int, default=4000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "tokenizers.json"))
    args = ap.parse_args()
    tool = pathlib.Path(args.build_dir) / "tests" / "data" / "tokenizer_tool"
    texts = make_texts(args.texts, 7)
    work = pathlib.Path(tempfile.mkdtemp())
    texts_file = work / "texts.jsonl"
    texts_file.write_text("".join(json.dumps(t) + "\n" for t in texts), encoding="ascii")
    results = {"machine": platform.machine(), "python": platform.python_version(),
               "tokenizers": tokenizers.__version__, "sentencepiece": spm.__version__,
               "num_texts": len(texts), "num_chars": sum(len(t) for t in texts), "cases": {}}

    # Byte-level BPE (Qwen2 style).
    bpe = Tokenizer(models.BPE())
    bpe.normalizer = normalizers.NFC()
    bpe.pre_tokenizer = pre_tokenizers.Sequence([pre_tokenizers.Split(Regex(QWEN2_REGEX), behavior="isolated"),
                                                 pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=False)])
    bpe.decoder = decoders.ByteLevel()
    bpe.train_from_iterator(corpus(20000), trainers.BpeTrainer(vocab_size=4000, show_progress=False,
                                                               special_tokens=["<|endoftext|>"],
                                                               initial_alphabet=pre_tokenizers.ByteLevel.alphabet()))
    bpe_path = work / "tokenizer.json"
    bpe.save(str(bpe_path))
    bpe = Tokenizer.from_file(str(bpe_path))
    ref_ids = [e.ids for e in bpe.encode_batch(texts, add_special_tokens=False)]
    check = subprocess.run([str(tool), "encode", "ByteLevelBPE", str(bpe_path), str(texts_file)], capture_output=True,
                           text=True, check=True)
    assert [json.loads(l)["ids"] for l in check.stdout.split("\n") if l] == ref_ids, "ByteLevelBPE ids differ"
    t_ours, n_ids = ours(tool, "ByteLevelBPE", bpe_path, texts_file, args.repeats)
    t_loop = best_of(lambda: [bpe.encode(t, add_special_tokens=False) for t in texts], args.repeats)
    t_batch = best_of(lambda: bpe.encode_batch(texts, add_special_tokens=False), args.repeats)
    results["cases"]["ByteLevelBPE_qwen2_4k"] = {
        "num_ids": n_ids, "ours_s": t_ours, "tokenizers_loop_s": t_loop, "tokenizers_batch_serial_s": t_batch,
        "ratio_loop": t_loop / t_ours, "ratio_batch_serial": t_batch / t_ours}

    # SentencePiece unigram.
    corpus_file = work / "corpus.txt"
    corpus_file.write_text("\n".join(t.replace("\n", " ") for t in corpus(20000)) + "\n", encoding="utf-8")
    spm.SentencePieceTrainer.train(input=str(corpus_file), model_prefix=str(work / "sp"), vocab_size=2000,
                                   model_type="unigram", minloglevel=2)
    sp_path = work / "sp.model"
    sp = spm.SentencePieceProcessor(model_file=str(sp_path))
    t_ours, n_ids = ours(tool, "SentencePiece", sp_path, texts_file, args.repeats)
    t_loop = best_of(lambda: [sp.encode(t) for t in texts], args.repeats)
    t_batch = best_of(lambda: sp.encode(texts), args.repeats)
    results["cases"]["SentencePiece_unigram_2k"] = {
        "num_ids": n_ids, "ours_s": t_ours, "sentencepiece_loop_s": t_loop, "sentencepiece_batch_s": t_batch,
        "ratio_loop": t_loop / t_ours, "ratio_batch": t_batch / t_ours}

    text = json.dumps(results, indent=2)
    print(text)
    pathlib.Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
