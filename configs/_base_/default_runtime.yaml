# Settings shared by every experiment: seeds, logging, checkpointing, thread policy.
seed: 42
run:
  name: ${experiment}
  root: runs
train:
  type: Trainer          # single process, or data-parallel with --nproc N
  seed: ${seed}
  log_every_steps: 10
  checkpoint:
    every_steps: 500
    keep_last: 2
  threads:
    intra_op: 1          # torch and OpenBLAS fight over 2 cores; one thread measured fastest
  eval_after_train: true
