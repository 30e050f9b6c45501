// MetricsLog: a run's training metrics — metrics.jsonl always, TensorBoard event files
// optionally (DESIGN.md section 7, issue 7 "Metrics").
//
// log(step, scalars) appends one JSON line {"step": s, "wall_time": t, name: value, ...} and
// flushes it (a crash loses at most the line being written; a partial last line is skipped by
// read_metrics_jsonl). With TensorBoard enabled it also appends one Event per call to
// `<dir>/events.out.tfevents.<unix time>.fluxvla`: TFRecord framing (uint64 length, masked
// CRC-32C of the length, the bytes, masked CRC-32C of the bytes) around Event protobufs
// (wall_time = 1, step = 2, file_version = 3 "brain.Event:2" in the first record, summary = 5
// holding Value{tag = 1, simple_value = 2}), encoded here by hand. tests/interop reads them with
// the `tensorboard` package. Non-finite values are written as JSON null (and skipped in the
// TensorBoard file, which would plot them as gaps anyway).
// Thread-safety: one writer (rank 0).
#pragma once

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace fluxvla::train {

class MetricsLog {
 public:
  // Appends to `<dir>/metrics.jsonl` (resumed runs keep their history).
  MetricsLog(const std::filesystem::path& dir, bool tensorboard);
  ~MetricsLog();
  MetricsLog(const MetricsLog&) = delete;
  MetricsLog& operator=(const MetricsLog&) = delete;

  void log(int64_t step, const std::vector<std::pair<std::string, double>>& scalars);
  const std::filesystem::path& jsonl_path() const { return jsonl_path_; }
  const std::filesystem::path& events_path() const { return events_path_; }

 private:
  void write_record(const std::string& bytes);
  std::filesystem::path jsonl_path_, events_path_;
  std::FILE* jsonl_ = nullptr;
  std::FILE* events_ = nullptr;
};

// CRC-32C (Castagnoli) and TFRecord's masked form.
uint32_t crc32c(const void* data, size_t size);
uint32_t masked_crc32c(const void* data, size_t size);

// One TensorBoard Event protobuf with scalar summaries.
std::string encode_scalar_event(double wall_time, int64_t step,
                                const std::vector<std::pair<std::string, double>>& scalars);

// Rows of a metrics.jsonl (as name -> value, null -> NaN), skipping a partial last line.
std::vector<std::map<std::string, double>> read_metrics_jsonl(const std::filesystem::path& path);

}  // namespace fluxvla::train
