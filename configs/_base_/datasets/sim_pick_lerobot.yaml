# A LeRobot-format dataset recorded in the built-in MuJoCo pick task (14-dim bimanual layout),
# and the sample pipeline every pi0-pattern model of this size reads it through.
# `fluxvla data preview CONFIG` shows what the model sees; `fluxvla registry Transform` lists
# every transform and its options.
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
  stats_source: metadata                # the dataset's meta/stats.json
  transforms:
    - type: ResizeImages
      size: [96, 96]
      interpolation: area
    - type: NormalizeImages
      mode: minus_one_to_one
    - type: Normalize
      modes: {observation.state: mean_std, action: mean_std}
    - type: PromptTemplate
      template: raw_task
    - type: Tokenize
      tokenizer: {type: ByteLevelBPE, tokenizer_path: assets/tokenizers/tiny_bpe}
      max_length: 48
  collator:
    type: DictCollator
    stack: ['observation.*', 'action*', 'lang.*', episode_index, frame_index, index, timestamp]
  loader:
    batch_size: 8
    num_workers: 1
    shuffle: true
