# `python -m armrepro --help` (`--hydra-help` stays Hydra's own). Usage and examples first; the
# full config dump is behind `--cfg job`. The group choices come from the config groups
# ($APP_CONFIG_GROUPS) and the resolvers registered in armrepro.config (backends from the Backend
# enum, launchers from conf/hydra/launcher/), so they follow the code.
app_name: python -m armrepro

header: |
  usage: ${hydra.help.app_name} [-m] [key=value ...]

  Train reaching controllers for the 2-joint, 6-muscle arm by the protocol of Crowder, Abreu &
  Kirsch (2021): DDPG or TD3, with or without hindsight experience replay (HER). Each run trains,
  evaluates its learning curve and saves its controller; finished runs are skipped, crashed ones resume.

footer: |
  Runs are written to ${out_root}/<backend>[/<variant>]/algo=.../her=.../strength=.../seed=.../
  (a <variant> directory holds runs with non-default settings such as env.target_radius=0.05).
  Each run has config.yaml, learning_curve.csv, model.zip, final_eval.mcap and done.json (written last).
  More: `--cfg job` prints every key of the composed config (e.g. `${hydra.help.app_name} --cfg job
  algo=ddpg`), `--hydra-help` shows Hydra's own options.

template: |
  ${hydra.help.header}
  == Examples ==
    python -m armrepro                                        # one run: td3, HER, strength 1.0, seed 0, quick profile
    python -m armrepro algo=ddpg her=false strength=0.5 seed=3   # one run: seed 3 alone
    python -m armrepro profile=smoke                          # seconds: checks that everything runs
    python -m armrepro profile=paper                          # the published budget (100 000 steps)
    python -m armrepro -m                                     # the profile's whole grid (quick: 16 runs, 100 %)
    python -m armrepro -m algo=td3,ddpg her=true,false strength=0.5,1.0   # TD3 first: the longest jobs lead
    python -m armrepro backend=sb3 seed=3                     # stable-baselines3, the reference implementation
    python -m armrepro -m hydra/launcher=slurm hydra.launcher.partition=cpu   # the grid as a SLURM array

  == Defaults (with these overrides) ==
    backend: ${backend}
    profile: ${profile.name} (${profile.total_timesteps} steps, ${profile.n_seeds} seeds per condition)
    algo: ${algo.name}  her: ${hydra:runtime.choices.her}  strength: ${strength}  seed: ${seed}
    out_root: ${out_root}

  == Config groups (group=choice) ==
  $APP_CONFIG_GROUPS
  hydra/launcher (with -m): ${armrepro.launchers:}

  == backend=<name> ==
  ${armrepro.backends:}
  A single run trains the seed it names; in a sweep (-m) with backend=batched the seed=0 job trains
  the condition's seeds and the other seeds' jobs train nothing.

  ${hydra.help.footer}
