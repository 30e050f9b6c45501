// Writes a metrics.jsonl and a TensorBoard event file through train::MetricsLog for the Python
// reference test (tests/interop/test_train_metrics.py).
//   metrics_tool DIR STEPS   -> step s logs loss = 1 / (s + 1), lr = 1e-4 * s, grad_norm = 0.5 s
#include <cstdio>
#include <cstdlib>

#include "fluxvla/core/error.h"
#include "fluxvla/train/metrics_log.h"

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: metrics_tool DIR STEPS\n");
    return 2;
  }
  try {
    fluxvla::train::MetricsLog log(argv[1], /*tensorboard=*/true);
    const int steps = std::atoi(argv[2]);
    for (int s = 0; s < steps; ++s) {
      log.log(s, {{"loss", 1.0 / (s + 1)}, {"lr", 1e-4 * s}, {"grad_norm", 0.5 * s}});
    }
    std::printf("%s\n", log.events_path().c_str());
  } catch (const fluxvla::Error& e) {
    std::fprintf(stderr, "metrics_tool: %s\n", e.what());
    return 1;
  }
  return 0;
}
