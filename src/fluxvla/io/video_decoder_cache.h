// VideoDecoderCache: a bounded LRU set of open VideoDecoders keyed by path, so a data loader
// that hops between episodes' (or v3 concatenated) files keeps its decoders — and their decode
// positions — instead of reopening a file per sample.
//
// Opening costs a demuxer + decoder setup (~1-3 ms); the cache bounds memory (each open AV1
// decoder holds a few frames of its size) by closing the least recently used one past
// `capacity`.
// Thread-safety: none; use one cache per loader worker thread. The reference returned by get()
// is valid until the next call that may evict (get, decode_at) on the same cache.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <list>
#include <memory>
#include <span>
#include <string>
#include <unordered_map>
#include <utility>

#include "fluxvla/io/video_decoder.h"

namespace fluxvla::io {

class VideoDecoderCache {
 public:
  // Throws InvalidArgument for capacity 0.
  explicit VideoDecoderCache(size_t capacity = 8, VideoDecoderOptions options = {});

  // The open decoder for `path` (opened on a miss; IoError / FormatError as VideoDecoder).
  VideoDecoder& get(const std::filesystem::path& path);
  // get(path).decode_at(timestamps_s).
  Array decode_at(const std::filesystem::path& path, std::span<const double> timestamps_s);

  size_t size() const { return entries_.size(); }
  size_t capacity() const { return capacity_; }
  int64_t hits() const { return hits_; }
  int64_t misses() const { return misses_; }
  void clear();

 private:
  using Entry = std::pair<std::string, std::unique_ptr<VideoDecoder>>;
  size_t capacity_;
  VideoDecoderOptions options_;
  std::list<Entry> entries_;  // most recently used first
  std::unordered_map<std::string, std::list<Entry>::iterator> index_;
  int64_t hits_ = 0;
  int64_t misses_ = 0;
};

}  // namespace fluxvla::io
