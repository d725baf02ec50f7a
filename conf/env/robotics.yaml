# gymnasium-robotics goal tasks (unified/envs/robotics.py): `env=robotics env.id=FetchReach-v4`,
# AntMaze_UMaze-v5, PointMaze_UMaze-v3, ...; observation ++ desired_goal in one vector.
defaults:
  - /schema/env/robotics@_here_
  - _self_
name: ${.id}  # the task id in run folders and tables
id: PointMaze_UMaze-v3
num_envs: 8
