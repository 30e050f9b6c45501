#include "fluxvla/io/parquet/reader.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

#include "fluxvla/core/error.h"
#include "fluxvla/core/text.h"
#include "fluxvla/io/parquet/compression.h"
#include "fluxvla/io/parquet/encoding.h"

namespace fluxvla::io::parquet {
namespace {

constexpr char kMagic[4] = {'P', 'A', 'R', '1'};
constexpr int64_t kMaxFooterBytes = int64_t{1} << 30;

struct Dictionary {
  bool present = false;
  size_t count = 0;
  std::vector<uint8_t> fixed;
  ByteArrays bytes;
};

size_t count_equal(const std::vector<int16_t>& levels, size_t from, int16_t value) {
  return static_cast<size_t>(
      std::count(levels.begin() + static_cast<std::ptrdiff_t>(from), levels.end(), value));
}

void decode_levels_rle(const uint8_t* data, size_t size, size_t n, int16_t max_level,
                       std::vector<int16_t>* out, const std::string& context) {
  const int width = bit_width_for(static_cast<uint64_t>(max_level));
  const size_t start = out->size();
  out->resize(start + n);
  int16_t* levels = out->data() + start;
  RleDecoder decoder(data, size, width, &context);
  decoder.decode(levels, n);
  int16_t highest = 0;
  for (size_t i = 0; i < n; ++i) highest = std::max(highest, levels[i]);
  if (highest > max_level) {
    throw FormatError(fmt::format("{}: level {} exceeds the maximum {}", context, highest, max_level));
  }
}

// v1 levels: 4-byte little-endian length, then RLE data. Returns bytes consumed.
size_t decode_levels_v1(const uint8_t* data, size_t size, size_t n, int16_t max_level, Encoding encoding,
                        std::vector<int16_t>* out, const std::string& context) {
  if (encoding != Encoding::kRle) {
    throw FormatError(
        fmt::format("{}: level encoding {} is not supported (RLE only)", context, to_string(encoding)));
  }
  if (size < 4) throw FormatError(context + ": truncated level length");
  uint32_t length;
  std::memcpy(&length, data, 4);
  if (length > size - 4) {
    throw FormatError(
        fmt::format("{}: level data length {} exceeds the {} bytes left", context, length, size - 4));
  }
  decode_levels_rle(data + 4, length, n, max_level, out, context);
  return 4 + length;
}

void gather_dictionary(const uint8_t* data, size_t size, size_t n, const LeafColumn& leaf,
                       const Dictionary& dict, std::vector<uint8_t>* fixed, ByteArrays* bytes,
                       const std::string& context) {
  if (!dict.present) throw FormatError(context + ": dictionary-encoded page without a dictionary page");
  if (n == 0) return;
  if (size < 1) throw FormatError(context + ": truncated dictionary indices");
  const int width = data[0];
  if (width > 32) throw FormatError(fmt::format("{}: dictionary index bit width {} > 32", context, width));
  std::vector<uint32_t> indices(n);
  RleDecoder decoder(data + 1, size - 1, width, &context);
  decoder.decode(indices.data(), n);
  for (size_t i = 0; i < n; ++i) {
    if (indices[i] >= dict.count) {
      throw FormatError(fmt::format("{}: dictionary index {} out of range (dictionary has {} entries)",
                                    context, indices[i], dict.count));
    }
  }
  if (leaf.kind == LeafKind::kByteArray) {
    for (size_t i = 0; i < n; ++i) {
      const std::string_view v = dict.bytes.at(indices[i]);
      bytes->append(v.data(), v.size());
    }
    return;
  }
  const size_t w = leaf.physical_width;
  const size_t start = fixed->size();
  fixed->resize(start + n * w);
  uint8_t* out = fixed->data() + start;
  const uint8_t* src = dict.fixed.data();
  if (w == 4) {
    for (size_t i = 0; i < n; ++i) std::memcpy(out + 4 * i, src + 4 * static_cast<size_t>(indices[i]), 4);
  } else if (w == 8) {
    for (size_t i = 0; i < n; ++i) std::memcpy(out + 8 * i, src + 8 * static_cast<size_t>(indices[i]), 8);
  } else {
    for (size_t i = 0; i < n; ++i) std::memcpy(out + w * i, src + w * static_cast<size_t>(indices[i]), w);
  }
}

// Decodes n non-null values of `leaf` in `encoding`.
void decode_values(Encoding encoding, const uint8_t* data, size_t size, size_t n, const LeafColumn& leaf,
                   const Dictionary& dict, std::vector<uint8_t>* fixed, ByteArrays* bytes,
                   const std::string& context) {
  const PhysicalType type = leaf.physical_type;
  const bool fixed_width_bytes = type == PhysicalType::kFixedLenByteArray || type == PhysicalType::kInt96;
  auto unsupported = [&]() {
    throw FormatError(fmt::format("{}: encoding {} is not valid for {} values", context, to_string(encoding),
                                  to_string(type)));
  };
  switch (encoding) {
    case Encoding::kPlain:
      if (leaf.kind == LeafKind::kBoolean) {
        decode_plain_bool(data, size, n, fixed, context);
      } else if (type == PhysicalType::kByteArray) {
        decode_plain_byte_array(data, size, n, bytes, context);
      } else if (leaf.kind == LeafKind::kByteArray && fixed_width_bytes) {
        const size_t w = leaf.physical_width;
        if (n > size / w)
          throw FormatError(fmt::format("{}: PLAIN data too short for {} values of {} bytes", context, n, w));
        for (size_t i = 0; i < n; ++i) bytes->append(data + i * w, w);
      } else {
        decode_plain_fixed(data, size, n, leaf.physical_width, fixed, context);
      }
      return;
    case Encoding::kPlainDictionary:
    case Encoding::kRleDictionary:
      gather_dictionary(data, size, n, leaf, dict, fixed, bytes, context);
      return;
    case Encoding::kRle: {
      if (leaf.kind != LeafKind::kBoolean) unsupported();
      if (size < 4) throw FormatError(context + ": truncated RLE boolean length");
      uint32_t length;
      std::memcpy(&length, data, 4);
      if (length > size - 4) throw FormatError(context + ": RLE boolean length exceeds the page");
      std::vector<uint32_t> tmp(n);
      RleDecoder decoder(data + 4, length, 1, &context);
      decoder.decode(tmp.data(), n);
      for (uint32_t v : tmp) fixed->push_back(static_cast<uint8_t>(v));
      return;
    }
    case Encoding::kDeltaBinaryPacked:
      if (type != PhysicalType::kInt32 && type != PhysicalType::kInt64) unsupported();
      decode_delta_binary_packed(data, size, n, leaf.physical_width, fixed, context);
      return;
    case Encoding::kDeltaLengthByteArray:
      if (type != PhysicalType::kByteArray) unsupported();
      decode_delta_length_byte_array(data, size, n, bytes, context);
      return;
    case Encoding::kDeltaByteArray:
      if (type != PhysicalType::kByteArray && type != PhysicalType::kFixedLenByteArray) unsupported();
      if (leaf.kind == LeafKind::kByteArray) {
        decode_delta_byte_array(data, size, n, bytes, context);
      } else {  // FLOAT16 stored as FIXED_LEN_BYTE_ARRAY(2)
        ByteArrays tmp;
        decode_delta_byte_array(data, size, n, &tmp, context);
        for (size_t i = 0; i < n; ++i) {
          if (tmp.at(i).size() != leaf.physical_width)
            throw FormatError(context + ": DELTA_BYTE_ARRAY value of wrong width");
          fixed->insert(fixed->end(), tmp.at(i).begin(), tmp.at(i).end());
        }
      }
      return;
    case Encoding::kByteStreamSplit:
      if (leaf.kind == LeafKind::kBoolean || type == PhysicalType::kByteArray) unsupported();
      if (leaf.kind == LeafKind::kByteArray) {
        std::vector<uint8_t> tmp;
        decode_byte_stream_split(data, size, n, leaf.physical_width, &tmp, context);
        for (size_t i = 0; i < n; ++i)
          bytes->append(tmp.data() + i * leaf.physical_width, leaf.physical_width);
      } else {
        decode_byte_stream_split(data, size, n, leaf.physical_width, fixed, context);
      }
      return;
    default:
      throw FormatError(fmt::format("{}: value encoding {} is not supported", context, to_string(encoding)));
  }
}

// Converts dense physical values to the output dtype, scattering them into value slots.
Array materialize_fixed(const LeafColumn& leaf, const std::vector<uint8_t>& dense,
                        const std::vector<uint8_t>& valid, size_t num_slots, bool all_valid) {
  Array out = Array::zeros(leaf.dtype, {static_cast<int64_t>(num_slots)});
  const size_t in_w = leaf.physical_width;
  const size_t out_w = dtype_size(leaf.dtype);
  uint8_t* dst = static_cast<uint8_t*>(out.raw_mutable());
  if (in_w == out_w) {
    if (all_valid) {
      if (!dense.empty()) std::memcpy(dst, dense.data(), dense.size());
      return out;
    }
    size_t k = 0;
    for (size_t s = 0; s < num_slots; ++s) {
      if (valid[s]) std::memcpy(dst + s * out_w, dense.data() + (k++) * in_w, in_w);
    }
    return out;
  }
  // INT32 physical narrowed (int8 / int16 / uint8) or widened (uint32 -> int64).
  size_t k = 0;
  for (size_t s = 0; s < num_slots; ++s) {
    if (!all_valid && !valid[s]) continue;
    int32_t v;
    std::memcpy(&v, dense.data() + (k++) * 4, 4);
    switch (leaf.dtype) {
      case DType::kInt8: reinterpret_cast<int8_t*>(dst)[s] = static_cast<int8_t>(v); break;
      case DType::kUInt8: dst[s] = static_cast<uint8_t>(v); break;
      case DType::kInt16: reinterpret_cast<int16_t*>(dst)[s] = static_cast<int16_t>(v); break;
      case DType::kInt64:
        reinterpret_cast<int64_t*>(dst)[s] = static_cast<int64_t>(static_cast<uint32_t>(v));
        break;
      default: reinterpret_cast<int32_t*>(dst)[s] = v; break;
    }
  }
  return out;
}

Array vector_to_array(const std::vector<int64_t>& v) {
  return Array::from_vector<int64_t>(v, {static_cast<int64_t>(v.size())});
}

std::optional<Array> mask_if_needed(const std::vector<uint8_t>& valid) {
  for (uint8_t v : valid) {
    if (!v) {
      Array out = Array::zeros(DType::kBool, {static_cast<int64_t>(valid.size())});
      std::memcpy(out.raw_mutable(), valid.data(), valid.size());
      return out;
    }
  }
  return std::nullopt;
}

// Offset of a column chunk's first page: its dictionary page when one is recorded before the
// data pages (writers that have none store no offset, or 0), else its first data page.
int64_t chunk_start(const ColumnMetaData& meta) {
  int64_t start = meta.data_page_offset;
  if (meta.dictionary_page_offset && *meta.dictionary_page_offset > 0 &&
      *meta.dictionary_page_offset < start) {
    start = *meta.dictionary_page_offset;
  }
  return start;
}

// One page of a column chunk: its parsed header and its (still compressed) body.
struct Page {
  PageHeader header;
  const uint8_t* body = nullptr;
  size_t body_size = 0;
};

}  // namespace

struct ParquetReader::RawColumn {
  std::vector<int16_t> def, rep;
  std::vector<uint8_t> fixed;
  ByteArrays bytes;
  int64_t num_levels = 0;
  int64_t num_values = 0;
};

std::unique_ptr<ParquetReader> ParquetReader::open(const std::string& path) {
  std::unique_ptr<ParquetReader> r(new ParquetReader());
  r->path_ = path;
  r->fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (r->fd_ < 0) throw IoError(fmt::format("{}: cannot open: {}", path, std::strerror(errno)));
  struct stat st {};
  if (fstat(r->fd_, &st) != 0) throw IoError(fmt::format("{}: fstat failed: {}", path, std::strerror(errno)));
  r->file_size_ = st.st_size;
  if (r->file_size_ < 12) {
    throw FormatError(
        fmt::format("{}: not a Parquet file ({} bytes; needs at least 12)", path, r->file_size_));
  }
  const std::vector<uint8_t> head = r->read_range(0, 4, "header magic");
  if (std::memcmp(head.data(), kMagic, 4) != 0)
    throw FormatError(path + ": not a Parquet file (no PAR1 magic at the start)");
  const std::vector<uint8_t> tail = r->read_range(r->file_size_ - 8, 8, "footer");
  if (std::memcmp(tail.data() + 4, kMagic, 4) != 0) {
    throw FormatError(path + ": no PAR1 magic at the end: the file is truncated or was never finalized");
  }
  uint32_t footer_length;
  std::memcpy(&footer_length, tail.data(), 4);
  if (footer_length == 0 || footer_length > r->file_size_ - 12 || footer_length > kMaxFooterBytes) {
    throw FormatError(fmt::format("{}: footer length {} is impossible for a {}-byte file", path,
                                  footer_length, r->file_size_));
  }
  const std::vector<uint8_t> footer =
      r->read_range(r->file_size_ - 8 - footer_length, footer_length, "footer");
  r->metadata_ = parse_file_metadata(footer.data(), footer.size(), path + ": footer");
  r->schema_ = Schema::build(r->metadata_.schema, path + ": schema");
  const size_t leaves = r->schema_.leaves().size();
  int64_t rows = 0;
  for (size_t g = 0; g < r->metadata_.row_groups.size(); ++g) {
    const RowGroup& rg = r->metadata_.row_groups[g];
    if (rg.columns.size() != leaves) {
      throw FormatError(fmt::format("{}: row group {} has {} column chunks, the schema has {} columns", path,
                                    g, rg.columns.size(), leaves));
    }
    if (rg.num_rows < 0) throw FormatError(fmt::format("{}: row group {} has negative num_rows", path, g));
    rows += rg.num_rows;
    for (size_t c = 0; c < leaves; ++c) {
      const ColumnChunk& chunk = rg.columns[c];
      const std::string& name = r->schema_.leaves()[c].name;
      if (chunk.file_path) {
        throw FormatError(
            fmt::format("{}: column '{}' row group {} lives in external file '{}' (unsupported)", path, name,
                        g, *chunk.file_path));
      }
      if (!chunk.meta_data) {
        throw FormatError(fmt::format("{}: column '{}' row group {} has no metadata", path, name, g));
      }
      if (chunk.meta_data->type != r->schema_.leaves()[c].physical_type) {
        throw FormatError(fmt::format("{}: column '{}' row group {}: chunk type {} != schema type {}", path,
                                      name, g, to_string(chunk.meta_data->type),
                                      to_string(r->schema_.leaves()[c].physical_type)));
      }
    }
  }
  if (rows != r->metadata_.num_rows) {
    throw FormatError(
        fmt::format("{}: row groups hold {} rows, the footer says {}", path, rows, r->metadata_.num_rows));
  }
  return r;
}

ParquetReader::~ParquetReader() {
  if (fd_ >= 0) ::close(fd_);
}

std::vector<uint8_t> ParquetReader::read_range(int64_t offset, int64_t length,
                                               const std::string& what) const {
  if (offset < 0 || length < 0 || offset > file_size_ || length > file_size_ - offset) {
    throw FormatError(fmt::format("{}: {} at bytes [{}, {}) lies outside the {}-byte file", path_, what,
                                  offset, offset + length, file_size_));
  }
  std::vector<uint8_t> out(static_cast<size_t>(length));
  size_t done = 0;
  while (done < out.size()) {
    const ssize_t n = ::pread(fd_, out.data() + done, out.size() - done, offset + static_cast<int64_t>(done));
    if (n < 0) {
      if (errno == EINTR) continue;
      throw IoError(fmt::format("{}: read of {} failed: {}", path_, what, std::strerror(errno)));
    }
    if (n == 0) throw IoError(fmt::format("{}: unexpected end of file reading {}", path_, what));
    done += static_cast<size_t>(n);
  }
  return out;
}

int64_t ParquetReader::row_group_num_rows(int row_group) const {
  if (row_group < 0 || row_group >= num_row_groups()) {
    throw InvalidArgument(
        fmt::format("{}: row group {} out of range (file has {})", path_, row_group, num_row_groups()));
  }
  return metadata_.row_groups[row_group].num_rows;
}

std::optional<std::string> ParquetReader::key_value(std::string_view key) const {
  for (const auto& kv : metadata_.key_value_metadata) {
    if (kv.key == key) return kv.value.value_or("");
  }
  return std::nullopt;
}

std::vector<std::string> ParquetReader::column_names() const {
  std::vector<std::string> out;
  for (const auto& leaf : schema_.leaves()) out.push_back(leaf.name);
  return out;
}

int ParquetReader::find_column(std::string_view name) const {
  const auto& leaves = schema_.leaves();
  for (size_t i = 0; i < leaves.size(); ++i) {
    if (leaves[i].name == name) return static_cast<int>(i);
  }
  int match = -1, count = 0;
  for (size_t i = 0; i < leaves.size(); ++i) {
    if (leaves[i].path[0] == name) {
      match = static_cast<int>(i);
      ++count;
    }
  }
  if (count == 1) return match;
  std::vector<std::string> names;
  for (const auto& leaf : leaves) names.push_back(leaf.name);
  std::string message =
      count > 1 ? fmt::format("{}: field '{}' has {} leaf columns; name one of them", path_, name, count)
                : fmt::format("{}: no column '{}'", path_, name);
  std::vector<std::string> fields;
  for (int f : schema_.fields()) fields.push_back(schema_.nodes()[f].element.name);
  if (auto hint = closest_match(name, fields)) message += fmt::format("; did you mean '{}'?", *hint);
  throw FormatError(message + "; columns: " + join(names));
}

const Statistics* ParquetReader::statistics(int row_group, int leaf) const {
  row_group_num_rows(row_group);
  if (leaf < 0 || leaf >= static_cast<int>(schema_.leaves().size())) {
    throw InvalidArgument(fmt::format("{}: column index {} out of range", path_, leaf));
  }
  const auto& meta = metadata_.row_groups[row_group].columns[leaf].meta_data;
  return meta && meta->statistics ? &*meta->statistics : nullptr;
}

std::string ParquetReader::chunk_context(int row_group, int leaf) const {
  return fmt::format("{}: column '{}' row group {}", path_, schema_.leaves()[leaf].name, row_group);
}

ParquetReader::ChunkPages ParquetReader::inspect_pages(int row_group, int leaf) const {
  statistics(row_group, leaf);  // validates indices
  const ColumnMetaData& meta = *metadata_.row_groups[row_group].columns[leaf].meta_data;
  const int64_t start = chunk_start(meta);
  const std::string context = chunk_context(row_group, leaf);
  ChunkPages out;
  if (meta.num_values == 0) return out;  // empty chunks may hold no decodable page
  const std::vector<uint8_t> chunk = read_range(start, meta.total_compressed_size, context);
  size_t pos = 0;
  int page = 0;
  while (pos < chunk.size()) {
    size_t header_size = 0;
    const PageHeader h = parse_page_header(chunk.data() + pos, chunk.size() - pos,
                                           fmt::format("{} page {}", context, page), &header_size);
    out.page_types.push_back(to_string(h.type));
    if (h.data_page) out.encodings.push_back(to_string(h.data_page->encoding));
    if (h.data_page_v2) out.encodings.push_back(to_string(h.data_page_v2->encoding));
    if (h.dictionary_page) out.encodings.push_back(to_string(h.dictionary_page->encoding));
    pos += header_size;
    if (static_cast<size_t>(h.compressed_page_size) > chunk.size() - pos) break;
    pos += h.compressed_page_size;
    ++page;
  }
  return out;
}

// Decodes the pages of one column chunk, in file order, into a RawColumn. It holds what the pages
// of a chunk share: the dictionary (a dictionary page precedes the data pages that index it), one
// decompression buffer reused across pages, and the count of levels read so far against the
// chunk's num_values (which ends the page loop).
class ParquetReader::PageDecoder {
 public:
  PageDecoder(const LeafColumn& leaf, Codec codec, int64_t expected_levels, RawColumn* raw)
      : leaf_(leaf), codec_(codec), expected_levels_(expected_levels), raw_(raw) {}

