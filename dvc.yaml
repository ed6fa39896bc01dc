# train -> evaluate -> shrink-target -> coactivation -> behaviour -> robustness -> report   (parameters: params.yaml)
# train -> evaluate -> extra-training -> report: the paper's extra-training experiment (extra_training.max-per-class > 0)
# sensitivity -> report: the readings study (sensitivity.n-seeds > 0; its own runs and tables under sensitivity.root)
# train-reference -> backend-compare -> report: the optional backend comparison (reference.n-seeds > 0)
#   dvc repro                       the profile and backend in params.yaml (quick, batched by default)
#   dvc exp run -S profile=smoke    the whole pipeline on the smoke profile (seconds per run)
#   another profile: edit `profile:` in params.yaml (or `dvc exp run -S profile=paper`)
# Runs live in outputs/runs/<profile>/<backend>/, every stage's tables in outputs/<profile>/<backend>/.
# train writes the study's plan first (outputs/runs/<profile>/<backend>/plan.json: every run, its config, directory,
# job and cost; armrepro.study), inside its own output; the stages read their runs from it (docs/pipeline.md).
# Dependencies are whole packages: a stage depends on every package it imports (tests/test_dvc_deps.py).
# Boolean options (pipeline.allow-partial, pipeline.keep-stale, pipeline.allow-bad-inputs) are not on
# the command lines: DVC renders a false one as nothing, and the double space that leaves does not
# survive dvc.lock (every `dvc status` would then report a changed command). The stages read them
# from params.yaml, which they list as a params dependency.
# A code change reruns `train`, whose sweep retrains the runs the change made stale (their code
# fingerprint differs) and skips the others; pipeline.keep-stale: true keeps them, labelled stale.
stages:
  train:
    cmd: python -m armrepro -m profile=${profile} backend=${backend} keep_stale=${pipeline.keep-stale}
    deps:
      - conf
      - src/armrepro/__main__.py
      - src/armrepro/config
      - src/armrepro/paths.py
      - src/armrepro/study/__init__.py
      - src/armrepro/study/sweep.py
      - src/armrepro/study/plan.py
      - src/armrepro/study/spec.py
      - src/armrepro/study/expand.py
      - src/armrepro/study/store.py
      - src/armrepro/algorithms.py
      - src/armrepro/version.py
      - src/armrepro/publish/__init__.py
      - src/armrepro/publish/tables.py
      - src/armrepro/storage
      - src/armrepro/logs
      - src/armrepro/arm
      - src/armrepro/task
      - src/armrepro/rl
      - src/armrepro/batched
      - src/armrepro/runs
      - src/armrepro/validation
    params:
      - profile
      - backend
      - pipeline.keep-stale
    outs:
      - outputs/runs/${profile}/${backend}:
          persist: true      # finished runs are skipped, crashed ones resume
          cache: false
  train-reference:
    cmd: python -m armrepro.stages.train_reference --profile ${profile} ${workers} ${reference}
    deps:
      - conf
      - src/armrepro/__main__.py
      - src/armrepro/config
      - src/armrepro/paths.py
      - src/armrepro/study/__init__.py
      - src/armrepro/study/sweep.py
      - src/armrepro/study/plan.py
      - src/armrepro/study/spec.py
      - src/armrepro/study/expand.py
      - src/armrepro/study/store.py
      - src/armrepro/algorithms.py
      - src/armrepro/version.py
      - src/armrepro/publish/__init__.py
      - src/armrepro/publish/tables.py
      - src/armrepro/storage
      - src/armrepro/logs
      - src/armrepro/arm
      - src/armrepro/task
      - src/armrepro/rl
      - src/armrepro/batched
      - src/armrepro/runs
      - src/armrepro/cli/__init__.py
      - src/armrepro/cli/overrides.py
      - src/armrepro/validation
      - src/armrepro/stages
    params:
      - profile
      - reference
    outs:
      - outputs/runs/${profile}-reference:
          persist: true
          cache: false
  backend-compare:
    cmd: python -m armrepro.stages.backend_compare --profile ${profile} --main-backend ${backend} ${workers} ${reference} ${evaluate}
    deps:
      - outputs/runs/${profile}-reference
      - conf
      - src/armrepro/config
      - src/armrepro/paths.py
      - src/armrepro/study/__init__.py
      - src/armrepro/study/sweep.py
      - src/armrepro/study/spec.py
      - src/armrepro/study/expand.py
      - src/armrepro/study/store.py
      - src/armrepro/algorithms.py
      - src/armrepro/version.py
      - src/armrepro/publish/__init__.py
      - src/armrepro/publish/tables.py
      - src/armrepro/storage
      - src/armrepro/logs
      - src/armrepro/arm
      - src/armrepro/task
      - src/armrepro/rl
      - src/armrepro/batched
      - src/armrepro/runs
      - src/armrepro/cli/__init__.py
      - src/armrepro/cli/overrides.py
      - src/armrepro/stages
    params:
      - profile
      - backend
      - pipeline
      - workers
      - reference
      - evaluate
    outs:
      - outputs/${profile}/${backend}/backend_compare:
          cache: false
  evaluate:
    cmd: python -m armrepro.stages.evaluate --profile ${profile} --backend ${backend} ${workers} ${evaluate}
    deps:
      - outputs/runs/${profile}/${backend}
      - conf
      - src/armrepro/config
      - src/armrepro/paths.py
      - src/armrepro/study/__init__.py
      - src/armrepro/study/sweep.py
      - src/armrepro/study/spec.py
      - src/armrepro/study/expand.py
      - src/armrepro/study/store.py
      - src/armrepro/algorithms.py
      - src/armrepro/version.py
      - src/armrepro/publish/__init__.py
      - src/armrepro/publish/tables.py
      - src/armrepro/storage
      - src/armrepro/logs
      - src/armrepro/arm
      - src/armrepro/task
      - src/armrepro/rl
      - src/armrepro/batched
      - src/armrepro/runs
      - src/armrepro/stages
    params:
      - profile
      - backend
      - pipeline
      - workers
      - evaluate
    outs:
      - outputs/${profile}/${backend}/eval:
          cache: false
  shrink-target:
    cmd: python -m armrepro.stages.shrink_target --profile ${profile} --backend ${backend} ${workers} ${shrink_target}
    deps:
      - outputs/runs/${profile}/${backend}
      - conf
      - src/armrepro/config
      - src/armrepro/paths.py
      - src/armrepro/study/__init__.py
      - src/armrepro/study/sweep.py
      - src/armrepro/study/spec.py
      - src/armrepro/study/expand.py
      - src/armrepro/study/store.py
      - src/armrepro/algorithms.py
      - src/armrepro/version.py
      - src/armrepro/publish/__init__.py
      - src/armrepro/publish/tables.py
      - src/armrepro/storage
      - src/armrepro/logs
      - src/armrepro/arm
      - src/armrepro/task
      - src/armrepro/rl
      - src/armrepro/batched
      - src/armrepro/runs
      - src/armrepro/stages
    params:
      - profile
      - backend
      - pipeline
      - workers
      - shrink_target
    outs:
      - outputs/${profile}/${backend}/shrink_target:
          cache: false
  coactivation:
    cmd: python -m armrepro.stages.coactivation --profile ${profile} --backend ${backend} ${coactivation}
    deps:
      - outputs/${profile}/${backend}/eval
      - outputs/runs/${profile}/${backend}/plan.json   # the study's plan (inside train's output)
      - conf
      - src/armrepro/config
      - src/armrepro/paths.py
      - src/armrepro/study/__init__.py
      - src/armrepro/study/sweep.py
      - src/armrepro/study/spec.py
      - src/armrepro/study/expand.py
      - src/armrepro/study/store.py
      - src/armrepro/algorithms.py
      - src/armrepro/version.py
      - src/armrepro/publish/__init__.py
      - src/armrepro/publish/tables.py
      - src/armrepro/storage
      - src/armrepro/logs
      - src/armrepro/arm
      - src/armrepro/task
      - src/armrepro/rl
      - src/armrepro/batched
      - src/armrepro/runs
      - src/armrepro/stages
    params:
      - profile
      - backend
      - pipeline
      - coactivation
    outs:
      - outputs/${profile}/${backend}/coactivation:
          cache: false
  behaviour:
    cmd: python -m armrepro.stages.behaviour --profile ${profile} --backend ${backend} ${behaviour}
    deps:
      - outputs/${profile}/${backend}/eval
      - outputs/runs/${profile}/${backend}/plan.json   # the study's plan (inside train's output)
      - conf
      - src/armrepro/config
      - src/armrepro/paths.py
      - src/armrepro/study/__init__.py
      - src/armrepro/study/sweep.py
      - src/armrepro/study/spec.py
      - src/armrepro/study/expand.py
      - src/armrepro/study/store.py
      - src/armrepro/algorithms.py
      - src/armrepro/version.py
      - src/armrepro/publish/__init__.py
      - src/armrepro/publish/tables.py
      - src/armrepro/storage
      - src/armrepro/logs
      - src/armrepro/arm
      - src/armrepro/task
      - src/armrepro/rl
      - src/armrepro/batched
      - src/armrepro/runs
      - src/armrepro/stages
      - src/armrepro/analysis/__init__.py
      - src/armrepro/analysis/behaviour.py
    params:
      - profile
      - backend
      - pipeline
      - behaviour
    outs:
      - outputs/${profile}/${backend}/behaviour:
          cache: false
  robustness:
    cmd: python -m armrepro.stages.robustness --profile ${profile} --backend ${backend} ${workers} --radius ${evaluate.radius} ${robustness}
    deps:
      - outputs/runs/${profile}/${backend}
      - outputs/${profile}/${backend}/eval
      - conf
      - src/armrepro/config
      - src/armrepro/paths.py
      - src/armrepro/study/__init__.py
      - src/armrepro/study/sweep.py
      - src/armrepro/study/spec.py
      - src/armrepro/study/expand.py
      - src/armrepro/study/store.py
      - src/armrepro/algorithms.py
      - src/armrepro/version.py
      - src/armrepro/publish/__init__.py
      - src/armrepro/publish/tables.py
      - src/armrepro/storage
      - src/armrepro/logs
      - src/armrepro/arm
      - src/armrepro/task
      - src/armrepro/rl
      - src/armrepro/batched
      - src/armrepro/runs
      - src/armrepro/stages
    params:
      - profile
      - backend
      - pipeline
      - workers
      - evaluate.radius
      - robustness
    outs:
      - outputs/${profile}/${backend}/robustness:
          cache: false
  extra-training:
    cmd: python -m armrepro.stages.extra_training --profile ${profile} --backend ${backend} ${workers} ${extra_training}
    deps:
      - outputs/runs/${profile}/${backend}
      - outputs/${profile}/${backend}/eval
      - conf
      - src/armrepro/config
      - src/armrepro/paths.py
      - src/armrepro/study/__init__.py
      - src/armrepro/study/sweep.py
      - src/armrepro/study/spec.py
      - src/armrepro/study/expand.py
      - src/armrepro/study/store.py
      - src/armrepro/algorithms.py
      - src/armrepro/version.py
      - src/armrepro/publish/__init__.py
      - src/armrepro/publish/tables.py
      - src/armrepro/storage
      - src/armrepro/logs
      - src/armrepro/arm
      - src/armrepro/task
      - src/armrepro/rl
      - src/armrepro/batched
      - src/armrepro/runs
      - src/armrepro/stages
    params:
      - profile
      - backend
      - pipeline
      - workers
      - extra_training
    outs:
      - outputs/runs/${profile}-extra/${backend}:
          persist: true      # finished extensions are skipped
          cache: false
      - outputs/${profile}/${backend}/extra_training:
          cache: false
  sensitivity:
    cmd: python -m armrepro.stages.sensitivity --profile ${profile} --backend ${backend} ${workers} ${sensitivity}
    deps:
      - conf
      - src/armrepro/__main__.py
      - src/armrepro/config
      - src/armrepro/paths.py
      - src/armrepro/study/__init__.py
      - src/armrepro/study/sweep.py
      - src/armrepro/study/spec.py
      - src/armrepro/study/expand.py
      - src/armrepro/study/store.py
      - src/armrepro/algorithms.py
      - src/armrepro/version.py
      - src/armrepro/publish/__init__.py
      - src/armrepro/publish/tables.py
      - src/armrepro/storage
      - src/armrepro/logs
      - src/armrepro/arm
      - src/armrepro/task
      - src/armrepro/rl
      - src/armrepro/batched
      - src/armrepro/runs
      - src/armrepro/stages
      - src/armrepro/analysis/__init__.py
      - src/armrepro/analysis/behaviour.py
    params:
      - profile
      - backend
      - pipeline
      - workers
      - evaluate
      - shrink_target
      - coactivation
      - behaviour
      - robustness
      - sensitivity
    outs:
      - ${sensitivity.root}/runs/${profile}/${backend}:
          persist: true      # finished runs are skipped, crashed ones resume
          cache: false
      - ${sensitivity.root}/${profile}/${backend}:
          cache: false
  report:
    cmd: python -m armrepro.stages.report --profile ${profile} --backend ${backend} ${report}
    deps:
      - outputs/${profile}/${backend}/eval
      - outputs/${profile}/${backend}/shrink_target
      - outputs/${profile}/${backend}/coactivation
      - outputs/${profile}/${backend}/behaviour
      - outputs/${profile}/${backend}/robustness
      - outputs/${profile}/${backend}/backend_compare
      - outputs/${profile}/${backend}/extra_training
      - ${sensitivity.root}/${profile}/${backend}
      - conf
      - src/armrepro/config
      - src/armrepro/paths.py
      - src/armrepro/study/__init__.py
      - src/armrepro/study/sweep.py
      - src/armrepro/study/spec.py
      - src/armrepro/study/expand.py
      - src/armrepro/study/store.py
      - src/armrepro/algorithms.py
      - src/armrepro/version.py
      - src/armrepro/publish/__init__.py
      - src/armrepro/publish/tables.py
      - src/armrepro/storage
      - src/armrepro/logs
      - src/armrepro/arm
      - src/armrepro/task
      - src/armrepro/rl
      - src/armrepro/batched
      - src/armrepro/runs
      - src/armrepro/stages
      - src/armrepro/analysis/__init__.py
      - src/armrepro/analysis/behaviour.py
      - src/armrepro/report
    params:
      - profile
      - backend
      - pipeline
      - report
      - sensitivity.root
    outs:
      - outputs/${profile}/${backend}/report.md:
          cache: false
      - outputs/${profile}/${backend}/figures:
          cache: false
