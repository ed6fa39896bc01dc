# One training run = one Hydra job.  Schemas: src/armrepro/config.py (typed; typos fail).
#   python -m armrepro algo=ddpg her=false strength=0.5 seed=3   # quick profile (profile=paper: the paper's budget)
#   python -m armrepro -m                       # the grid of conf/sweep/grid.yaml (seeds: profile.n_seeds,
#                                               #   strengths: conf/sweep/strengths/<profile>.yaml)
#   python -m armrepro -m profile=smoke         # smoke budget, the same grid with the smoke seed count
defaults:
  - base_config                 # schema first: everything below is merged into the typed Config
  - algo: td3
  - her: "true"                 # quoted: a bare true is a YAML bool, not the option name
  - profile: quick               # minutes; the published budget is profile=paper (params.yaml: the same default)
  - arm: default                # the paper's arm (docs/model.md); add conf/arm/<name>.yaml for your own
  - reading: []                 # readings of the paper's open points (conf/reading/, docs/fidelity.md): reading=[a,b]
  - sweep: grid                 # one grid; its seed axis follows profile.n_seeds
  - sweep/strengths: ${profile}  # the grid's strength axis, the profile's own (conf/sweep/strengths/<profile>.yaml)
  - override hydra/launcher: local   # armrepro.config.DEFAULT_LAUNCHER
  - override hydra/help: armrepro    # `python -m armrepro --help` (conf/hydra/help/armrepro.yaml)
  - override hydra/job_logging: stdout   # no Hydra log file: a skipped run must write nothing
  - _self_

# strength: the schema's default (armrepro.arm.params.DEFAULT_STRENGTH, 1.0); the study's values: sweep/strengths/<profile>.yaml
seed: 0
backend: batched                # the default everywhere (params.yaml, DVC, export, replay); backend=sb3: stable-baselines3
                                # a single run trains its one seed; in a sweep (-m) the seed=0 job trains the condition's seeds
torch_threads: 1                # 1 thread per run (docs/algorithms.md) (speed + bit-identical reruns)
progress_bar: null              # null = only when stderr is a TTY (false inside sweeps)
keep_stale: false               # true: keep finished runs trained by other code (labelled stale) instead of retraining
# out_root: the schema's default outputs/runs/${profile.name} (armrepro.paths.RUNS_ROOT): one root per profile;
#   the driver adds <backend>[/<variant>] below it

# env: see EnvConf defaults (src/armrepro/task/settings.py, paper values); override e.g. env.target_radius=0.05

hydra:
  output_subdir: null           # no .hydra/ per job: the run writes its own config.yaml (runs/driver.py)
  job:
    name: train
  callbacks:                    # a sweep's live line on stderr: runs done of total, speed, ETA
    progress:
      _target_: armrepro.runs.progress.SweepProgress
  # The run driver chooses each run's directory (armrepro.runs.identity.run_dir_of: variant
  # included), so Hydra must not create one per job. A single run's Hydra job directory is the
  # working directory, which exists: a run rejected by config validation leaves no directory behind.
  # A sweep's is the runs root (Hydra's sweeper writes multirun.yaml there before any job starts).
  run:
    dir: .
  sweep:
    dir: ${out_root}
    subdir: .
