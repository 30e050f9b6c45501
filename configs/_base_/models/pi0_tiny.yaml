# A pi0-pattern policy small enough to train on a 2-core CPU in minutes:
# vision + language prefix with bidirectional attention, action expert suffix,
# flow matching with x_t = (1-t) a + t eps, integrated from t=1 to t=0.
model:
  type: Pi0FlowMatching
  action_dim: 14
  state_dim: 14
  action_horizon: ${action_horizon}
  tokenizer:
    type: ByteLevelBPE
    tokenizer_path: assets/tokenizers/tiny_bpe   # tokenizer.json + tokenizer_config.json
  vision:
    type: ViT
    image_size: 96
    patch_size: 16
    width: 128
    depth: 2
  language:
    type: GemmaStyleDecoder
    width: 128
    depth: 2
    heads: 4
  action_expert:
    width: 128
    depth: 2
  num_denoising_steps: 10
