#include "fluxvla/data/tokenizers/tokenizers.h"

#include "fluxvla/data/tokenizers/byte_level_bpe.h"
#include "fluxvla/data/tokenizers/sentencepiece_tokenizer.h"
#include "fluxvla/data/tokenizers/tokenizer.h"

namespace fluxvla::data {

void register_tokenizers(Registry& registry) {
  registry.declare_category<Tokenizer>(
      "Text tokenizers: UTF-8 text <-> int64 vocabulary ids, special tokens only when asked; the artifact "
      "copies their asset files.",
      "data");
  // Sorted by name.
  registry.add<Tokenizer, ByteLevelBpeTokenizer>("ByteLevelBPE",
                                                 "HF tokenizer.json byte-level BPE (GPT-2, SmolLM, Qwen2, "
                                                 "Llama 3 style), in-house; ids identical to the "
                                                 "`tokenizers` package.");
  registry.add<Tokenizer, SentencePieceTokenizer>(
      "SentencePiece",
      "SentencePiece .model (unigram or BPE: Llama 2 / OpenVLA, PaliGemma) via libsentencepiece.");
}

}  // namespace fluxvla::data
