# Closed-loop evaluation of an ALOHA policy in gym-aloha's own transfer-cube env (its MuJoCo 3
# scene, reward and success) through the environment bridge (docs/eval.md):
#   fluxvla eval runs/mlp_state_aloha_transfer_cube/artifact --config configs/eval/gym_aloha_transfer_cube.yaml
# The server runs in a venv with gym-aloha (scripts/test creates build/venv-envbridge from
# tools/envbridge/requirements.txt). --no-pixels: the policy is state-based (joints + the cube
# pose gym-aloha's physics reports), so the env's camera renders are skipped.
eval:
  type: EnvBridgeEvaluator
  server: [build/venv-envbridge/bin/python, tools/envbridge/envbridge_server.py, --bind, "{endpoint}",
           --env, "gym_aloha:AlohaTransferCube-v0", --no-pixels]
  tasks: [AlohaTransferCube-v0]
  observation_keys: {agent_pos: observation.state}
  trials: 20
  execute_steps: 10
  workers: 2
