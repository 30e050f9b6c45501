#!/usr/bin/env python3
"""Regenerates assets/tokenizers/tiny_sp/tokenizer.model: a small SentencePiece unigram model
(128 ids, pad 0 / unk 1 / bos 2 / eos 3, the Gemma / pi0 id layout) trained on the same generated
robot instructions as the tiny BPE (scripts/make_tiny_tokenizer.py). Used by tests that build a
SentencePiece tokenizer without linking the trainer (tests/apps/registry_defaults_test.cc: a
libtorch binary must not link libsentencepiece directly, see data/tokenizers/sentencepiece_shim.cc).
Trained with the `sentencepiece` package of tests/interop/requirements.txt on one thread;
deterministic for a given version.

usage: build/venv/bin/python scripts/make_tiny_sentencepiece.py [OUT]
"""
import io
import pathlib
import sys

import sentencepiece as spm

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from make_tiny_tokenizer import corpus  # noqa: E402  (the same instruction corpus)


def main():
    out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else
                       pathlib.Path(__file__).resolve().parents[1] / "assets" / "tokenizers" / "tiny_sp" / "tokenizer.model")
    model = io.BytesIO()
    spm.SentencePieceTrainer.train(sentence_iterator=iter(list(corpus(n=2000))), model_writer=model,
                                   vocab_size=128, model_type="unigram", pad_id=0, unk_id=1, bos_id=2, eos_id=3,
                                   num_threads=1, minloglevel=2, hard_vocab_limit=True,
                                   normalization_rule_name="identity")  # no 230 KB NFKC table
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(model.getvalue())
    print(f"wrote {out} ({len(model.getvalue())} bytes)")


if __name__ == "__main__":
    main()
