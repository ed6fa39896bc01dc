# -m hydra/launcher=submitit_local : submitit's local executor (tests the SLURM code path without a
# cluster). The plugin's node of the same name is shadowed by this file, so every key of its
# schema (hydra_submitit_launcher.config.LocalQueueConf) is written out here.
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher
# One folder, no %j: submitit's local executor would also create a literal `%j` directory (its job
# controller makes the unsubstituted folder); the files in it are named <job id>_<task>_log.out / .err.
submitit_folder: outputs/.submitit/local
timeout_min: 60
cpus_per_task: 1
gpus_per_node: null
tasks_per_node: 1
mem_gb: null
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
