// Data-parallel communication for training (issue 7 "Distributed"): c10d ProcessGroupGloo on
// CPU. (The NCCL path needs a CUDA libtorch, which Debian does not ship; see docs/train.md.)
//
// Environment, torchrun-style: RANK, WORLD_SIZE, LOCAL_RANK, and either MASTER_ADDR +
// MASTER_PORT (TCPStore; rank 0 serves) or FLUXVLA_STORE_FILE (a FileStore path, what
// `fluxvla train --nproc N` uses for local ranks). WORLD_SIZE unset or 1: single process, every
// call is a no-op.
// Gradients are averaged in buckets: each bucket's gradients flattened into one buffer,
// all-reduced (sum), divided by the world size, copied back — so every rank holds the same
// averaged gradients and, with parameters broadcast from rank 0 at the start, the same weights
// after every step.
// Thread-safety: the training thread only.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace c10d {
class ProcessGroup;
}

namespace fluxvla::train {

struct DistributedEnv {
  int64_t rank = 0;
  int64_t world_size = 1;
  int64_t local_rank = 0;
  std::string master_addr;
  int master_port = 0;
  std::string store_file;
  // Reads the variables above; throws ConfigError naming a malformed one.
  static DistributedEnv from_environment();
};

class Distributed {
 public:
  explicit Distributed(const DistributedEnv& env);
  ~Distributed();

  int64_t rank() const { return env_.rank; }
  int64_t world_size() const { return env_.world_size; }
  bool active() const { return env_.world_size > 1; }

  void broadcast_parameters(torch::nn::Module& module);
  // Averages the gradients of `params` (undefined gradients count as zeros).
  void average_gradients(const std::vector<torch::Tensor>& params, int64_t bucket_bytes = 25 << 20);
  // Element-wise mean over ranks.
  std::vector<double> mean(const std::vector<double>& values);
  void barrier();
  double max(double value);
  // Max over ranks of a flag (any rank failed a check -> all stop together).
  bool any(bool flag);

 private:
  DistributedEnv env_;
  c10::intrusive_ptr<c10d::ProcessGroup> group_;
};

}  // namespace fluxvla::train
