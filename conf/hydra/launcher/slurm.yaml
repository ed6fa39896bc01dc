# -m hydra/launcher=slurm : one SLURM array job per sweep (submitit). The launcher blocks until all
# jobs finish: run it inside tmux or its own allocation, on a shared filesystem.
# Site-specific keys (partition, account, qos, ...) are overridden on the command line.
defaults:
  - submitit_slurm
submitit_folder: outputs/.submitit/%j    # outside outputs/runs (DVC out): job ids would change its hash
timeout_min: 60                          # one paper run: ~5-10 min on 1 core
cpus_per_task: 1                         # torch_threads = 1 per run
mem_gb: 2
partition: null
array_parallelism: 64
