// The small environment and batches the policy-family tests share: one 16x16 camera, a 3-d state,
// a 6-token prompt over a 50-id vocabulary and a 5 x 4 action chunk.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "fluxvla/models/vla.h"

namespace fluxvla::models::testing_fixtures {

struct TinyBatchOptions {
  int64_t state_history = 2;
  bool ragged_prompt = false;    // right-padded prompts of random lengths 2..6 (else all real)
  double uniform_actions = 0.0;  // > 0: actions uniform in [-u, u]; 0: standard normal
};

inline ModelEnv tiny_env(int64_t state_history = 2) {
  ModelEnv e;
  e.action_dim = 4;
  e.action_horizon = 5;
  e.state_dim = 3;
  e.state_history = state_history;
  e.cameras = {"observation.images.top"};
  e.camera_frames = 1;
  e.image_height = 16;
  e.image_width = 16;
  e.max_prompt_length = 6;
  e.vocab_size = 50;
  return e;
}

// Seeds torch's generator with `seed` first, so a (b, seed, options) triple is always the same batch.
inline Batch tiny_batch(int64_t b, uint64_t seed, const TinyBatchOptions& o = {}) {
  torch::manual_seed(seed);
  Batch batch;
  batch.size = b;
  batch.tensors["observation.state"] = torch::randn({b, o.state_history, 3});
  batch.tensors["observation.images.top"] = torch::rand({b, 1, 3, 16, 16}) * 2 - 1;
  batch.tensors["lang.tokens"] = torch::randint(0, 50, {b, 6}, torch::kLong);
  batch.tensors["lang.mask"] = o.ragged_prompt ? torch::arange(6).unsqueeze(0) < torch::randint(2, 7, {b, 1})
                                               : torch::ones({b, 6}, torch::kBool);
  batch.tensors["action"] = o.uniform_actions > 0
                                ? torch::rand({b, 5, 4}) * (2 * o.uniform_actions) - o.uniform_actions
                                : torch::randn({b, 5, 4});
  batch.tensors["action_is_pad"] = torch::zeros({b, 5}, torch::kBool);
  return batch;
}

// Adam on one batch for `steps` steps. first / last: the mean loss over the first / last `window`
// steps (flow losses are noisy: window 20; deterministic losses: window 1); metrics: the last step's.
struct OverfitResult {
  double first = 0;
  double last = 0;
  std::vector<std::pair<std::string, double>> metrics;
};
inline OverfitResult overfit(VLA& model, const Batch& batch, int steps, double lr, int window) {
  torch::optim::Adam opt(model.parameters(), torch::optim::AdamOptions(lr));
  OverfitResult r;
  for (int step = 0; step < steps; ++step) {
    opt.zero_grad();
    const ForwardOutput out = model.forward(batch);
    out.loss.backward();
    opt.step();
    if (step < window) r.first += out.loss.item<double>() / window;
    if (step >= steps - window) r.last += out.loss.item<double>() / window;
    r.metrics = out.metrics;
  }
  return r;
}

}  // namespace fluxvla::models::testing_fixtures
