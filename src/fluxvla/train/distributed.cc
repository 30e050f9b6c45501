#include "fluxvla/train/distributed.h"

#include <torch/csrc/distributed/c10d/FileStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include <cstdlib>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::train {

namespace {

int64_t env_int(const char* name, int64_t fallback) {
  const char* v = std::getenv(name);
  if (v == nullptr || *v == '\0') return fallback;
  char* end = nullptr;
  const long long x = std::strtoll(v, &end, 10);
  if (*end != '\0' || x < 0)
    throw ConfigError(fmt::format("environment {}={}: expected a non-negative integer", name, v));
  return x;
}

std::string env_str(const char* name) {
  const char* v = std::getenv(name);
  return v == nullptr ? std::string() : std::string(v);
}

}  // namespace

DistributedEnv DistributedEnv::from_environment() {
  DistributedEnv e;
  e.world_size = env_int("WORLD_SIZE", 1);
  e.rank = env_int("RANK", 0);
  e.local_rank = env_int("LOCAL_RANK", e.rank);
  e.master_addr = env_str("MASTER_ADDR");
  e.master_port = static_cast<int>(env_int("MASTER_PORT", 0));
  e.store_file = env_str("FLUXVLA_STORE_FILE");
  if (e.world_size < 1) throw ConfigError("environment WORLD_SIZE: must be >= 1");
  if (e.rank >= e.world_size)
    throw ConfigError(fmt::format("environment RANK={} outside WORLD_SIZE={}", e.rank, e.world_size));
  if (e.world_size > 1 && e.store_file.empty() && (e.master_addr.empty() || e.master_port == 0)) {
    throw ConfigError("WORLD_SIZE > 1 needs MASTER_ADDR and MASTER_PORT (or FLUXVLA_STORE_FILE)");
  }
  return e;
}

Distributed::Distributed(const DistributedEnv& env) : env_(env) {
  if (!active()) return;
  c10::intrusive_ptr<c10d::Store> store;
  if (!env_.store_file.empty()) {
    store = c10::make_intrusive<c10d::FileStore>(env_.store_file, static_cast<int>(env_.world_size));
  } else {
    c10d::TCPStoreOptions o;
    o.port = static_cast<uint16_t>(env_.master_port);
    o.isServer = env_.rank == 0;
    o.numWorkers = static_cast<size_t>(env_.world_size);
    store = c10::make_intrusive<c10d::TCPStore>(env_.master_addr, o);
  }
  auto options = c10d::ProcessGroupGloo::Options::create(std::chrono::minutes(10));
  options->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1"));
  if (!env_.master_addr.empty() && env_.master_addr != "127.0.0.1" && env_.master_addr != "localhost") {
    options->devices[0] = c10d::ProcessGroupGloo::createDefaultDevice();
  }
  options->threads = 1;
  group_ = c10::make_intrusive<c10d::ProcessGroupGloo>(store, static_cast<int>(env_.rank),
                                                       static_cast<int>(env_.world_size), options);
}

Distributed::~Distributed() = default;

void Distributed::broadcast_parameters(torch::nn::Module& module) {
  if (!active()) return;
  torch::NoGradGuard no_grad;
  for (auto& p : module.parameters()) {
    std::vector<torch::Tensor> t = {p.data()};
    group_->broadcast(t)->wait();
  }
  for (auto& b : module.buffers()) {
    std::vector<torch::Tensor> t = {b};
    group_->broadcast(t)->wait();
  }
}

void Distributed::average_gradients(const std::vector<torch::Tensor>& params, int64_t bucket_bytes) {
  if (!active()) return;
  torch::NoGradGuard no_grad;
  size_t i = 0;
  while (i < params.size()) {
    std::vector<torch::Tensor> bucket;
    int64_t bytes = 0;
    while (i < params.size() && (bucket.empty() || bytes < bucket_bytes)) {
      torch::Tensor p = params[i++];
      if (!p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
      bucket.push_back(p);
      bytes += p.numel() * static_cast<int64_t>(p.element_size());
    }
    std::vector<torch::Tensor> flat_grads;
    for (auto& p : bucket) flat_grads.push_back(p.grad().reshape({-1}));
    std::vector<torch::Tensor> buffer = {torch::cat(flat_grads)};
    group_->allreduce(buffer)->wait();
    buffer[0].div_(static_cast<double>(env_.world_size));
    int64_t offset = 0;
    for (auto& p : bucket) {
      const int64_t n = p.numel();
      p.mutable_grad().copy_(buffer[0].narrow(0, offset, n).view_as(p));
      offset += n;
    }
  }
}

std::vector<double> Distributed::mean(const std::vector<double>& values) {
  if (!active() || values.empty()) return values;
  std::vector<torch::Tensor> t = {torch::tensor(values, torch::kFloat64)};
  group_->allreduce(t)->wait();
  t[0].div_(static_cast<double>(env_.world_size));
  return std::vector<double>(t[0].data_ptr<double>(), t[0].data_ptr<double>() + values.size());
}

void Distributed::barrier() {
  if (active()) group_->barrier()->wait();
}

double Distributed::max(double value) {
  if (!active()) return value;
  std::vector<torch::Tensor> t = {torch::tensor({value}, torch::kFloat64)};
  c10d::AllreduceOptions o;
  o.reduceOp = c10d::ReduceOp::MAX;
  group_->allreduce(t, o)->wait();
  return t[0].item<double>();
}

bool Distributed::any(bool flag) { return max(flag ? 1.0 : 0.0) > 0; }

}  // namespace fluxvla::train
