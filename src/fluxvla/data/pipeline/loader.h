// DataLoader: batches from a source through the transform pipeline and a collator, prepared by
// worker threads ahead of the consumer (issue 5 "loader").
//
// Order: batch k of an epoch holds this rank's sampler positions [k B, (k + 1) B) (see
// ShardedSampler; the loader's threads are not sampler workers — the order is the same for any
// thread count). Each sample is transformed with (seed, epoch, dataset index), so batches are
// bit-identical whatever num_workers is. next() never ends: after the last batch of an epoch
// comes batch 0 of the next (step-based training); epoch() and state() tell where it is.
// Resume: state() is the position of the next batch {epoch, batch}; a loader constructed with
// set_state(s) (or given it later) returns exactly the batches an uninterrupted loader would.
// Memory: at most prefetch_batches batches are prepared ahead; each worker thread has its own
// dataset readers (released when the loader is destroyed).
// Errors: an exception while preparing batch k is rethrown by the next() that returns batch k
// (with the epoch, batch and dataset index in the message); later batches are not affected.
// Thread-safety: one consumer thread calls next() / state() / set_state().
#pragma once

#include <condition_variable>
#include <cstdint>
#include <exception>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "fluxvla/core/sample.h"
#include "fluxvla/data/pipeline/collator.h"
#include "fluxvla/data/pipeline/sampler.h"
#include "fluxvla/data/pipeline/source.h"
#include "fluxvla/data/pipeline/transform.h"

namespace fluxvla::data {

struct LoaderOptions {
  int64_t batch_size = 8;
  int64_t num_workers = 2;
  int64_t prefetch_batches = 4;
  bool shuffle = true;
  bool drop_last = true;
  uint64_t seed = 0;
  template <class V>
  void visit(V& v) {
    v.field("batch_size", &batch_size, "Samples per batch on each rank.");
    v.field("num_workers", &num_workers, "Threads preparing batches (0: on the caller's thread).");
    v.field("prefetch_batches", &prefetch_batches, "Batches prepared ahead of the consumer.");
    v.field("shuffle", &shuffle, "Reshuffle the sample order every epoch.");
    v.field("drop_last", &drop_last, "Drop the last incomplete batch of an epoch.");
    v.field("seed", &seed, "Seed of the order and of augmentation.");
  }
  void validate() const;
};

struct LoaderState {
  int64_t epoch = 0;
  int64_t batch = 0;  // next batch within the epoch
  bool operator==(const LoaderState&) const = default;
};

class DataLoader {
 public:
  // `rank` / `world_size` select this process's shard.
  DataLoader(std::shared_ptr<SampleSource> source, std::shared_ptr<const TransformPipeline> pipeline,
             std::shared_ptr<const Collator> collator, LoaderOptions options, int64_t rank = 0,
             int64_t world_size = 1, LoaderState start = {});
  ~DataLoader();
  DataLoader(const DataLoader&) = delete;
  DataLoader& operator=(const DataLoader&) = delete;

  Sample next();
  LoaderState state() const { return position(consumed_); }
  // Discards prepared batches and continues from `state`.
  void set_state(LoaderState state);
  int64_t batches_per_epoch() const { return batches_per_epoch_; }
  // Seconds next() waited for its batch last time (data-wait time of a training step).
  double last_wait_s() const { return last_wait_s_; }

  // The samples of batch (epoch, batch) prepared on the calling thread, for tests and tools.
  std::vector<int64_t> batch_indices(int64_t epoch, int64_t batch);

 private:
  LoaderState position(int64_t seq) const;
  Sample prepare(int64_t seq, size_t worker);
  const std::vector<int64_t>& epoch_order(int64_t epoch);  // caller holds order_mutex_
  void start_workers();
  void stop_workers();
  void worker_main(size_t worker);

  std::shared_ptr<SampleSource> source_;
  std::shared_ptr<const TransformPipeline> pipeline_;
  std::shared_ptr<const Collator> collator_;
  LoaderOptions options_;
  ShardedSampler sampler_;
  int64_t batches_per_epoch_ = 0;
  LoaderState start_;

  std::mutex order_mutex_;
  std::map<int64_t, std::vector<int64_t>> orders_;  // a few recent epochs

  std::mutex mutex_;
  std::condition_variable produced_, consumed_cv_;
  int64_t consumed_ = 0;  // batches returned since start_
  int64_t next_job_ = 0;  // next batch sequence number to hand to a worker
  bool stopping_ = false;
  struct Result {
    std::optional<Sample> batch;
    std::exception_ptr error;
  };
  std::map<int64_t, Result> ready_;
  std::vector<std::thread> workers_;
  std::vector<size_t> worker_ids_;  // source reader slots owned by this loader
  double last_wait_s_ = 0;
};

}  // namespace fluxvla::data
