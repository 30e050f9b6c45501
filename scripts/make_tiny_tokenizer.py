#!/usr/bin/env python3
"""Regenerates assets/tokenizers/tiny_bpe/tokenizer.json: the small byte-level BPE (GPT-2 style,
at most 1024 ids; 662 with this corpus) that the tiny reference configs and the demo tokenize prompts with. Trained with the HF
`tokenizers` package (tests/interop/requirements.txt) on generated robot instructions and pi0.5
style prompts; deterministic for a given `tokenizers` version. The engine only reads the file;
tokenizer_config.json beside it names the special tokens (HF layout).

usage: build/venv/bin/python scripts/make_tiny_tokenizer.py [OUT]
"""
import pathlib
import random
import sys

from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers

VERBS = ["pick", "place", "push", "open", "close", "lift", "stack", "move", "grasp", "put", "insert", "pour"]
OBJECTS = ["the cube", "the red block", "the blue cup", "the drawer", "the lid", "the towel", "the peg",
           "the bottle", "the bowl", "the sponge", "the green ball", "the box"]
PLACES = ["on the table", "into the bin", "on the plate", "to the left", "to the right", "in the drawer"]


def corpus(n=6000, seed=7):
    rng = random.Random(seed)
    for _ in range(n):
        task = f"{rng.choice(VERBS)} {rng.choice(OBJECTS)} {rng.choice(PLACES)}"
        state = " ".join(str(rng.randrange(256)) for _ in range(rng.choice([6, 7, 14])))
        yield rng.choice([task, f"In: What action should the robot take to {task}?\nOut:",
                          f"Task: {task}, State: {state};\nAction: "])


def main():
    out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else
                       pathlib.Path(__file__).resolve().parents[1] / "assets" / "tokenizers" / "tiny_bpe" / "tokenizer.json")
    tok = Tokenizer(models.BPE())
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(vocab_size=1024, special_tokens=["<pad>", "<bos>", "<eos>"], show_progress=False,
                                  initial_alphabet=pre_tokenizers.ByteLevel.alphabet())
    tok.train_from_iterator(corpus(), trainer)
    out.parent.mkdir(parents=True, exist_ok=True)
    tok.save(str(out))
    print(f"wrote {out} ({tok.get_vocab_size()} ids)")


if __name__ == "__main__":
    main()
