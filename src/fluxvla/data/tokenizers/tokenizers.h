// Registration of the text tokenizers (category "Tokenizer", see tokenizer.h):
//   SentencePiece  (sentencepiece_tokenizer.h)  a .model file through libsentencepiece
//   ByteLevelBPE   (byte_level_bpe.h)           an HF tokenizer.json byte-level BPE, in-house
// The data layer's register function calls register_tokenizers(); tests may call it directly.
// ActionBinTokenizer (action_bins.h) is not a registry component: its owner embeds
// ActionBinOptions and passes the text vocabulary size.
#pragma once

#include "fluxvla/core/registry.h"

namespace fluxvla::data {

// Declares the Tokenizer category (owner "data") and adds its types. Not thread-safe (registry
// population); call once per registry.
void register_tokenizers(Registry& registry);

}  // namespace fluxvla::data
