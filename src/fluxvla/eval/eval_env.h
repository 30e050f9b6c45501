// EvalEnv: what a closed-loop episode needs from an environment, whether it is the built-in
// simulator (SimEvalEnv, in process) or an external benchmark behind the environment bridge
// (BridgeEvalEnv, env_bridge.h). One episode loop (closed_loop.h) drives both.
//
// reset(seed) starts an episode (the seed fixes its initial state); observe() fills the current
// observation (cameras uint8 [H, W, 3] as observation.images.<name>, observation.state, task,
// other keys the env offers); step() applies one action of info().action_dim values for one
// control period and reports the env's own reward and success; frame() gives a video frame of
// the current state from `camera` (a rendered camera or an observation image). state_digest()
// fingerprints the current state (for determinism audits).
// step() throws EnvStepError when the environment itself fails during the episode (a physics
// blow-up in a benchmark env): that episode ends as a failure with the message and evaluation
// goes on (the next reset starts clean). Any other exception is fatal to the worker.
// Not thread-safe: one EvalEnv per control loop.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "fluxvla/core/error.h"
#include "fluxvla/core/sample.h"

namespace fluxvla::sim {
class Env;
}

namespace fluxvla::eval {

class EnvStepError : public Error {
 public:
  using Error::Error;
};

struct EvalEnvInfo {
  std::string name;
  std::string suite;
  int64_t action_dim = 0;
  int64_t horizon = 0;  // control steps before an episode fails
  double control_hz = 0;
  std::vector<std::string> video_cameras;  // cameras frame() accepts; the first is the default
};

struct EvalStep {
  double reward = 0;
  bool success = false;
  bool done = false;  // the env ended the episode (success, its own time limit, termination)
};

class EvalEnv {
 public:
  virtual ~EvalEnv() = default;
  virtual const EvalEnvInfo& info() const = 0;
  virtual void reset(uint64_t seed) = 0;
  virtual void observe(Sample* out) = 0;
  virtual EvalStep step(std::span<const double> action) = 0;
  virtual void frame(const std::string& camera, Array* rgb) = 0;
  virtual std::string instruction() const = 0;
  virtual std::string state_digest() const = 0;
  // The action that holds the robot still given the last executed one (empty before the
  // first): default, the last action (zeros before the first).
  virtual void hold_action(std::vector<double>* last);
};

// FNV-1a 64 over raw bytes, as 16 hex digits (state digests).
class Fnv1a {
 public:
  void add(const void* data, size_t size);
  std::string hex() const;

 private:
  uint64_t h_ = 0xcbf29ce484222325ull;
};

// The built-in simulator: frame() renders the camera; the digest covers qpos and qvel.
class SimEvalEnv final : public EvalEnv {
 public:
  explicit SimEvalEnv(std::unique_ptr<sim::Env> env);
  ~SimEvalEnv() override;
  const EvalEnvInfo& info() const override { return info_; }
  void reset(uint64_t seed) override;
  void observe(Sample* out) override;
  EvalStep step(std::span<const double> action) override;
  void frame(const std::string& camera, Array* rgb) override;
  std::string instruction() const override;
  std::string state_digest() const override;
  void hold_action(std::vector<double>* last) override;  // sim::hold_action

 private:
  std::unique_ptr<sim::Env> env_;
  EvalEnvInfo info_;
};

}  // namespace fluxvla::eval
