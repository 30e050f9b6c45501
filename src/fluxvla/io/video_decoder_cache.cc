#include "fluxvla/io/video_decoder_cache.h"

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::io {

VideoDecoderCache::VideoDecoderCache(size_t capacity, VideoDecoderOptions options)
    : capacity_(capacity), options_(options) {
  if (capacity_ == 0) throw InvalidArgument("VideoDecoderCache: capacity = 0: must be >= 1");
}

VideoDecoder& VideoDecoderCache::get(const std::filesystem::path& path) {
  const std::string key = path.lexically_normal().string();
  const auto it = index_.find(key);
  if (it != index_.end()) {
    ++hits_;
    entries_.splice(entries_.begin(), entries_, it->second);
    return *entries_.front().second;
  }
  ++misses_;
  auto decoder = std::make_unique<VideoDecoder>(path, options_);  // may throw: cache unchanged
  entries_.emplace_front(key, std::move(decoder));
  index_[key] = entries_.begin();
  while (entries_.size() > capacity_) {
    index_.erase(entries_.back().first);
    entries_.pop_back();
  }
  return *entries_.front().second;
}

Array VideoDecoderCache::decode_at(const std::filesystem::path& path, std::span<const double> timestamps_s) {
  return get(path).decode_at(timestamps_s);
}

void VideoDecoderCache::clear() {
  index_.clear();
  entries_.clear();
}

}  // namespace fluxvla::io
