# fluxvla::eval — evaluators on exported artifacts: offline action error, and closed-loop
# rollouts in the built-in simulator (SimEvaluator: episodes, workers, results, report).
# libtorch through the models it runs.
fluxvla_add_library(eval
  SOURCES
    closed_loop.cc
    closed_loop_evaluator.cc
    embodiment.cc
    env_bridge.cc
    episode_results.cc
    eval_env.cc
    mirrored_expert.cc
    offline_action_error.cc
    sharded_evaluation.cc
    sim_evaluator.cc
  PUBLIC_LIBS fluxvla::train fluxvla::sim fluxvla::serve fluxvla::io)
fluxvla_use_torch(fluxvla_eval)
