#!/usr/bin/env python3
"""Tokenizer encode throughput: fluxvla vs the reference packages, same texts, one run.

Tokenizers are trained here (as in tests/interop/test_tokenizers.py): a Qwen2-style byte-level
BPE (NFC + Split regex + ByteLevel) with a 4000-entry vocabulary through the `tokenizers`
package, and a unigram SentencePiece model through `sentencepiece`. Both sides encode the same
texts (robot instructions and mixed-script text from the interop generator) on one thread, with
the load excluded:
- ours: tests/data/tokenizer_tool bench (in-process loop over Tokenizer::encode), one process per
  repeat, --passes passes over the texts, mean time per pass;
- `tokenizers`: a Python loop over Tokenizer.encode(add_special_tokens=False) and, with less
  Python overhead, encode_batch with TOKENIZERS_PARALLELISM=false and RAYON_NUM_THREADS=1 (serial
  in Rust);
- `sentencepiece`: a Python loop over encode and one batched encode(list) call. The batched call
  threads by default (num_threads -1 = one per hardware thread, in 0.1.99); it is pinned to
  num_threads=1 (in the constructor and in every call).
Each reference side runs --passes passes per repeat too (mean per pass), and records its process
CPU time / wall time over the timed passes (~1.0 on one thread; ~2 would mean two busy threads).
Repeats alternate the sides (ABBA: even repeats ours first, odd repeats ours last); per side the
median over repeats and the min-max; ratio = median reference time / median our time (> 1: we are
faster), with the per-repeat (paired) min-max.

Agreement, before any timing: our ids (tokenizer_tool encode, the same Tokenizer::encode the bench
loop calls) must equal the reference's, text by text, on every benchmark input, and the reference's
loop and batch calls must agree with each other; also the id count our bench loop reports. Ids are
integers: the tolerance is zero. On a disagreement the JSON is written with the first differing
texts recorded and the run exits 1 (no timing). `--plant-disagreement` changes one of our ids
before the check (to show that it fails; not for measurements).

usage: bench/data/tokenizer_bench.py [--build-dir build] [--texts 4000] [--repeats 5] [--passes 5] [--out FILE]
"""
import argparse
import json
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import tempfile
import time

os.environ["TOKENIZERS_PARALLELISM"] = "false"
os.environ["RAYON_NUM_THREADS"] = "1"

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "interop"))
import sentencepiece as spm  # noqa: E402
import tokenizers  # noqa: E402
from tokenizers import Tokenizer, decoders, models, normalizers, pre_tokenizers, trainers, Regex  # noqa: E402
from test_tokenizers import QWEN2_REGEX, corpus, make_texts  # noqa: E402


def time_python(fn, passes):
    """Mean seconds per pass over `passes` passes, and process CPU / wall over them."""
    cpu0, t0 = time.process_time(), time.perf_counter()
    for _ in range(passes):
        fn()
    wall = time.perf_counter() - t0
    return {"seconds_per_pass": wall / passes, "cpu_over_wall": (time.process_time() - cpu0) / wall}


def time_ours(tool, type_name, asset, texts_file, passes):
    out = subprocess.run([str(tool), "bench", type_name, str(asset), str(texts_file), str(passes)],
                         capture_output=True, text=True, check=True)
    r = json.loads(out.stdout)
    return {"seconds_per_pass": r["seconds_per_pass"], "num_ids": r["num_ids"]}


def our_ids(tool, type_name, asset, texts_file):
    out = subprocess.run([str(tool), "encode", type_name, str(asset), str(texts_file)], capture_output=True,
                         text=True, check=True)
    return [json.loads(line).get("ids") for line in out.stdout.split("\n") if line]


def compare_ids(texts, sides, reference_name):
    """{name: ids per text}: every side against `reference_name`, text by text."""
    ref = sides[reference_name]
    report = {"reference": reference_name, "num_texts": len(texts), "num_ids": sum(len(x) for x in ref), "sides": {}}
    for name, ids in sides.items():
        if name == reference_name:
            continue
        differing = [i for i in range(len(texts)) if i >= len(ids) or ids[i] != ref[i]]
        report["sides"][name] = {
            "num_texts_differing": len(differing) + max(0, len(ids) - len(texts)),
            "first_differences": [{"text_index": i, "text": texts[i], "reference_ids": ref[i],
                                   "ids": ids[i] if i < len(ids) else None} for i in differing[:3]]}
    report["ok"] = all(s["num_texts_differing"] == 0 for s in report["sides"].values())
    return report