  bool done() const { return levels_read_ >= expected_levels_; }
  int64_t levels_read() const { return levels_read_; }

  // Parses the page header at *pos and bounds the page's body by what is left of the chunk;
  // advances *pos past the body.
  Page next_page(const std::vector<uint8_t>& chunk, size_t* pos, const std::string& context) const {
    if (*pos >= chunk.size()) {
      throw FormatError(
          fmt::format("{}: chunk ended after {} of {} values", context, levels_read_, expected_levels_));
    }
    size_t header_size = 0;
    Page page;
    page.header = parse_page_header(chunk.data() + *pos, chunk.size() - *pos, context, &header_size);
    *pos += header_size;
    const PageHeader& h = page.header;
    if (static_cast<size_t>(h.compressed_page_size) > chunk.size() - *pos) {
      throw FormatError(fmt::format("{}: page size {} exceeds the {} bytes left in the chunk", context,
                                    h.compressed_page_size, chunk.size() - *pos));
    }
    page.body = chunk.data() + *pos;
    page.body_size = static_cast<size_t>(h.compressed_page_size);
    *pos += page.body_size;
    // Bound the uncompressed size: no page is more than 1 GiB, and hostile headers cannot make us
    // allocate more.
    if (h.uncompressed_page_size > (1 << 30)) {
      throw FormatError(
          fmt::format("{}: uncompressed page size {} is implausible", context, h.uncompressed_page_size));
    }
    return page;
  }

