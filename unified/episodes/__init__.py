"""Greedy episodes of a trained policy and how they are drawn in Rerun: `replayer` plays them and keeps what each
step shows (observation, scene, action, reward, value estimates), `scenes` draws an env copy from what its family
declares, `drawing` logs an episode and the views to watch it. The loop hands episodes to the loggers; the
replay command (unified.replay) writes them to a recording."""
