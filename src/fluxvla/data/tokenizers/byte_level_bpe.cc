#include "fluxvla/data/tokenizers/byte_level_bpe.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <fstream>
#include <nlohmann/json.hpp>
#include <queue>
#include <sstream>
#include <unordered_map>

#include "fluxvla/core/error.h"
#include "fluxvla/data/tokenizers/pretokenizer.h"
#include "fluxvla/data/tokenizers/unicode.h"

namespace fluxvla::data {
namespace {

using json = nlohmann::json;
namespace fs = std::filesystem;

[[noreturn]] void fail(const fs::path& file, const std::string& key, const std::string& what) {
  throw FormatError(fmt::format("{}: {}: {}", file.string(), key, what));
}

std::string short_dump(const json& v) {
  std::string s = v.dump();
  return s.size() > 60 ? s.substr(0, 57) + "..." : s;
}

json read_json(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw IoError(fmt::format("{}: cannot open file", file.string()));
  std::stringstream buffer;
  buffer << in.rdbuf();
  try {
    return json::parse(buffer.str());
  } catch (const json::parse_error& e) {
    throw FormatError(fmt::format("{}: invalid JSON: {}", file.string(), e.what()));
  }
}

const json* find_key(const json& obj, const char* key) {
  if (!obj.is_object()) return nullptr;
  auto it = obj.find(key);
  return it == obj.end() ? nullptr : &*it;
}

const json& require(const json& obj, const char* key, const fs::path& file, const std::string& path) {
  const json* v = find_key(obj, key);
  if (v == nullptr) fail(file, path.empty() ? key : path + "." + key, "required key is missing");
  return *v;
}

std::string get_string(const json& obj, const char* key, const fs::path& file, const std::string& path) {
  const json& v = require(obj, key, file, path);
  if (!v.is_string()) fail(file, path + "." + key, "expected a string, got " + short_dump(v));
  return v.get<std::string>();
}

bool get_bool(const json& obj, const char* key, bool fallback, const fs::path& file,
              const std::string& path) {
  const json* v = find_key(obj, key);
  if (v == nullptr || v->is_null()) return fallback;
  if (!v->is_boolean()) fail(file, path + "." + key, "expected true or false, got " + short_dump(*v));
  return v->get<bool>();
}

// GPT-2's reversible byte -> printable code point map (bytes_to_unicode): printable Latin-1
// bytes map to themselves, the other 68 to U+0100.. in byte order.
std::array<char32_t, 256> make_byte_alphabet() {
  std::array<char32_t, 256> map{};
  char32_t next = 256;
  for (int b = 0; b < 256; ++b) {
    const bool printable = (b >= '!' && b <= '~') || (b >= 0xA1 && b <= 0xAC) || (b >= 0xAE && b <= 0xFF);
    map[b] = printable ? static_cast<char32_t>(b) : next++;
  }
  return map;
}

struct AddedToken {
  std::string content;  // as matched (normalized with the tokenizer's normalizer when `normalized`)
  int32_t id = 0;
  bool lstrip = false;
  bool rstrip = false;
  bool normalized = false;
};

struct PreStep {
  enum class Kind { kSplit, kDigits } kind;
  SplitPattern pattern = SplitPattern::kGpt2;
  bool individual_digits = false;
};

struct Segment {
  int32_t id = -1;  // >= 0: an added token
  std::string text;
};

uint64_t pair_key(int32_t a, int32_t b) {
  return (static_cast<uint64_t>(static_cast<uint32_t>(a)) << 32) | static_cast<uint32_t>(b);
}

}  // namespace

struct ByteLevelBpeTokenizer::Impl {
  fs::path file;
  std::optional<fs::path> config_file;
  std::unordered_map<std::string, int32_t> vocab;
  std::unordered_map<std::string, int32_t> added_by_content;
  std::vector<std::string> tokens;  // by id; empty + !known[id] for unused ids
  std::vector<bool> known;
  struct Merge {
    int32_t rank;
    int32_t id;
  };
  std::unordered_map<uint64_t, Merge> merges;
  std::array<int32_t, 256> byte_id{};               // vocab id of each byte's character, -1 if absent
  std::array<std::string, 256> byte_token;          // UTF-8 of each byte's character
  std::unordered_map<char32_t, uint8_t> char_byte;  // inverse of the byte alphabet
  std::vector<AddedToken> added;
  bool nfc = false;
  std::vector<PreStep> steps;
  bool byte_level_regex = true;
  bool add_prefix_space = false;
  bool ignore_merges = false;
  std::optional<int32_t> unk_id;
  std::optional<int64_t> bos, eos, pad;