  void decode(const Page& page, const std::string& context) {
    switch (page.header.type) {
      case PageType::kDictionaryPage: decode_dictionary_page(page, context); break;
      case PageType::kDataPage: decode_data_page_v1(page, context); break;
      case PageType::kDataPageV2: decode_data_page_v2(page, context); break;
      case PageType::kIndexPage: break;  // skipped
    }
  }

 private:
  void decode_dictionary_page(const Page& page, const std::string& context) {
    const PageHeader& h = page.header;
    if (!h.dictionary_page) throw FormatError(context + ": dictionary page without its header");
    if (dict_.present) throw FormatError(context + ": second dictionary page in one chunk");
    if (h.dictionary_page->num_values < 0) throw FormatError(context + ": negative dictionary size");
    buffer_.resize(h.uncompressed_page_size);
    decompress(codec_, page.body, page.body_size, buffer_.data(), buffer_.size(), context);
    const Encoding e = h.dictionary_page->encoding;
    if (e != Encoding::kPlain && e != Encoding::kPlainDictionary) {
      throw FormatError(fmt::format("{}: dictionary encoding {} is not PLAIN", context, to_string(e)));
    }
    dict_.count = static_cast<size_t>(h.dictionary_page->num_values);
    decode_values(Encoding::kPlain, buffer_.data(), buffer_.size(), dict_.count, leaf_, dict_, &dict_.fixed,
                  &dict_.bytes, context);
    dict_.present = true;
  }

