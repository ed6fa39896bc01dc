# Parameters of the DVC pipeline (dvc.yaml). `profile` selects the training budget, the seeds and the
# strengths of the sweep grid (conf/profile/*.yaml, conf/sweep/grid.yaml, conf/sweep/strengths/): paper = the published study (256 runs),
# quick = minutes on a laptop, smoke = seconds (tests). Each stage's dict is passed to its command
# as --key value flags (DVC dict unpacking; a false boolean is left out). This file is also the
# only source of the stages' defaults: `python -m armrepro.stages.<name>` run by hand reads the
# params.yaml of the working directory (or --params PATH); `--help` shows the values.
profile: quick
backend: batched         # training backend of the main study: batched | sb3 (the same algorithm; batched
                         # trains a condition's seeds together in one process: 9x faster on the paper
                         # profile in benchmarks/bench_pipeline.py's projection;
                         # sb3 = stable-baselines3, the reference: `dvc exp run -S backend=sb3`)
pipeline:
  allow-partial: false   # true: stages go on when runs are missing; the report then says so at its top
  keep-stale: false      # true: keep runs trained by older code instead of retraining them (the report labels them)
  allow-bad-inputs: false  # true: stages skip a run whose input (curve, model.zip, MCAP log) is unreadable
                           # instead of stopping; meta.json counts it and the report lists it at its top
workers:
  jobs: 2                # worker processes of the evaluation stages (one per core)
evaluate:
  n-reaches: 100         # paper §II.D: 100 reaches per evaluation
  radius: 0.075          # m, paper §II.B
shrink_target:
  n-reaches: 100
  radii: [0.075, 0.05, 0.025, 0.0125, 0.00625]   # m, paper §II.E
coactivation:
  min-success: 0.9       # paper §II.D: controllers with > 90 % final success
  active: 0.1            # a muscle is active above 10 % (paper §II.D)
  low: 0.05              # paper §III.D: share of commands below 5 % ...
  high: 0.95             # ... or above 95 %
behaviour:               # what the final controllers do (paper §IV.A; armrepro.analysis.behaviour)
  reaching-min: 0.9      # share of targets acquired that counts as reaching ("nearly 100 %")
  still-path: 0.02       # m: median hand path per reach below this is a still hand
  stop-share: 0.5        # share of steps with a joint on its limit that makes a still hand "parked"
robustness:              # how robust is "trained"? every final controller on independent target sequences
  n-sequences: 0         # sequences per controller (seeds: armrepro.stages.robustness.sequence_seed); 0 = off
                         # (quick default: the first report in 5 min); paper: 10
  n-reaches: 100         # reaches per sequence, as the main evaluation (radius: evaluate.radius)
extra_training:          # paper §IV.A: borderline and failed controllers of the main study trained on (stages/extra_training.py)
  max-per-class: 0       # controllers per class (failed, borderline), condition and strength; 0 = off (quick default); paper: 3
  extra-fraction: 1.0    # extra steps as a fraction of the profile's budget (paper profile: +100 000 steps)
  borderline-max: 0.9    # final success above 0 and below this is borderline ("some targets")
sensitivity:             # the readings of the paper's open points, each trained beside a baseline of the same budget
                         # (stages/sensitivity.py; docs/fidelity.md). The budget: n-seeds x 4 conditions x strengths
                         # x (1 + readings) runs of the profile (a reading that changes nothing for a condition
                         # reuses the baseline's runs). Paper profile, 8 seeds, 100 %: 52 condition batches, ≈ 4.0 h on 2 cores (projected from measured batches: docs/timing.md).
  n-seeds: 0             # seeds per condition and study; 0 = no sensitivity study (the quick default); paper study: 8
  strengths: [1.0]       # fractions of F_max
  readings: [shared-hparams, action-noise, reward-replace, reward-entry, relabel-penalty, euler-single-step,
             activation-15-50, activation-50-66, das3-hill, joint-damping, soft-joint-limits,
             clamp-stops, eval-from-training]   # a+b: two readings studied together
  more: []               # larger budgets for readings that move a number: READING=SEEDS[@S1,S2], e.g.
                         # "joint-damping=16@0.5,1.0" (quoted: a flow list splits at the comma; the baseline then covers every budget); [] = none
  combination: []       # readings trained together on the profile's whole grid (paper: 256 runs, 108 min on 2 cores measured), the
                         # candidate default, shown beside the main study; [] = none. Choose it from the readings study
  alone: []              # readings trained at READING=SEEDS[@S1,S2] with no baseline of their own, judged against the
                         # main study's runs of the same seeds: the paper-literal factorial's cells, e.g.
                         # ["euler-single-step=16@0.5,1.0"] (quoted, as in `more`); [] = none
  root: outputs/sensitivity  # its runs (runs/<profile>/<backend>/...) and tables (<profile>/<backend>/...)
  main-outputs: outputs    # the main study's outputs root: a run it has trained with the same config and code
                           # (the baseline's seeds are its seeds 0 .. n-1) is copied, not trained again
report:
  dpi: 110               # figure resolution (PNG dots per inch)
reference:               # backend comparison (report: "Training backends compared")
  backend: sb3           # the backend the main study does NOT use (main study with backend=sb3: batched)
  algos: [ddpg, td3]     # compared with HER
  strength: 1.0
  n-seeds: 0             # reference seeds per condition; 0 = no comparison (quick default); >= 16 for a test
