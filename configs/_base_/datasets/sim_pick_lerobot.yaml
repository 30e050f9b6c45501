# A LeRobot-format dataset recorded in the built-in MuJoCo pick task (14-dim bimanual layout).
fps: 30
action_horizon: 50
data:
  dataset:
    type: LeRobotDataset
    root: data/sim_pick
    delta_timestamps:
      observation.images.top: [0.0]
      observation.state: [0.0]
    action_horizon: ${action_horizon}   # action chunk: frames t .. t+H-1
    tolerance_s: 1.0e-4
  transforms:
    - type: DecodeImages
      keys: [observation.images.top]
    - type: ResizeImages
      size: [96, 96]
      interpolation: bilinear
    - type: NormalizeImages
      mode: minus_one_to_one
    - type: NormalizeStateAction
      mode: mean_std
      stats: ${data.dataset.root}/meta/stats.json
    - type: PromptTemplate
      template: raw_task
    - type: Tokenize
      tokenizer: ${model.tokenizer}
      max_length: 48
  loader:
    batch_size: 8
    num_workers: 1
    shuffle: true