  // v1: the whole page is compressed; levels (each with a 4-byte length) precede the values.
  void decode_data_page_v1(const Page& page, const std::string& context) {
    if (!page.header.data_page) throw FormatError(context + ": data page without its header");
    const DataPageHeader& d = *page.header.data_page;
    if (d.num_values < 0 || d.num_values > expected_levels_ - levels_read_) {
      throw FormatError(fmt::format("{}: page holds {} values, only {} remain in the chunk", context,
                                    d.num_values, expected_levels_ - levels_read_));
    }
    buffer_.resize(page.header.uncompressed_page_size);
    decompress(codec_, page.body, page.body_size, buffer_.data(), buffer_.size(), context);
    size_t p = 0;
    const size_t n = static_cast<size_t>(d.num_values);
    if (leaf_.max_rep > 0) {
      p += decode_levels_v1(buffer_.data() + p, buffer_.size() - p, n, leaf_.max_rep,
                            d.repetition_level_encoding, &raw_->rep, context + " repetition levels");
    }
    size_t non_null = n;
    if (leaf_.max_def > 0) {
      const size_t before = raw_->def.size();
      p += decode_levels_v1(buffer_.data() + p, buffer_.size() - p, n, leaf_.max_def,
                            d.definition_level_encoding, &raw_->def, context + " definition levels");
      non_null = count_equal(raw_->def, before, leaf_.max_def);
    }
    decode_values(d.encoding, buffer_.data() + p, buffer_.size() - p, non_null, leaf_, dict_, &raw_->fixed,
                  &raw_->bytes, context);
    levels_read_ += d.num_values;
    raw_->num_values += static_cast<int64_t>(non_null);
  }

