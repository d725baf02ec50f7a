# Any DeepMind Control Suite task (unified/envs/dmc.py): `env=dmc env.domain=walker env.task=walk`,
# state vectors by default, camera frames with `env.pixels=true` (84x84 grayscale).
defaults:
  - /schema/env/dmc@_here_
  - _self_
name: dmc-${.domain}-${.task}  # e.g. dmc-cheetah-run in run folders and tables
domain: cheetah
task: run
num_envs: 8
