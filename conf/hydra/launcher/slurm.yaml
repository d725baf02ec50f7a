# SLURM through submitit (hydra-submitit-launcher, `pip install -e '.[slurm]'`): one array job per batch of
# trials, `unified-run -m hydra/launcher=slurm hydra.launcher.partition=NAME ...` (docs/sweeps.md).
defaults:
  - submitit_slurm
partition: null               # the cluster's default partition; name one with hydra.launcher.partition=NAME
timeout_min: 240              # per trial; at the limit SLURM signals the job, which checkpoints and is requeued:
max_num_timeout: 3            # ... up to this many times, each resuming from its checkpoint (unified.sweeps)
signal_delay_s: 120           # USR1 this long before the time limit
cpus_per_task: ${threads}     # the run's torch threads
gpus_per_node: null           # e.g. 1 with device=cuda
mem_gb: 8
nodes: 1
tasks_per_node: 1
array_parallelism: 64         # trials running at once
submitit_folder: ${hydra.sweep.dir}/.submitit/%j   # submitit's job scripts and logs, inside the sweep folder
