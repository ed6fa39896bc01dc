"""The study's plan: how a sweep's command line becomes its jobs (one expansion for the CLI, the progress line and
the stages), and ``python -m armrepro --plan``, which prints the runs and their cost without training."""
