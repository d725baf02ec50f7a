"""Replays: what a trained agent does, as a Rerun recording (docs/replays.md).

    unified-replay RUN_DIR_OR_CHECKPOINT [episodes=N] [out=FILE.rrd] [seed=INT] [max_steps=INT]

rebuilds the run's env and algorithm from its config.yaml, loads the policy of its newest
checkpoint (or of the checkpoint folder given) with `torch.load(weights_only=True)`, plays N
greedy episodes (ExplorationType.DETERMINISTIC, eval mode) on one env copy and writes
<run>/replay.rrd (replay_1.rrd, ... when that exists: nothing is overwritten). `rerun FILE.rrd`
opens it laid out to watch. During training, `logger=rerun logger.replay_every=N` draws one such
episode into the run's recording.rrd every N frames with the same code.

Modules, top to bottom:
  - scenes: how an env copy's state is drawn, from what its family declares
    (unified.envs.base.scene_spec): MuJoCo envs (BallBalance, gymnasium MuJoCo and robotics,
    dm_control) as 3D primitives built from the model's geoms, moved by their bodies' poses;
    CartPole (ours or gymnasium's) as 2D boxes and lines; Catch and Driving as their own image;
  - replayer: `Replayer` plays one episode and keeps, per step, the observation the policy was
    given, the scene, the action, the reward and what the algorithm thinks of the state (V(s),
    Q-values, action probabilities: whatever it has);
  - drawing: `draw_episode` / `replay_views`, an episode into a RecordingStream and the views to watch it;
  - runs: a run folder's checkpoint and config.yaml (`locate`, `load_run_config`);
  - cli: `unified-replay` (`replay`, `main`). It builds an Experiment, and unified.experiment imports
    this package, so the package never imports cli: `from unified.replay.cli import replay`.
"""

from unified.replay.drawing import ROOT, draw_episode, log_static, observation_image, replay_blueprint, replay_views
from unified.replay.replayer import DEFAULT_MAX_STEPS, Episode, Layout, Replayer, Step, ValueProbe, steps_per_second
from unified.replay.runs import load_run_config, locate
from unified.replay.scenes import CartPoleScene, ImageScene, MujocoScene, Scene, scene_for

__all__ = ["ROOT", "DEFAULT_MAX_STEPS", "Scene", "ImageScene", "CartPoleScene", "MujocoScene", "scene_for", "Layout", "Step", "Episode",
           "ValueProbe", "Replayer", "steps_per_second", "observation_image", "log_static", "draw_episode", "replay_views",
           "replay_blueprint", "locate", "load_run_config"]
