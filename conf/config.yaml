# unified-run: the composed experiment. Pick one option per group on the command line,
# e.g. `unified-run env=catch algo=dqn network=cnn seed=1 train.frames=200000`.
defaults:
  - config_schema          # the typed schema (unified/config/settings.py): unknown keys and bad types fail early
  - env: cartpole_seed     # which environment (conf/env/)
  - algo: ppo              # which algorithm (conf/algo/)
  - network: auto          # which network family (conf/network/): auto = cnn for images, mlp for vectors
  - metrics: thesis        # the thesis's 1000-step reward windows (conf/metrics/)
  - logger: csv            # csv always; add rerun, tensorboard, wandb, mlflow: logger=[csv,rerun,tensorboard] (docs/loggers.md)
  - experiment: null       # optional preset over all groups, e.g. experiment=cartpole_dqn (conf/experiment/)
  - sweep: null            # optional sweep preset (with -m), e.g. sweep=cartpole_ppo (conf/sweep/, docs/sweeps.md)
  - override hydra/job_logging: unified  # no log file in the run folder; our output goes to the terminal (conf/hydra/job_logging/)
  - _self_

hydra:
  output_subdir: null      # the resolved config is written by unified itself (config.yaml), never over an earlier run
  callbacks:
    run_folders:           # checks values and the run folder before Hydra creates it (a refused command leaves none)
      _target_: unified.cli.RunFolders
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}_${unified.run_name:}   # ENV_ALGO (mode=eval / record: the checkpoint's run's)
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
    subdir: ${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [hydra/launcher, hydra/sweeper, sweep, hydra.launcher.n_jobs, progress, objective, objective_direction, trial.aggregate]  # a sweep re-scored by another objective keeps its folders
  help:
    app_name: unified-run
    header: |
      unified-run: train, evaluate and compare RL / IL agents (Hydra app).
      Usage: unified-run [group=option ...] [key=value ...]     sweep: unified-run -m algo=ppo,dqn seed=0,1,2
    footer: |
      Budgets: train.frames=INT train.seconds=FLOAT train.episodes=INT (whichever comes first).
      Other keys: mode=train|eval|record  record.frames=INT  checkpoint.load=PATH  resume=true  device=cpu|cuda|auto  seed=INT
      Presets: experiment=NAME (conf/experiment/) sets env, algo, network and their tuned values at once.
      Show the composed config: unified-run [overrides] --cfg job
    template: |
      ${hydra.help.header}
      == Groups (pick one option each; the schema/* groups are the typed schemas behind them) ==
      $APP_CONFIG_GROUPS
      == Config ==
      $CONFIG
      ${hydra.help.footer}