  // v2: levels are stored uncompressed before the values, with their byte lengths in the header;
  // only the values may be compressed.
  void decode_data_page_v2(const Page& page, const std::string& context) {
    if (!page.header.data_page_v2) throw FormatError(context + ": v2 data page without its header");
    const DataPageHeaderV2& d = *page.header.data_page_v2;
    if (d.num_values < 0 || d.num_values > expected_levels_ - levels_read_ || d.num_nulls < 0 ||
        d.num_nulls > d.num_values) {
      throw FormatError(fmt::format("{}: inconsistent v2 page counts (values {}, nulls {}, remaining {})",
                                    context, d.num_values, d.num_nulls, expected_levels_ - levels_read_));
    }
    const int64_t levels_bytes =
        static_cast<int64_t>(d.repetition_levels_byte_length) + d.definition_levels_byte_length;
    if (d.repetition_levels_byte_length < 0 || d.definition_levels_byte_length < 0 ||
        levels_bytes > static_cast<int64_t>(page.body_size) ||
        levels_bytes > page.header.uncompressed_page_size) {
      throw FormatError(context + ": level byte lengths exceed the page");
    }
    const size_t n = static_cast<size_t>(d.num_values);
    if (leaf_.max_rep > 0) {
      decode_levels_rle(page.body, d.repetition_levels_byte_length, n, leaf_.max_rep, &raw_->rep,
                        context + " repetition levels");
    }
    size_t non_null = n;
    if (leaf_.max_def > 0) {
      const size_t before = raw_->def.size();
      decode_levels_rle(page.body + d.repetition_levels_byte_length, d.definition_levels_byte_length, n,
                        leaf_.max_def, &raw_->def, context + " definition levels");
      non_null = count_equal(raw_->def, before, leaf_.max_def);
    }
    if (non_null != n - static_cast<size_t>(d.num_nulls)) {
      throw FormatError(fmt::format("{}: header says {} nulls, definition levels say {}", context,
                                    d.num_nulls, n - non_null));
    }
    const uint8_t* values = page.body + levels_bytes;
    const size_t values_size = page.body_size - static_cast<size_t>(levels_bytes);
    const size_t uncompressed_values = static_cast<size_t>(page.header.uncompressed_page_size - levels_bytes);
    if (d.is_compressed && codec_ != Codec::kUncompressed) {
      buffer_.resize(uncompressed_values);
      decompress(codec_, values, values_size, buffer_.data(), buffer_.size(), context);
      decode_values(d.encoding, buffer_.data(), buffer_.size(), non_null, leaf_, dict_, &raw_->fixed,
                    &raw_->bytes, context);
    } else {
      decode_values(d.encoding, values, values_size, non_null, leaf_, dict_, &raw_->fixed, &raw_->bytes,
                    context);
    }
    levels_read_ += d.num_values;
    raw_->num_values += static_cast<int64_t>(non_null);
  }