def run_case(name, tool, type_name, asset, texts, texts_file, ref_loop, ref_batch, labels, args, results):
    """Checks ids, then times ours and the two reference calls alternately."""
    ours = our_ids(tool, type_name, asset, texts_file)
    if args.plant_disagreement:
        ours[5] = ours[5] + [0]
    agreement = compare_ids(texts, {"reference_loop": [list(x) for x in ref_loop()],
                                    "reference_batch": [list(x) for x in ref_batch()], "ours": ours},
                            "reference_loop")
    case = {"agreement": agreement}
    results["cases"][name] = case
    if not agreement["ok"]:
        return False
    sides = {"ours": lambda: time_ours(tool, type_name, asset, texts_file, args.passes),
             labels[0]: lambda: time_python(ref_loop, args.passes),
             labels[1]: lambda: time_python(ref_batch, args.passes)}
    order = list(sides)
    runs = {k: [] for k in order}
    for r in range(args.repeats):
        for k in (order if r % 2 == 0 else order[::-1]):
            runs[k].append(sides[k]())
    num_ids = {r["num_ids"] for r in runs["ours"]}
    agreement["ours_bench_num_ids"] = sorted(num_ids)
    if num_ids != {agreement["num_ids"]}:
        agreement["ok"] = False
    for k in order:
        values = [r["seconds_per_pass"] for r in runs[k]]
        case[k] = {"median_s": statistics.median(values), "min_s": min(values), "max_s": max(values), "runs": runs[k]}
    for k in labels:
        paired = [a["seconds_per_pass"] / b["seconds_per_pass"] for a, b in zip(runs[k], runs["ours"])]
        case[f"ratio_{k}"] = {"ratio_of_medians": case[k]["median_s"] / case["ours"]["median_s"],
                              "per_repeat_min": min(paired), "per_repeat_max": max(paired)}
    return agreement["ok"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build-dir", default=str(ROOT / "build"))
    ap.add_argument("--texts", type=int, default=4000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--passes", type=int, default=5, help="passes over the texts per timed run (mean per pass)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "tokenizers.json"))
    ap.add_argument("--plant-disagreement", action="store_true", help="change one of our ids (tests the check)")
    args = ap.parse_args()
    tool = pathlib.Path(args.build_dir) / "tests" / "data" / "tokenizer_tool"
    texts = make_texts(args.texts, 7)
    work = pathlib.Path(tempfile.mkdtemp())
    texts_file = work / "texts.jsonl"
    texts_file.write_text("".join(json.dumps(t) + "\n" for t in texts), encoding="ascii")
    results = {"command": " ".join(sys.argv), "machine": platform.machine(), "cpus": os.cpu_count(),
               "load_average": os.getloadavg(), "python": platform.python_version(),
               "tokenizers": tokenizers.__version__, "sentencepiece": spm.__version__,
               "num_texts": len(texts), "num_chars": sum(len(t) for t in texts), "repeats": args.repeats,
               "passes_per_run": args.passes,
               "order": "ABBA over repeats: even repeats ours, loop, batch; odd repeats batch, loop, ours",
               "threads": {"ours": 1, "tokenizers": "1 (TOKENIZERS_PARALLELISM=false, RAYON_NUM_THREADS=1)",
                           "sentencepiece": "1 (num_threads=1 in the constructor and every encode call)",
                           "measured": "each reference run records cpu_over_wall (process CPU / wall)"},
               "setup": {"ours": "tokenizer loaded once per process (excluded), then the timed passes",
                         "references": "tokenizer loaded once (excluded), then the timed passes"},
               "cases": {}}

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
    ok = run_case("ByteLevelBPE_qwen2_4k", tool, "ByteLevelBPE", bpe_path, texts, texts_file,
                  lambda: [bpe.encode(t, add_special_tokens=False).ids for t in texts],
                  lambda: [e.ids for e in bpe.encode_batch(texts, add_special_tokens=False)],
                  ["tokenizers_loop", "tokenizers_batch_serial"], args, results)

    # SentencePiece unigram.
    corpus_file = work / "corpus.txt"
    corpus_file.write_text("\n".join(t.replace("\n", " ") for t in corpus(20000)) + "\n", encoding="utf-8")
    spm.SentencePieceTrainer.train(input=str(corpus_file), model_prefix=str(work / "sp"), vocab_size=2000,
                                   model_type="unigram", minloglevel=2)
    sp_path = work / "sp.model"
    sp = spm.SentencePieceProcessor(model_file=str(sp_path), num_threads=1)
    ok &= run_case("SentencePiece_unigram_2k", tool, "SentencePiece", sp_path, texts, texts_file,
                   lambda: [sp.encode(t, num_threads=1) for t in texts],
                   lambda: sp.encode(texts, num_threads=1),
                   ["sentencepiece_loop", "sentencepiece_batch_1_thread"], args, results)
    results["agreement_ok"] = ok

    text = json.dumps(results, indent=2)
    print(text)
    pathlib.Path(args.out).write_text(text + "\n")
    if not ok:
        print("tokenizer_bench: our ids differ from the reference's (see cases.*.agreement)", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
