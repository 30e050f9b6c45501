# pi0-style sample pipeline timed by bench/data/pipeline_bench.py (docs/benchmarks.md): two cameras,
# state, a 50-step action chunk, pi0.5's task+state prompt tokenized to 48 ids. The bench writes
# the dataset and the tokenizer and points the config at them with --set:
#   --set data.dataset.root=DIR --set tokenizer_path=FILE
fps: 30
action_horizon: 50
tokenizer_path: tokenizer.json   # HF tokenizer.json of a byte-level BPE
data:
  dataset:
    type: LeRobotDataset
    root: data/bench_pi0
    delta_timestamps:
      observation.images.top: [0.0]
      observation.images.wrist: [0.0]
      observation.state: [0.0]
    action_horizon: ${action_horizon}   # action chunk: frames t .. t+H-1
    tolerance_s: 1.0e-4
  stats_source: compute
  transforms:
    - type: Normalize
      modes: {observation.state: mean_std, action: quantile}
    - type: PadDim
      dims: {observation.state: 32, action: 32}
    - type: ResizeImages
      size: [224, 224]
      interpolation: bilinear
    - type: NormalizeImages
      mode: minus_one_to_one
    - type: PromptTemplate
      template: task_state
    - type: Tokenize
      tokenizer: {type: ByteLevelBPE, tokenizer_path: '${tokenizer_path}'}
      max_length: 48
      add_bos: false                   # the bench tokenizer has no BOS token
  collator:
    type: DictCollator
    stack: [observation.*, action*, lang.*, episode_index, frame_index, index, timestamp]
  loader:
    batch_size: 8
    num_workers: 0
    shuffle: true
    seed: 0
