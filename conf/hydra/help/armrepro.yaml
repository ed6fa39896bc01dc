# `python -m armrepro --help` (`--hydra-help` stays Hydra's own). The group choices come from the
# config groups ($APP_CONFIG_GROUPS) and the resolvers registered in armrepro.config (backends from
# the Backend enum, launchers from conf/hydra/launcher/), so they follow the code.
app_name: python -m armrepro

header: |
  ${hydra.help.app_name} [-m] [key=value ...]

  Train reaching controllers for the 2-joint, 6-muscle arm by the protocol of Crowder, Abreu &
  Kirsch (2021): DDPG or TD3, with or without hindsight experience replay (HER). Each run trains,
  evaluates its learning curve and saves its controller; finished runs are skipped, crashed ones resume.

footer: |
  Runs are written to ${out_root}/<backend>[/<variant>]/algo=.../her=.../strength=.../seed=.../
  (out_root=outputs/runs/<profile> by default; a <variant> directory holds runs with non-default
  settings such as env.target_radius=0.05). Each run has config.yaml, learning_curve.csv, model.zip,
  final_eval.mcap and done.json (written last).
  More: `--cfg job` prints the composed config, `--hydra-help` shows Hydra's own options.

template: |
  ${hydra.help.header}
  == Examples ==
    python -m armrepro                                        # one run: td3, HER, strength 1.0, seed 0, quick profile
    python -m armrepro algo=ddpg her=false strength=0.5 seed=3
    python -m armrepro profile=paper                          # the published budget (100 000 steps)
    python -m armrepro profile=smoke                          # seconds: checks that everything runs
    python -m armrepro -m                                     # the profile's whole grid (quick: 32 runs)
    python -m armrepro -m algo=ddpg,td3 her=true,false strength=0.5,1.0 'seed=range(0,8)'
    python -m armrepro -m backend=batched                     # the grid, each condition's seeds in one process
    python -m armrepro -m hydra/launcher=slurm hydra.launcher.partition=cpu   # the grid as a SLURM array

  == Config groups (group=choice) ==
  $APP_CONFIG_GROUPS
  hydra/launcher (with -m): ${armrepro.launchers:}

  == backend=<name> (a key; now: ${backend}) ==
  ${armrepro.backends:}

  == Keys (defaults with these overrides; set any as key=value, e.g. env.target_radius=0.05) ==
  $CONFIG
  ${hydra.help.footer}
