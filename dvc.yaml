# train -> evaluate -> shrink-target -> coactivation -> report   (parameters: params.yaml)
# train-reference -> backend-compare -> report: the optional backend comparison (reference.n-seeds > 0)
#   dvc repro                       the profile in params.yaml (quick by default)
#   another profile: edit `profile:` in params.yaml (or `dvc exp run -S profile=paper`)
stages:
  train:
    cmd: python -m armrepro -m profile=${profile} backend=${backend}
    deps:
      - conf
      - src/armrepro/arm
      - src/armrepro/task
      - src/armrepro/rl
      - src/armrepro/runs
      - src/armrepro/batched
      - src/armrepro/config.py
      - src/armrepro/__main__.py
    params:
      - profile
      - backend
    outs:
      - outputs/runs/${profile}:
          persist: true      # finished runs are skipped, crashed ones resume
          cache: false
  train-reference:
    cmd: python -m armrepro.stages.train_reference --profile ${profile} ${workers} ${reference}
    deps:
      - conf
      - src/armrepro/arm
      - src/armrepro/task
      - src/armrepro/rl
      - src/armrepro/runs
      - src/armrepro/batched
      - src/armrepro/config.py
      - src/armrepro/__main__.py
      - src/armrepro/stages/train_reference.py
    params:
      - profile
      - reference
    outs:
      - outputs/runs/${profile}-reference:
          persist: true
          cache: false
  backend-compare:
    cmd: python -m armrepro.stages.backend_compare --profile ${profile} ${workers} ${reference} ${evaluate}
    deps:
      - outputs/runs/${profile}-reference
      - src/armrepro/stages/backend_compare.py
      - src/armrepro/stages/train_reference.py
      - src/armrepro/stages/evaluate.py
      - src/armrepro/stages/common.py
      - src/armrepro/stages/grid.py
      - src/armrepro/tables.py
      - src/armrepro/runs/evaluation.py
    params:
      - profile
      - workers
      - reference
      - evaluate
    outs:
      - outputs/backend_compare:
          cache: false
  evaluate:
    cmd: python -m armrepro.stages.evaluate --profile ${profile} ${pipeline} ${workers} ${evaluate}
    deps:
      - outputs/runs/${profile}
      - src/armrepro/stages/evaluate.py
      - src/armrepro/stages/common.py
      - src/armrepro/stages/grid.py
      - src/armrepro/tables.py
      - src/armrepro/runs/evaluation.py
      - src/armrepro/logs
    params:
      - profile
      - pipeline
      - workers
      - evaluate
    outs:
      - outputs/eval:
          cache: false
  shrink-target:
    cmd: python -m armrepro.stages.shrink_target --profile ${profile} ${pipeline} ${workers} ${shrink_target}
    deps:
      - outputs/runs/${profile}
      - src/armrepro/stages/shrink_target.py
      - src/armrepro/stages/common.py
      - src/armrepro/stages/grid.py
      - src/armrepro/tables.py
      - src/armrepro/runs/evaluation.py
    params:
      - profile
      - pipeline
      - workers
      - shrink_target
    outs:
      - outputs/shrink_target:
          cache: false
  coactivation:
    cmd: python -m armrepro.stages.coactivation ${coactivation}
    deps:
      - outputs/eval
      - src/armrepro/stages/coactivation.py
      - src/armrepro/tables.py
      - src/armrepro/logs
    params:
      - coactivation
    outs:
      - outputs/coactivation:
          cache: false
  report:
    cmd: python -m armrepro.stages.report ${pipeline} ${report}
    deps:
      - outputs/eval
      - outputs/shrink_target
      - outputs/coactivation
      - outputs/backend_compare
      - src/armrepro/report
      - src/armrepro/stages/report.py
      - src/armrepro/tables.py
    params:
      - pipeline
      - report
    outs:
      - outputs/report.md:
          cache: false
      - outputs/figures:
          cache: false