  const LeafColumn& leaf_;
  const Codec codec_;
  const int64_t expected_levels_;
  RawColumn* raw_;
  Dictionary dict_;
  std::vector<uint8_t> buffer_;  // decompressed page, reused across pages
  int64_t levels_read_ = 0;
};

std::vector<uint8_t> ParquetReader::read_chunk_bytes(const ColumnMetaData& meta,
                                                     const std::string& context) const {
  const int64_t start = chunk_start(meta);
  if (start < 4 || meta.total_compressed_size < 0 || meta.total_compressed_size > file_size_ - 8 - start) {
    throw FormatError(
        fmt::format("{}: chunk byte range [{}, {}) is outside the data area of the {}-byte file", context,
                    start, start + meta.total_compressed_size, file_size_));
  }
  return read_range(start, meta.total_compressed_size, context);
}

void ParquetReader::read_chunk(int row_group, int leaf_index, RawColumn* raw) const {
  const ColumnMetaData& meta = *metadata_.row_groups[row_group].columns[leaf_index].meta_data;
  const std::string context = chunk_context(row_group, leaf_index);
  if (!codec_supported(meta.codec)) {
    throw FormatError(
        fmt::format("{}: compression codec {} is not supported (supported: UNCOMPRESSED, SNAPPY, ZSTD, GZIP)",
                    context, to_string(meta.codec)));
  }
  if (meta.num_values == 0) return;  // empty chunk: nothing to decode (offsets may be 0)
  const std::vector<uint8_t> chunk = read_chunk_bytes(meta, context);
  if (meta.num_values < 0) throw FormatError(fmt::format("{}: negative num_values", context));
  PageDecoder decoder(schema_.leaves()[leaf_index], meta.codec, meta.num_values, raw);
  size_t pos = 0;
  for (int page = 0; !decoder.done(); ++page) {
    const std::string page_context = fmt::format("{} page {}", context, page);
    decoder.decode(decoder.next_page(chunk, &pos, page_context), page_context);
  }
  raw->num_levels += decoder.levels_read();
}

ColumnData ParquetReader::read_column(int leaf_index, const std::vector<int>& row_groups) const {
  if (leaf_index < 0 || leaf_index >= static_cast<int>(schema_.leaves().size())) {
    throw InvalidArgument(fmt::format("{}: column index {} out of range (file has {})", path_, leaf_index,
                                      schema_.leaves().size()));
  }
  const LeafColumn& leaf = schema_.leaves()[leaf_index];
  std::vector<int> groups = row_groups;
  if (groups.empty()) {
    for (int g = 0; g < num_row_groups(); ++g) groups.push_back(g);
  }
  RawColumn raw;
  int64_t expected_rows = 0, expected_levels = 0;
  for (int g : groups) {
    expected_rows += row_group_num_rows(g);
    expected_levels +=
        std::max<int64_t>(0, metadata_.row_groups[g].columns[leaf_index].meta_data->num_values);
  }
  // Reserve once; bounded by the file size so a hostile num_values cannot force a huge allocation.
  const int64_t reserve = std::min<int64_t>(expected_levels, file_size_ * 8);
  if (leaf.max_def > 0) raw.def.reserve(reserve);
  if (leaf.max_rep > 0) raw.rep.reserve(reserve);
  if (leaf.kind != LeafKind::kByteArray) raw.fixed.reserve(reserve * leaf.physical_width);
  for (int g : groups) read_chunk(g, leaf_index, &raw);

  ColumnData out;
  out.name = leaf.name;
  out.dtype = leaf.dtype;
  out.is_byte_array = leaf.kind == LeafKind::kByteArray;
  out.is_string = leaf.is_string;
  const size_t n = static_cast<size_t>(raw.num_levels);
  const int16_t D = leaf.max_def, R = leaf.max_rep;
  // Fast path (the common LeRobot case): no nulls and at most one list level, so every level
  // entry is a value slot and offsets come straight from the repetition levels.
  const bool no_nulls =
      D == 0 || std::all_of(raw.def.begin(), raw.def.end(), [D](int16_t d) { return d == D; });
  std::vector<uint8_t> valid;  // per slot; empty in the fast path (all valid)
  size_t num_slots = 0;
  if (R == 0) {
    out.num_rows = static_cast<int64_t>(n);
    num_slots = n;
    if (!no_nulls) {
      valid.resize(n);
      for (size_t i = 0; i < n; ++i) valid[i] = raw.def[i] == D;
    }
  } else if (R == 1 && no_nulls) {
    std::vector<int64_t> offsets;
    offsets.reserve(static_cast<size_t>(expected_rows) + 1);
    for (size_t i = 0; i < n; ++i) {
      if (raw.rep[i] == 0) offsets.push_back(static_cast<int64_t>(i));
    }
    if (n > 0 && raw.rep[0] != 0) {
      throw FormatError(
          fmt::format("{}: column '{}' starts with repetition level {}", path_, leaf.name, raw.rep[0]));
    }
    out.num_rows = static_cast<int64_t>(offsets.size());
    offsets.push_back(static_cast<int64_t>(n));
    out.list_offsets.push_back(vector_to_array(offsets));
    out.list_validity.emplace_back();
    num_slots = n;
  } else {
    std::vector<std::vector<int64_t>> offsets(R);
    std::vector<std::vector<uint8_t>> list_valid(R);
    std::vector<int64_t> counts(R, 0);
    int64_t rows = 0;
    valid.reserve(n);
    for (size_t i = 0; i < n; ++i) {
      const int16_t d = D == 0 ? 0 : raw.def[i];
      const int16_t r = raw.rep[i];
      if (i == 0 && r != 0)
        throw FormatError(
            fmt::format("{}: column '{}' starts with repetition level {}", path_, leaf.name, r));
      if (r == 0) ++rows;
      bool reached = true;
      for (int l = r + 1; l <= R; ++l) {
        if (l >= 2) ++counts[l - 2];
        offsets[l - 1].push_back(counts[l - 1]);
        list_valid[l - 1].push_back(d >= leaf.list_present_def[l - 1]);
        if (d < leaf.repeated_def[l - 1]) {
          reached = false;
          break;
        }
      }
      if (reached) {
        ++counts[R - 1];
        valid.push_back(d == D);
      }
    }
    out.num_rows = rows;
    for (int l = 0; l < R; ++l) {
      offsets[l].push_back(counts[l]);
      out.list_offsets.push_back(vector_to_array(offsets[l]));
      out.list_validity.push_back(mask_if_needed(list_valid[l]));
    }
    num_slots = valid.size();
    if (std::all_of(valid.begin(), valid.end(), [](uint8_t v) { return v != 0; })) valid.clear();
  }
  if (out.num_rows != expected_rows) {
    throw FormatError(fmt::format("{}: column '{}' assembles {} rows, the row groups hold {}", path_,
                                  leaf.name, out.num_rows, expected_rows));
  }
  out.num_slots = static_cast<int64_t>(num_slots);
  const bool all_valid = valid.empty();
  const size_t num_valid =
      all_valid ? num_slots : static_cast<size_t>(std::count(valid.begin(), valid.end(), 1));
  if (static_cast<int64_t>(num_valid) != raw.num_values) {
    throw FormatError(fmt::format("{}: column '{}' has {} non-null slots but {} decoded values", path_,
                                  leaf.name, num_valid, raw.num_values));
  }
  if (out.is_byte_array) {
    if (all_valid) {
      out.value_offsets = vector_to_array(raw.bytes.offsets);
    } else {
      std::vector<int64_t> offs;
      offs.reserve(num_slots + 1);
      offs.push_back(0);
      size_t k = 0;
      for (uint8_t v : valid) {
        if (v) ++k;
        offs.push_back(raw.bytes.offsets[k]);
      }
      out.value_offsets = vector_to_array(offs);
    }
    auto holder = std::make_shared<std::string>(std::move(raw.bytes.bytes));
    out.values = Array::borrow(holder->data(), DType::kUInt8, {static_cast<int64_t>(holder->size())}, holder);
  } else if (all_valid && leaf.physical_width == dtype_size(leaf.dtype)) {
    // Zero copy: the decoded buffer becomes the array (vector storage is 16-byte aligned).
    auto holder = std::make_shared<std::vector<uint8_t>>(std::move(raw.fixed));
    out.values = Array::borrow(holder->data(), leaf.dtype, {static_cast<int64_t>(num_slots)}, holder);
  } else {
    out.values = materialize_fixed(leaf, raw.fixed, valid, num_slots, all_valid);
  }
  if (!all_valid) out.validity = mask_if_needed(valid);
  return out;
}

std::string_view ColumnData::bytes_at(int64_t slot) const {
  if (!value_offsets) throw InvalidArgument(fmt::format("column '{}' is not a byte-array column", name));
  if (slot < 0 || slot >= num_slots)
    throw InvalidArgument(fmt::format("column '{}': slot {} out of range", name, slot));
  const auto offs = value_offsets->span<int64_t>();
  const auto bytes = values.span<uint8_t>();
  return std::string_view(reinterpret_cast<const char*>(bytes.data()) + offs[slot],
                          offs[slot + 1] - offs[slot]);
}

std::vector<std::string> ColumnData::strings() const {
  std::vector<std::string> out;
  out.reserve(num_slots);
  for (int64_t i = 0; i < num_slots; ++i) out.emplace_back(bytes_at(i));
  return out;
}

Array ColumnData::fixed_shape_values() const {
  if (is_byte_array)
    throw FormatError(fmt::format("column '{}' holds byte arrays, not fixed-shape numbers", name));
  if (validity) {
    const auto v = validity->span<bool>();
    for (size_t i = 0; i < v.size(); ++i) {
      if (!v[i]) throw FormatError(fmt::format("column '{}': value slot {} is null", name, i));
    }
  }
  Shape shape{num_rows};
  for (size_t level = 0; level < list_offsets.size(); ++level) {
    if (list_validity[level])
      throw FormatError(fmt::format("column '{}': a list at level {} is null", name, level));
    const auto offs = list_offsets[level].span<int64_t>();
    const int64_t lists = static_cast<int64_t>(offs.size()) - 1;
    const int64_t k = lists > 0 ? offs[1] - offs[0] : 0;
    for (int64_t i = 0; i < lists; ++i) {
      if (offs[i + 1] - offs[i] != k) {
        throw FormatError(fmt::format("column '{}': list {} at level {} has {} elements, list 0 has {}", name,
                                      i, level, offs[i + 1] - offs[i], k));
      }
    }
    shape.push_back(k);
  }
  return values.reshape(shape);
}

}  // namespace fluxvla::io::parquet
