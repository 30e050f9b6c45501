# Closed-loop evaluation on LIBERO-Spatial through the environment bridge, for a user who has
# hf-libero and its scene assets installed (they cannot be fetched on this project's machines, so
# this config is untested here; docs/eval.md). LIBERO's conventions: 10 no-op steps with the
# gripper open, 220-step horizon (from the server's spec), 50 fixed initial states per task,
# images rotated 180 degrees and the 8-D state built by tools/envbridge/libero_adapter.py.
#   fluxvla eval ARTIFACT --config configs/eval/libero_spatial.yaml --set eval.server='[PYTHON, ...]'
eval:
  type: EnvBridgeEvaluator
  server: [python3, tools/envbridge/envbridge_server.py, --bind, "{endpoint}", --env, "libero:libero_spatial"]
  startup_timeout_ms: 300000
  trials: 50
  settle_steps: 10
  noop_action: [0, 0, 0, 0, 0, 0, -1]
  execute_steps: 5
  workers: 2
  videos: 2
  video_camera: agentview
