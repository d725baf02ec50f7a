# @package _global_
# Optuna with a study that survives the sweep (hydra-optuna-sweeper, `pip install -e '.[hpo]'`):
#   unified-run -m hydra/sweeper=optuna_study objective=KEY 'algo.lr=tag(log,interval(1e-4,1e-2))' ...   (docs/sweeps.md)
# The plugin's sweeper (hydra/sweeper=optuna: an in-memory study) as unified.sweeps.OptunaSweeper: the study is a
# sqlite file in the sweep folder, so the same command into the same hydra.sweep.dir continues it, running only the
# trials n_trials still lacks (the killed ones first, resumed in their own folders).
defaults:
  - optuna@hydra.sweeper      # the plugin's schema and sampler (hydra/sweeper/sampler: tpe | random | cmaes | grid | ...)
hydra:
  callbacks:
    optuna_study:             # registers unified.sweeps.OptunaSweeper with Hydra before the sweep starts
      _target_: unified.sweeps.OptunaStudy
  sweeper:
    _target_: hydra_plugins.unified_sweeps.OptunaSweeper
    direction: ${objective_direction}   # maximize | minimize the trial's value (objective=KEY; trial.aggregate of its seeds)
    storage: sqlite:///${hydra.sweep.dir}/optuna.db
    study_name: unified
    n_trials: 20              # trials in all, counting those of the runs it continues
    n_jobs: 1                 # trials asked per batch; a parallel launcher (joblib, slurm, ray) runs a batch at once
    max_failure_rate: 1.0     # a failing trial does not stop the others; the sweep exits non-zero at its end
