#include "fluxvla/train/metrics_log.h"

#include <array>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/core/timing.h"

namespace fluxvla::train {

namespace {

void put_varint(std::string* out, uint64_t v) {
  while (v >= 0x80) {
    out->push_back(static_cast<char>((v & 0x7f) | 0x80));
    v >>= 7;
  }
  out->push_back(static_cast<char>(v));
}

template <class T>
void put_fixed(std::string* out, T v) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &v, sizeof(T));  // little-endian host (x86-64 / aarch64), as protobuf wants
  out->append(bytes, sizeof(T));
}

void put_bytes_field(std::string* out, uint32_t field, std::string_view bytes) {
  put_varint(out, (field << 3) | 2);
  put_varint(out, bytes.size());
  out->append(bytes);
}

std::string file_version_event(double wall_time) {
  std::string e;
  put_varint(&e, (1 << 3) | 1);
  put_fixed<double>(&e, wall_time);
  put_bytes_field(&e, 3, "brain.Event:2");
  return e;
}

}  // namespace

uint32_t crc32c(const void* data, size_t size) {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? (c >> 1) ^ 0x82F63B78u : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  uint32_t crc = 0xFFFFFFFFu;
  const auto* p = static_cast<const uint8_t*>(data);
  for (size_t i = 0; i < size; ++i) crc = table[(crc ^ p[i]) & 0xff] ^ (crc >> 8);
  return crc ^ 0xFFFFFFFFu;
}

uint32_t masked_crc32c(const void* data, size_t size) {
  const uint32_t crc = crc32c(data, size);
  return ((crc >> 15) | (crc << 17)) + 0xa282ead8u;
}

std::string encode_scalar_event(double wall_time, int64_t step,
                                const std::vector<std::pair<std::string, double>>& scalars) {
  std::string summary;
  for (const auto& [tag, value] : scalars) {
    if (!std::isfinite(value)) continue;
    std::string v;
    put_bytes_field(&v, 1, tag);
    put_varint(&v, (2 << 3) | 5);
    put_fixed<float>(&v, static_cast<float>(value));
    put_bytes_field(&summary, 1, v);
  }
  std::string e;
  put_varint(&e, (1 << 3) | 1);
  put_fixed<double>(&e, wall_time);
  put_varint(&e, 2 << 3);
  put_varint(&e, static_cast<uint64_t>(step));
  put_bytes_field(&e, 5, summary);
  return e;
}

MetricsLog::MetricsLog(const std::filesystem::path& dir, bool tensorboard)
    : jsonl_path_(dir / "metrics.jsonl") {
  std::filesystem::create_directories(dir);
  jsonl_ = std::fopen(jsonl_path_.c_str(), "ab");
  if (jsonl_ == nullptr)
    throw IoError(
        fmt::format("{}: cannot open for appending: {}", jsonl_path_.string(), std::strerror(errno)));
  if (tensorboard) {
    const double t = unix_seconds();
    events_path_ = dir / fmt::format("events.out.tfevents.{}.fluxvla", static_cast<int64_t>(t));
    events_ = std::fopen(events_path_.c_str(), "ab");
    if (events_ == nullptr)
      throw IoError(fmt::format("{}: cannot open: {}", events_path_.string(), std::strerror(errno)));
    write_record(file_version_event(t));
  }
}

MetricsLog::~MetricsLog() {
  if (jsonl_ != nullptr) std::fclose(jsonl_);
  if (events_ != nullptr) std::fclose(events_);
}

void MetricsLog::write_record(const std::string& bytes) {
  std::string rec;
  put_fixed<uint64_t>(&rec, bytes.size());
  const uint32_t len_crc = masked_crc32c(rec.data(), 8);
  put_fixed<uint32_t>(&rec, len_crc);
  rec += bytes;
  put_fixed<uint32_t>(&rec, masked_crc32c(bytes.data(), bytes.size()));
  if (std::fwrite(rec.data(), 1, rec.size(), events_) != rec.size() || std::fflush(events_) != 0) {
    throw IoError(fmt::format("{}: write failed: {}", events_path_.string(), std::strerror(errno)));
  }
}

void MetricsLog::log(int64_t step, const std::vector<std::pair<std::string, double>>& scalars) {
  const double t = unix_seconds();
  nlohmann::ordered_json line = {{"step", step}, {"wall_time", t}};
  for (const auto& [name, value] : scalars) {
    if (std::isfinite(value)) {
      line[name] = value;
    } else {
      line[name] = nullptr;
    }
  }
  const std::string text = line.dump() + "\n";
  if (std::fwrite(text.data(), 1, text.size(), jsonl_) != text.size() || std::fflush(jsonl_) != 0) {
    throw IoError(fmt::format("{}: write failed: {}", jsonl_path_.string(), std::strerror(errno)));
  }
  if (events_ != nullptr) write_record(encode_scalar_event(t, step, scalars));
}

std::vector<std::map<std::string, double>> read_metrics_jsonl(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw IoError(fmt::format("{}: cannot open", path.string()));
  std::vector<std::map<std::string, double>> rows;
  std::string line;
  size_t number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty()) continue;
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const nlohmann::json::exception&) {
      if (in.peek() == EOF) break;  // a partial last line of an interrupted run
      throw FormatError(fmt::format("{}:{}: not a JSON line", path.string(), number));
    }
    std::map<std::string, double> row;
    for (auto it = j.begin(); it != j.end(); ++it) {
      if (it->is_number()) row[it.key()] = it->get<double>();
      if (it->is_null()) row[it.key()] = std::numeric_limits<double>::quiet_NaN();
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

}  // namespace fluxvla::train
