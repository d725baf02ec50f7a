# Ray (hydra-ray-launcher, `pip install -e '.[ray]'`): `unified-run -m hydra/launcher=ray_cluster ...`, each trial a
# Ray task holding ${threads} CPUs. By default an in-process Ray on this machine, listening on 127.0.0.1 only; join a
# cluster started with `ray start --head` through hydra.launcher.ray.init.address=auto
# +hydra.launcher.ray.init.object_store_memory=null (docs/sweeps.md). Trials run in Ray's own worker folders: a
# relative hydra.sweep.dir is taken from the folder the sweep was started in (unified.sweeps).
defaults:
  - ray                       # the plugin's schema (hydra/launcher=ray: its plain defaults)
ray:
  init:
    address: null             # null: start Ray in this process; auto: join the cluster running on this machine
    num_cpus: null            # null: every core (an in-process Ray)
    include_dashboard: false  # no web server
    _node_ip_address: 127.0.0.1
  remote:
    num_cpus: ${threads}      # CPUs a trial holds: the run's torch threads