  void parse(const json& root);
  void parse_model(const json& model);
  void parse_normalizer(const json& normalizer, const std::string& key);
  void parse_pre_tokenizer(const json& pre, const std::string& key, bool top);
  void parse_added(const json& list);
  std::optional<int64_t> special(const std::optional<std::string>& option, const char* key,
                                 const json* config) const;

  std::vector<Segment> split_added(std::string_view text, bool normalized_pass) const;
  void encode_piece(const std::string& bytes, std::vector<int64_t>* out) const;
  void encode_text(std::string_view text, std::vector<int64_t>* out) const;
};

void ByteLevelBpeTokenizer::Impl::parse(const json& root) {
  if (!root.is_object()) fail(file, "<root>", "expected a JSON object, got " + short_dump(root));
  parse_model(require(root, "model", file, ""));
  if (const json* n = find_key(root, "normalizer"); n != nullptr && !n->is_null())
    parse_normalizer(*n, "normalizer");
  const json& pre = require(root, "pre_tokenizer", file, "");
  if (pre.is_null())
    fail(file, "pre_tokenizer", "a byte-level BPE needs a ByteLevel pre-tokenizer, got null");
  parse_pre_tokenizer(pre, "pre_tokenizer", true);
  const json& dec = require(root, "decoder", file, "");
  if (!dec.is_object() || get_string(dec, "type", file, "decoder") != "ByteLevel") {
    fail(file, "decoder", "only the ByteLevel decoder is supported, got " + short_dump(dec));
  }
  if (const json* t = find_key(root, "truncation"); t != nullptr && !t->is_null()) {
    fail(file, "truncation",
         "truncation is not supported (the Tokenize transform truncates); set it to null");
  }
  if (const json* a = find_key(root, "added_tokens"); a != nullptr && !a->is_null()) parse_added(*a);
}

void ByteLevelBpeTokenizer::Impl::parse_model(const json& model) {
  const std::string type = get_string(model, "type", file, "model");
  if (type != "BPE") fail(file, "model.type", fmt::format("expected \"BPE\", got \"{}\"", type));
  if (const json* d = find_key(model, "dropout"); d != nullptr && !d->is_null()) {
    if (!d->is_number() || d->get<double>() != 0.0) {
      fail(file, "model.dropout",
           "BPE dropout is not supported (encoding would not be deterministic), got " + short_dump(*d));
    }
  }
  for (const char* key : {"continuing_subword_prefix", "end_of_word_suffix"}) {
    if (const json* v = find_key(model, key); v != nullptr && !v->is_null()) {
      if (!v->is_string() || !v->get<std::string>().empty()) {
        fail(file, std::string("model.") + key, "not supported by byte-level BPE, got " + short_dump(*v));
      }
    }
  }
  if (get_bool(model, "byte_fallback", false, file, "model")) {
    fail(file, "model.byte_fallback", "byte_fallback is not supported (byte-level BPE needs none)");
  }
  ignore_merges = get_bool(model, "ignore_merges", false, file, "model");

  const json& v = require(model, "vocab", file, "model");
  if (!v.is_object()) fail(file, "model.vocab", "expected an object {token: id}, got " + short_dump(v));
  int64_t max_id = -1;
  vocab.reserve(v.size());
  for (const auto& [token, id] : v.items()) {
    if (!id.is_number_integer() || id.get<int64_t>() < 0 || id.get<int64_t>() > INT32_MAX) {
      fail(file, "model.vocab." + token, "expected a non-negative integer id, got " + short_dump(id));
    }
    vocab.emplace(token, static_cast<int32_t>(id.get<int64_t>()));
    max_id = std::max(max_id, id.get<int64_t>());
  }
  tokens.assign(static_cast<size_t>(max_id + 1), std::string());
  known.assign(static_cast<size_t>(max_id + 1), false);
  for (const auto& [token, id] : vocab) {
    if (known[id]) {
      fail(file, "model.vocab",
           fmt::format("id {} is used by both \"{}\" and \"{}\"", id, tokens[id], token));
    }
    tokens[id] = token;
    known[id] = true;
  }

  const std::array<char32_t, 256> alphabet = make_byte_alphabet();
  for (int b = 0; b < 256; ++b) {
    std::string s;
    unicode::append_utf8(alphabet[b], &s);
    byte_token[b] = s;
    auto it = vocab.find(s);
    byte_id[b] = it == vocab.end() ? -1 : it->second;
    char_byte.emplace(alphabet[b], static_cast<uint8_t>(b));
  }

  if (const json* u = find_key(model, "unk_token"); u != nullptr && !u->is_null()) {
    if (!u->is_string()) fail(file, "model.unk_token", "expected a string or null, got " + short_dump(*u));
    auto it = vocab.find(u->get<std::string>());
    if (it == vocab.end())
      fail(file, "model.unk_token", "\"" + u->get<std::string>() + "\" is not in model.vocab");
    unk_id = it->second;
  }

  const json& m = require(model, "merges", file, "model");
  if (!m.is_array()) fail(file, "model.merges", "expected a list, got " + short_dump(m));
  merges.reserve(m.size());
  for (size_t i = 0; i < m.size(); ++i) {
    const std::string key = fmt::format("model.merges[{}]", i);
    const json& entry = m[i];
    std::string a, b;
    if (entry.is_string()) {
      const std::string s = entry.get<std::string>();
      const size_t sp = s.find(' ');
      if (sp == std::string::npos || s.find(' ', sp + 1) != std::string::npos) {
        fail(file, key, "expected \"left right\" (one space), got " + short_dump(entry));
      }
      a = s.substr(0, sp);
      b = s.substr(sp + 1);
    } else if (entry.is_array() && entry.size() == 2 && entry[0].is_string() && entry[1].is_string()) {
      a = entry[0].get<std::string>();
      b = entry[1].get<std::string>();
    } else {
      fail(file, key, "expected \"left right\" or [left, right], got " + short_dump(entry));
    }
    auto ia = vocab.find(a);
    auto ib = vocab.find(b);
    auto im = vocab.find(a + b);
    if (ia == vocab.end()) fail(file, key, "\"" + a + "\" is not in model.vocab");
    if (ib == vocab.end()) fail(file, key, "\"" + b + "\" is not in model.vocab");
    if (im == vocab.end()) fail(file, key, "the merged token \"" + a + b + "\" is not in model.vocab");
    // A repeated pair keeps its first (lowest) rank.
    merges.emplace(pair_key(ia->second, ib->second), Merge{static_cast<int32_t>(i), im->second});
  }
}

void ByteLevelBpeTokenizer::Impl::parse_normalizer(const json& n, const std::string& key) {
  const std::string type = get_string(n, "type", file, key);
  if (type == "NFC") {
    nfc = true;
  } else if (type == "Sequence") {
    const json& list = require(n, "normalizers", file, key);
    if (!list.is_array()) fail(file, key + ".normalizers", "expected a list, got " + short_dump(list));
    for (size_t i = 0; i < list.size(); ++i)
      parse_normalizer(list[i], fmt::format("{}.normalizers[{}]", key, i));
  } else {
    fail(file, key + ".type",
         fmt::format("unsupported normalizer \"{}\" (supported: null, NFC, Sequence)", type));
  }
}

void ByteLevelBpeTokenizer::Impl::parse_pre_tokenizer(const json& pre, const std::string& key, bool top) {
  const std::string type = get_string(pre, "type", file, key);
  if (type == "Sequence" && top) {
    const json& list = require(pre, "pretokenizers", file, key);
    if (!list.is_array() || list.empty()) {
      fail(file, key + ".pretokenizers", "expected a non-empty list, got " + short_dump(list));
    }
    for (size_t i = 0; i < list.size(); ++i) {
      const std::string item_key = fmt::format("{}.pretokenizers[{}]", key, i);
      const bool last = i + 1 == list.size();
      const std::string item_type = get_string(list[i], "type", file, item_key);
      if ((item_type == "ByteLevel") != last) {
        fail(file, item_key, "ByteLevel must be the last pre-tokenizer of the Sequence (and appear once)");
      }
      parse_pre_tokenizer(list[i], item_key, false);
    }
    return;
  }
  if (type == "ByteLevel") {
    add_prefix_space = get_bool(pre, "add_prefix_space", false, file, key);
    byte_level_regex = get_bool(pre, "use_regex", true, file, key);
    return;
  }
  if (top) fail(file, key, "expected ByteLevel or a Sequence ending with ByteLevel, got " + short_dump(pre));
  if (type == "Split") {
    const json& pattern = require(pre, "pattern", file, key);
    const json* regex = find_key(pattern, "Regex");
    if (regex == nullptr || !regex->is_string()) {
      fail(file, key + ".pattern", "expected {\"Regex\": ...}, got " + short_dump(pattern));
    }
    const auto known_pattern = split_pattern_from_regex(regex->get<std::string>());
    if (!known_pattern) {
      fail(file, key + ".pattern.Regex",
           "unsupported regex " + short_dump(*regex) +
               " (implemented: the GPT-2, Qwen2 and Llama 3 patterns, see pretokenizer.h)");
    }
    const std::string behavior = get_string(pre, "behavior", file, key);
    if (behavior != "Isolated") {
      fail(file, key + ".behavior", fmt::format("only \"Isolated\" is supported, got \"{}\"", behavior));
    }
    if (get_bool(pre, "invert", false, file, key))
      fail(file, key + ".invert", "invert: true is not supported");
    steps.push_back({PreStep::Kind::kSplit, *known_pattern, false});
    return;
  }
  if (type == "Digits") {
    steps.push_back(
        {PreStep::Kind::kDigits, SplitPattern::kGpt2, get_bool(pre, "individual_digits", false, file, key)});
    return;
  }
  fail(file, key + ".type",
       fmt::format("unsupported pre-tokenizer \"{}\" (supported: ByteLevel, Split, Digits, Sequence)", type));
}

void ByteLevelBpeTokenizer::Impl::parse_added(const json& list) {
  if (!list.is_array()) fail(file, "added_tokens", "expected a list, got " + short_dump(list));
  for (size_t i = 0; i < list.size(); ++i) {
    const std::string key = fmt::format("added_tokens[{}]", i);
    const json& t = list[i];
    const json& id = require(t, "id", file, key);
    if (!id.is_number_integer() || id.get<int64_t>() < 0 || id.get<int64_t>() > INT32_MAX) {
      fail(file, key + ".id", "expected a non-negative integer, got " + short_dump(id));
    }
    AddedToken token;
    token.id = static_cast<int32_t>(id.get<int64_t>());
    token.content = get_string(t, "content", file, key);
    if (token.content.empty()) fail(file, key + ".content", "must not be empty");
    if (get_bool(t, "single_word", false, file, key)) {
      fail(file, key + ".single_word", "single_word: true is not supported");
    }
    token.lstrip = get_bool(t, "lstrip", false, file, key);
    token.rstrip = get_bool(t, "rstrip", false, file, key);
    // HF's default for `normalized` is !special.
    token.normalized = get_bool(t, "normalized", !get_bool(t, "special", false, file, key), file, key);
    if (static_cast<size_t>(token.id) >= tokens.size()) {
      tokens.resize(token.id + 1);
      known.resize(token.id + 1, false);
    }
    tokens[token.id] = token.content;  // the added vocabulary wins over the model's for decoding
    known[token.id] = true;
    added_by_content[token.content] = token.id;
    if (token.normalized && nfc) {
      token.content = unicode::encode_utf8(unicode::nfc(unicode::decode_utf8(token.content)));
    }
    added.push_back(std::move(token));
  }
  // Longest first, so the first match at a position is the leftmost-longest one.
  std::stable_sort(added.begin(), added.end(), [](const AddedToken& a, const AddedToken& b) {
    return a.content.size() > b.content.size();
  });
}

std::optional<int64_t> ByteLevelBpeTokenizer::Impl::special(const std::optional<std::string>& option,
                                                            const char* key, const json* config) const {
  std::optional<std::string> token = option;
  if (!token && config != nullptr) {
    const json* v = find_key(*config, key);
    if (v != nullptr && v->is_object()) v = find_key(*v, "content");
    if (v != nullptr && v->is_string()) token = v->get<std::string>();
  }
  if (!token) return std::nullopt;
  auto a = added_by_content.find(*token);
  if (a != added_by_content.end()) return a->second;
  auto it = vocab.find(*token);
  if (it != vocab.end()) return it->second;
  if (option) {
    throw ConfigError(fmt::format("{}: \"{}\" is not a token of {}", key, *token, file.string()));
  }
  fail(*config_file, key, fmt::format("\"{}\" is not a token of {}", *token, file.string()));
}

std::vector<Segment> ByteLevelBpeTokenizer::Impl::split_added(std::string_view text,
                                                              bool normalized_pass) const {
  std::vector<Segment> out;
  size_t start = 0;  // first byte not yet emitted
  size_t i = 0;
  auto emit_text = [&](size_t end) {
    if (end > start) out.push_back({-1, std::string(text.substr(start, end - start))});
  };
  while (i < text.size()) {
    const AddedToken* hit = nullptr;
    for (const AddedToken& t : added) {
      if (t.normalized != normalized_pass) continue;
      if (text.compare(i, t.content.size(), t.content) == 0) {
        hit = &t;
        break;
      }
    }
    if (hit == nullptr) {
      ++i;
      continue;
    }
    size_t begin = i;
    size_t end = i + hit->content.size();
    // lstrip / rstrip: the token swallows the whitespace next to it (decode does not restore it).
    if (hit->lstrip) {
      while (begin > start) {
        size_t b = begin - 1;
        while (b > start && (static_cast<unsigned char>(text[b]) & 0xC0) == 0x80) --b;
        if (!unicode::is_whitespace(unicode::decode_utf8(text.substr(b, begin - b))[0])) break;
        begin = b;
      }
    }
    if (hit->rstrip) {
      while (end < text.size()) {
        size_t e = end + 1;
        while (e < text.size() && (static_cast<unsigned char>(text[e]) & 0xC0) == 0x80) ++e;
        if (!unicode::is_whitespace(unicode::decode_utf8(text.substr(end, e - end))[0])) break;
        end = e;
      }
    }
    emit_text(begin);
    out.push_back({hit->id, {}});
    start = i = end;
  }
  emit_text(text.size());
  return out;
}

void ByteLevelBpeTokenizer::Impl::encode_piece(const std::string& bytes, std::vector<int64_t>* out) const {
  if (ignore_merges) {
    std::string mapped;
    for (unsigned char b : bytes) mapped += byte_token[b];
    auto it = vocab.find(mapped);
    if (it != vocab.end()) {
      out->push_back(it->second);
      return;
    }
  }
  // Symbols in a doubly linked list; merges from a min-heap of (rank, position), stale entries
  // skipped. Equivalent to "merge the lowest-rank adjacent pair, leftmost first" in O(n log n).
  struct Symbol {
    int32_t id;
    int32_t prev, next;
  };
  std::vector<Symbol> sym;
  sym.reserve(bytes.size());
  for (unsigned char b : bytes) {
    int32_t id = byte_id[b];
    if (id < 0) {
      if (!unk_id) continue;  // HF drops characters it cannot map when there is no unk_token
      id = *unk_id;
    }
    const auto n = static_cast<int32_t>(sym.size());
    sym.push_back({id, n - 1, n + 1});
  }
  if (sym.empty()) return;
  sym.back().next = -1;
  struct Candidate {
    int32_t rank, pos, id;
    bool operator>(const Candidate& o) const { return rank != o.rank ? rank > o.rank : pos > o.pos; }
  };
  std::priority_queue<Candidate, std::vector<Candidate>, std::greater<>> queue;
  auto push = [&](int32_t pos) {
    if (pos < 0 || sym[pos].next < 0) return;
    const int32_t next = sym[pos].next;
    auto it = merges.find(pair_key(sym[pos].id, sym[next].id));
    if (it != merges.end()) queue.push({it->second.rank, pos, it->second.id});
  };
  for (int32_t p = 0; p + 1 < static_cast<int32_t>(sym.size()); ++p) push(p);
  while (!queue.empty()) {
    const Candidate c = queue.top();
    queue.pop();
    Symbol& left = sym[c.pos];
    if (left.id < 0 || left.next < 0) continue;  // removed, or nothing to its right any more
    Symbol& right = sym[left.next];
    auto it = merges.find(pair_key(left.id, right.id));
    if (it == merges.end() || it->second.id != c.id) continue;  // the pair changed since it was queued
    left.id = c.id;
    right.id = -1;
    left.next = right.next;
    if (left.next >= 0) sym[left.next].prev = c.pos;
    if (left.prev >= 0) push(left.prev);
    push(c.pos);
  }
  for (int32_t p = 0; p >= 0; p = sym[p].next) out->push_back(sym[p].id);
}

void ByteLevelBpeTokenizer::Impl::encode_text(std::string_view text, std::vector<int64_t>* out) const {
  std::vector<std::u32string> pieces{unicode::decode_utf8(text)};
  for (const PreStep& step : steps) {
    std::vector<std::u32string> next;
    for (const std::u32string& p : pieces) {
      auto parts = step.kind == PreStep::Kind::kSplit ? split_by_pattern(p, step.pattern)
                                                      : split_digits(p, step.individual_digits);
      for (auto& part : parts) next.push_back(std::move(part));
    }
    pieces = std::move(next);
  }
  for (std::u32string& p : pieces) {
    if (p.empty()) continue;
    // ByteLevel's add_prefix_space applies to every piece the earlier steps produced.
    if (add_prefix_space && p[0] != U' ') p.insert(p.begin(), U' ');
    if (byte_level_regex) {
      for (const std::u32string& part : split_by_pattern(p, SplitPattern::kGpt2)) {
        encode_piece(unicode::encode_utf8(part), out);
      }
    } else {
      encode_piece(unicode::encode_utf8(p), out);
    }
  }
}

ByteLevelBpeTokenizer::ByteLevelBpeTokenizer(Options options, const BuildContext&)
    : ByteLevelBpeTokenizer(std::move(options)) {}

ByteLevelBpeTokenizer::ByteLevelBpeTokenizer(Options options) {
  auto impl = std::make_unique<Impl>();
  fs::path path = options.tokenizer_path;
  if (fs::is_directory(path)) path /= "tokenizer.json";
  if (!fs::exists(path)) throw IoError(fmt::format("{}: no such file (tokenizer_path)", path.string()));
  impl->file = path;
  impl->parse(read_json(path));
  json config;
  const fs::path config_path = path.parent_path() / "tokenizer_config.json";
  if (fs::exists(config_path)) {
    impl->config_file = config_path;
    config = read_json(config_path);
  }
  const json* cfg = impl->config_file ? &config : nullptr;
  impl->bos = impl->special(options.bos_token, "bos_token", cfg);
  impl->eos = impl->special(options.eos_token, "eos_token", cfg);
  impl->pad = impl->special(options.pad_token, "pad_token", cfg);
  impl_ = std::move(impl);
}

ByteLevelBpeTokenizer::~ByteLevelBpeTokenizer() = default;

std::vector<int64_t> ByteLevelBpeTokenizer::encode(std::string_view text, bool add_bos, bool add_eos) const {
  const Impl& m = *impl_;
  if (add_bos && !m.bos)
    throw InvalidArgument(m.file.string() + ": add_bos requested but no bos_token is set");
  if (add_eos && !m.eos)
    throw InvalidArgument(m.file.string() + ": add_eos requested but no eos_token is set");
  unicode::decode_utf8(text);  // validates once, so added-token matching sees whole characters
  std::vector<int64_t> ids;
  ids.reserve(text.size() / 3 + 2);
  if (add_bos) ids.push_back(*m.bos);
  for (const Segment& raw : m.split_added(text, false)) {
    if (raw.id >= 0) {
      ids.push_back(raw.id);
      continue;
    }
    const std::string normalized =
        m.nfc ? unicode::encode_utf8(unicode::nfc(unicode::decode_utf8(raw.text))) : raw.text;
    for (const Segment& seg : m.split_added(normalized, true)) {
      if (seg.id >= 0) {
        ids.push_back(seg.id);
      } else {
        m.encode_text(seg.text, &ids);
      }
    }
  }
  if (add_eos) ids.push_back(*m.eos);
  return ids;
}

std::string ByteLevelBpeTokenizer::decode(std::span<const int64_t> ids) const {
  const Impl& m = *impl_;
  std::string bytes;
  for (int64_t id : ids) {
    const std::string& token = id_to_token(id);
    // Map each character back to its byte; a token with any character outside the byte alphabet
    // (an added token such as "<|im start|>" with a space) is taken verbatim, as HF does.
    std::string mapped;
    bool all_mapped = true;
    for (char32_t c : unicode::decode_utf8(token)) {
      auto it = m.char_byte.find(c);
      if (it == m.char_byte.end()) {
        all_mapped = false;
        break;
      }
      mapped.push_back(static_cast<char>(it->second));
    }
    bytes += all_mapped ? mapped : token;
  }
  return unicode::utf8_lossy(bytes);
}

const std::string& ByteLevelBpeTokenizer::id_to_token(int64_t id) const {
  const Impl& m = *impl_;
  if (id < 0 || id >= static_cast<int64_t>(m.tokens.size()) || !m.known[id]) {
    throw InvalidArgument(
        fmt::format("{}: unknown token id {} (vocab_size {})", m.file.string(), id, m.tokens.size()));
  }
  return m.tokens[id];
}

std::optional<int64_t> ByteLevelBpeTokenizer::token_to_id(std::string_view token) const {
  const Impl& m = *impl_;
  const std::string key(token);
  if (auto a = m.added_by_content.find(key); a != m.added_by_content.end()) return a->second;
  if (auto it = m.vocab.find(key); it != m.vocab.end()) return it->second;
  return std::nullopt;
}

int64_t ByteLevelBpeTokenizer::vocab_size() const { return static_cast<int64_t>(impl_->tokens.size()); }
std::optional<int64_t> ByteLevelBpeTokenizer::bos_id() const { return impl_->bos; }
std::optional<int64_t> ByteLevelBpeTokenizer::eos_id() const { return impl_->eos; }
std::optional<int64_t> ByteLevelBpeTokenizer::pad_id() const { return impl_->pad; }

std::vector<fs::path> ByteLevelBpeTokenizer::asset_files() const {
  std::vector<fs::path> files{impl_->file};
  if (impl_->config_file) files.push_back(*impl_->config_file);
  return files;
}

}  // namespace fluxvla::data
