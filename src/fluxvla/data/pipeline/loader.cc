#include "fluxvla/data/pipeline/loader.h"

#include <chrono>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::data {

void LoaderOptions::validate() const {
  if (batch_size < 1) throw ConfigError(fmt::format("batch_size: must be >= 1, got {}", batch_size));
  if (num_workers < 0) throw ConfigError(fmt::format("num_workers: must be >= 0, got {}", num_workers));
  if (prefetch_batches < 1)
    throw ConfigError(fmt::format("prefetch_batches: must be >= 1, got {}", prefetch_batches));
}

DataLoader::DataLoader(std::shared_ptr<SampleSource> source,
                       std::shared_ptr<const TransformPipeline> pipeline,
                       std::shared_ptr<const Collator> collator, LoaderOptions options, int64_t rank,
                       int64_t world_size, LoaderState start)
    : source_(std::move(source)),
      pipeline_(std::move(pipeline)),
      collator_(std::move(collator)),
      options_(options),
      sampler_(source_->size(), options.shuffle, options.drop_last, options.seed, {rank, world_size, 0, 1}),
      start_(start) {
  options_.validate();
  for (int64_t w = 0; w < std::max<int64_t>(1, options_.num_workers); ++w)
    worker_ids_.push_back(allocate_worker_id());
  const int64_t n = sampler_.shard_size();
  batches_per_epoch_ =
      options_.drop_last ? n / options_.batch_size : (n + options_.batch_size - 1) / options_.batch_size;
  if (batches_per_epoch_ == 0) {
    throw InvalidArgument(
        fmt::format("loader: {} samples on this rank are fewer than batch_size = {} with drop_last", n,
                    options_.batch_size));
  }
  set_state(start);
}

DataLoader::~DataLoader() {
  stop_workers();
  for (size_t id : worker_ids_) source_->release_worker(id);
}

LoaderState DataLoader::position(int64_t seq) const {
  const int64_t linear = start_.epoch * batches_per_epoch_ + start_.batch + seq;
  return {linear / batches_per_epoch_, linear % batches_per_epoch_};
}

void DataLoader::set_state(LoaderState state) {
  if (state.epoch < 0 || state.batch < 0 || state.batch >= batches_per_epoch_) {
    throw InvalidArgument(fmt::format("loader: position epoch {} batch {} is invalid ({} batches per epoch)",
                                      state.epoch, state.batch, batches_per_epoch_));
  }
  stop_workers();
  start_ = state;
  consumed_ = 0;
  next_job_ = 0;
  ready_.clear();
  stopping_ = false;
  start_workers();
}

void DataLoader::start_workers() {
  for (int64_t w = 0; w < options_.num_workers; ++w) {
    workers_.emplace_back([this, w] { worker_main(worker_ids_[static_cast<size_t>(w)]); });
  }
}

void DataLoader::stop_workers() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  consumed_cv_.notify_all();
  for (auto& t : workers_) t.join();
  workers_.clear();
}

const std::vector<int64_t>& DataLoader::epoch_order(int64_t epoch) {
  auto it = orders_.find(epoch);
  if (it == orders_.end()) {
    it = orders_.emplace(epoch, sampler_.epoch_indices(epoch)).first;
    while (orders_.size() > 3) orders_.erase(orders_.begin());
  }
  return it->second;
}

std::vector<int64_t> DataLoader::batch_indices(int64_t epoch, int64_t batch) {
  std::lock_guard<std::mutex> lock(order_mutex_);
  const std::vector<int64_t>& order = epoch_order(epoch);
  const int64_t begin = batch * options_.batch_size;
  const int64_t end = std::min<int64_t>(begin + options_.batch_size, static_cast<int64_t>(order.size()));
  return {order.begin() + begin, order.begin() + end};
}

Sample DataLoader::prepare(int64_t seq, size_t worker) {
  const LoaderState pos = position(seq);
  const std::vector<int64_t> indices = batch_indices(pos.epoch, pos.batch);
  std::vector<Sample> samples;
  samples.reserve(indices.size());
  for (const int64_t index : indices) {
    try {
      Sample s = source_->get({index, pos.epoch, worker});
      pipeline_->apply(s, options_.seed, pos.epoch, index, /*training=*/true);
      samples.push_back(std::move(s));
    } catch (Error& e) {
      e.add_context(fmt::format("epoch {} batch {} sample {}", pos.epoch, pos.batch, index));
      throw;
    }
  }
  try {
    return collator_->collate(samples);
  } catch (Error& e) {
    e.add_context(fmt::format("epoch {} batch {}", pos.epoch, pos.batch));
    throw;
  }
}

void DataLoader::worker_main(size_t worker) {
  for (;;) {
    int64_t seq;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      consumed_cv_.wait(lock, [&] { return stopping_ || next_job_ < consumed_ + options_.prefetch_batches; });
      if (stopping_) return;
      seq = next_job_++;
    }
    Result r;
    try {
      r.batch = prepare(seq, worker);
    } catch (...) {
      r.error = std::current_exception();
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ready_[seq] = std::move(r);
    }
    produced_.notify_all();
  }
}

Sample DataLoader::next() {
  const auto t0 = std::chrono::steady_clock::now();
  Result r;
  if (options_.num_workers == 0) {
    try {
      r.batch = prepare(consumed_, worker_ids_[0]);
    } catch (...) {
      r.error = std::current_exception();
    }
    ++consumed_;
  } else {
    std::unique_lock<std::mutex> lock(mutex_);
    produced_.wait(lock, [&] { return ready_.count(consumed_) != 0; });
    auto it = ready_.find(consumed_);
    r = std::move(it->second);
    ready_.erase(it);
    ++consumed_;
    lock.unlock();
    consumed_cv_.notify_all();
  }
  last_wait_s_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (r.error) std::rethrow_exception(r.error);
  return std::move(*r.batch);
}

}  // namespace fluxvla::data
