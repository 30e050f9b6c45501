# AdamW with linear warmup and cosine decay; no weight decay on norms and biases.
train:
  max_steps: 2000
  optimizer:
    type: AdamW
    lr: 3.0e-4
    betas: [0.9, 0.95]
    weight_decay: 0.01
  scheduler:
    type: WarmupCosine
    warmup_steps: 100
    min_lr_ratio: 0.1
  grad_clip_norm: 1.0
