"""The experiment: setup (seed, env, algorithm, collector, loggers), then the loop (collect,
update, evaluate, checkpoint). Algorithms, metrics and loggers plug in through their hooks; the
loop has no branch per algorithm. `unified.loop.launch` decides what a command runs (new run, resume,
evaluation, recording) and calls in here.

Time accounting (thesis 4.1): the training clock runs only while collecting and learning;
evaluation rollouts and checkpoint writes are outside it.
"""

from __future__ import annotations

import contextlib
import functools
import json
import signal
import sys
import time
from pathlib import Path
from typing import Optional

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.collectors import Collector
from torchrl.data import TensorDictReplayBuffer, TensorStorage
from torchrl.envs.utils import ExplorationType, set_exploration_type

from unified import fast
from unified.algorithms import ALGORITHMS, Algorithm
from unified.algorithms.base import check_supported
from unified.algorithms.her import check_her
from unified.common.errors import Interrupted, UserError
from unified.common.specs import action_spec_label, check_transitions
from unified.config.run_folder import FREE_ON_RESUME, IGNORED_ON_RESUME, flat_config
from unified.config.settings import MAX_SEED
from unified.envs import make_env
from unified.envs.base import (
    GAME_OVER,
    evaluation_protocol,
    goal_reward,
    normalization,
    observation_shape,
    observation_shapes,
    with_policy_transforms,
)
from unified.envs.normalization import RAW_REWARD
from unified.loggers import Loggers, open_loggers, tracker_values, video_schedule
from unified.loop import checkpoint as ckpt
from unified.loop.nonfinite import check_finite
from unified.loop.progress import Progress
from unified.loop.schedule import Every
from unified.loop.signals import StopSignals
from unified.loop.state import rng_states, seed_everything, set_rng_states
from unified.metrics import TrainingMetrics, Window
from unified.metrics.evaluation import EvalEpisodes, episode_targets
from unified.metrics.training import ended_successes
from unified.networks import NETWORKS
from unified.networks.base import is_dict_shape, resolve_network, shape_label

SUCCESS = "is_success"  # a goal env's success flag of each step (unified.envs.robotics), where it reports one
EVAL_SEED_OFFSET = 1_000_003  # the evaluation env's seed, away from the training envs'
WORKER_SEED_OFFSET = (
    2_000_003  # collector.workers > 1: the first worker's seed (TorchRL chains the others' from it), away from both
)


def _worker_env(env_cfg, num_envs: int, device: torch.device, seed: int, policy):
    """One collector worker's envs, built in its own process (this factory pickles; the env need not)."""
    return with_policy_transforms(make_env(env_cfg, num_envs, device, seed), policy)


def _worker_init() -> None:
    """In each collector worker: Ctrl-C reaches the whole process group; the main process handles it
    (checkpoint, then shut the workers down), so a worker must not die of it mid-batch."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _single_process_keys(batch):
    """The workers' batch with the keys one process's collector yields (no ("collector", "traj_ids"))."""
    return batch.exclude("collector")


# hand-written: TorchRL's rollout stops after a step count or at a done, not when each copy met an episode quota
def run_episodes(env, policy, episodes: int, max_steps: int) -> EvalEpisodes:
    """`episodes` whole episodes of `policy` on `env` (its batch: the copies), each copy running its fixed
    quota (`episode_targets`), the env resetting each copy when it ends (TorchRL's step_and_maybe_reset, as in
    `rollout(break_when_any_done=False)`); episodes past a copy's quota are not counted. An episode ends when the
    env says done (terminated or truncated by its time limit); after `max_steps` step calls without every quota
    met it is a UserError (an env that never ends). A copy's is_success at its episode's last step, where the env
    reports one, is the episode's success (env=robotics: gymnasium-robotics' info["is_success"])."""
    copies = env.batch_size.numel()
    targets = np.asarray(episode_targets(episodes, copies))
    finished = [[] for _ in range(copies)]  # per copy: (return, length, success)
    open_return, open_length = np.zeros(copies), np.zeros(copies, dtype=np.int64)
    td = env.reset()
    steps = 0
    while any(len(done) < target for done, target in zip(finished, targets)):
        if steps >= max_steps:
            ended = sum(min(len(done), target) for done, target in zip(finished, targets))
            raise UserError(
                f"eval.episodes={episodes}: {ended} episodes ended within eval.max_steps={max_steps} step calls; "
                "the env's episodes do not end: set env.max_steps (a time limit) or raise eval.max_steps"
            )
        td = policy(td)
        td, next_td = env.step_and_maybe_reset(td)
        out = td["next"]
        open_return += out["reward"].reshape(copies).double().cpu().numpy()
        open_length += 1
        done = out["done"].reshape(copies).cpu().numpy()
        success = out.get(SUCCESS, None)
        success = None if success is None else success.reshape(copies).cpu().numpy()
        for i in np.flatnonzero(done):
            if len(finished[i]) < targets[i]:
                finished[i].append(
                    (float(open_return[i]), int(open_length[i]), None if success is None else bool(success[i]))
                )
            open_return[i], open_length[i] = 0.0, 0
        td = next_td
        steps += 1
    flat = [(i, *episode) for i, done in enumerate(finished) for episode in done]
    successes = [s for *_, s in flat]
    return EvalEpisodes(
        returns=[r for _, r, _, _ in flat],
        lengths=[n for _, _, n, _ in flat],
        envs=[i for i, *_ in flat],
        successes=None if any(s is None for s in successes) else successes,
        steps=steps,
    )


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise UserError("device=cuda but no CUDA device is visible; use device=cpu or device=auto")
    return torch.device(str(name))


class Experiment:
    def __init__(self, cfg: DictConfig, run_dir: Path):
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.fast = fast.enable(cfg.fast)  # the one read of `fast`: unified.fast's stand-ins, else pure TorchRL
        torch.set_num_threads(cfg.threads)
        self.device = resolve_device(cfg.device)
        seed_everything(cfg.seed)

        # --- env and algorithm: networks are sized from the env's specs ---
        NETWORKS[cfg.network.name]  # unknown network name -> UserError before any work
        algo_cls = ALGORITHMS[cfg.algo.name].target
        gamma = float(cfg.algo.get("gamma", 0.99))  # env.normalize_reward's returns are discounted as the algorithm's
        env = make_env(cfg.env, cfg.env.num_envs, self.device, cfg.seed, gamma)
        self.normalization = normalization(env)  # env.normalize_*: the training env's statistics (None: off)
        self.obs_shape = observation_shape(env)
        action_spec = env.action_spec_unbatched
        requested = cfg.network.name
        cfg.network = resolve_network(
            cfg.network, self.obs_shape
        )  # network=auto: the network it picks (config.yaml names it)
        check_supported(algo_cls, cfg.algo.name, cfg.network.name, cfg.env.name, action_spec, self.obs_shape, requested)
        her_reward = goal_reward(env) if cfg.algo.get("her", False) else None  # algo.her=true relabels with it
        if cfg.algo.get("her", False):
            check_her(cfg.algo.name, cfg.env.name, env.observation_spec.keys(), her_reward)
        self.algo: Algorithm = algo_cls(cfg.algo, cfg.network, self.obs_shape, action_spec.to(self.device), self.device)
        self.fast_paths = fast.accelerate(self.algo) if self.fast else []  # before the env transforms read its policy
        if self.algo.demonstrations is not None:  # IL: the dataset must fit this env (observation dtype included)
            spec = env.observation_spec
            dtypes = {key: spec[key].dtype for key in self.obs_shape} if is_dict_shape(self.obs_shape) else None
            self.algo.demonstrations.check(self.obs_shape, action_spec, dtypes or spec["observation"].dtype)
        self.env = with_policy_transforms(env, self.algo.collect_policy)
        eval_env = make_env(
            cfg.env,
            cfg.env.eval_num_envs,
            self.device,
            cfg.seed + EVAL_SEED_OFFSET,
            statistics=self.normalization,
            training=False,
        )
        self.eval_env = with_policy_transforms(eval_env, self.algo.collect_policy)
        self.num_envs = cfg.env.num_envs

        # --- replay buffer (when the algorithm asks for one: replay_buffer_size() > 0), on the run's device ---
        self.replay_buffer: Optional[TensorDictReplayBuffer] = (
            self.algo.make_replay_buffer(self.device, cfg.env.frame_stack, goal_reward=her_reward)
            if self.algo.replay_buffer_size() > 0
            else None
        )

        # --- counters, metrics and schedules (all restored on resume) ---
        self.frames, self.seconds = 0, 0.0
        self.metrics = TrainingMetrics(
            self.num_envs, cfg.metrics.window, cfg.metrics.target_return, cfg.metrics.target_episodes
        )
        self.evals, self.checkpoints = Every(cfg.eval.every), Every(cfg.checkpoint.every)
        self.replays = Every(0)  # logger.replay_every: set when training starts (_log_replay)
        self.videos = Every(0)  # logger.video_every: set when training starts (_log_video)
        self.loggers = Loggers([])
        self._replayer = None  # built at the first replay
        self._video_replayer = None  # built at the first video
        self._collector: Optional[Collector] = None  # while training: its open rollout goes into checkpoints
        self.workers = cfg.collector.workers
        self._check_workers()
        self.stop_signals = StopSignals()  # SIGINT / SIGTERM: checkpoint and stop at the batch's end
        self.clock = time.monotonic  # wall clock of checkpoint.every_seconds (tests replace it)
        self.env_exact, self.env_inexact_reason = True, ""  # after a resume: was the envs' simulator state restored
        # train.* and checkpoint.every_seconds as plain values: read after every batch, where a DictConfig read is slow
        self._budget, self._checkpoint_seconds = OmegaConf.to_object(cfg.train), cfg.checkpoint.every_seconds

    # ------------------------------------------------------------------ identity / checkpoints
    def meta(self) -> dict:
        return {
            "env": self.cfg.env.name,
            "algo": self.cfg.algo.name,
            "network": self.cfg.network.name,
            "observation_shape": shape_label(self.obs_shape),
            "action_spec": action_spec_label(self.algo.action_spec),
        }

    def load_weights(self, source: str, full: bool) -> Path:
        """Loads a checkpoint: the policy (and, when `full`, optimisers, buffer, counters)."""
        path = ckpt.find_checkpoint(source)
        meta, state = ckpt.read_checkpoint(path)
        ckpt.check_compatible(meta, self.meta(), source)
        try:
            self.algo.load_state_dict(state["algorithm"])
        except (KeyError, RuntimeError, ValueError, TypeError, IndexError, AttributeError) as err:
            raise UserError(
                f"checkpoint {source} does not fit this algorithm/network ({type(err).__name__}); "
                "load a checkpoint made with the same config"
            ) from None
        if self.normalization is not None:
            if not isinstance(state.get("normalization"), dict):
                raise UserError(
                    f"checkpoint {source} holds no env.normalize_* statistics; "
                    "load a checkpoint made with the same config"
                )
            try:
                self.normalization.load_statistics_state(state["normalization"])
            except (KeyError, RuntimeError, TypeError, AttributeError) as err:
                raise UserError(
                    f"checkpoint {source}: its normalisation statistics do not fit this env ({type(err).__name__}); "
                    "load a checkpoint made with the same config"
                ) from None
            if not full:  # mode=eval / record / export / replay: the saved statistics, frozen
                self.normalization.freeze()
        if not full and self.cfg.mode == "record":  # it steps the training env: the family's evaluation protocol
            evaluation_protocol(self.env)
        if full:
            try:
                self._restore(state)
            except (
                KeyError,
                RuntimeError,
                ValueError,
                TypeError,
                IndexError,
                AttributeError,
            ) as err:  # a state.pt damaged inside
                raise UserError(
                    f"checkpoint {source}: state.pt lacks or garbles the run's counters ({type(err).__name__}); "
                    "resume from an intact checkpoint"
                ) from None
            expect = {}  # the buffers' rows must be this env's: each observation key, now and next
            for key, shape in observation_shapes(self.env).items():
                expect[key] = expect[f"next/{key}"] = (shape, self.env.observation_spec[key].dtype)
            buffers = ckpt.run_buffers(self.replay_buffer, self.algo.replay_buffers())
            ckpt.load_replay_buffer(path, buffers, expect=expect)
            for name, buffer in buffers.items():  # sizes passed: now the values (bytes altered in place)
                if len(buffer):
                    check_transitions(
                        # the stored fields as views: TensorStorage's own get, without a subclass's rebuilt frames
                        TensorStorage.get(buffer.storage, slice(0, len(buffer))),
                        self.algo.action_spec,
                        f"checkpoint {path}: {ckpt.BUFFERS}/{name}",
                        "resume from an intact checkpoint or start a new run",
                        index_limit=buffer.storage.max_size,
                    )
        return path

    def _state(self) -> dict:
        return {
            "algorithm": self.algo.state_dict(),
            "counters": {
                "frames": self.frames,
                "seconds": self.seconds,
                "next_eval": self.evals.next,
                "next_checkpoint": self.checkpoints.next,
            },
            "metrics": self.metrics.state_dict(),
            "loggers": self.loggers.positions(),
            # with collector.workers > 1 the open rollout lives in the workers: not saved (such a run cannot resume)
            "rollout": None
            if self._collector is None or self.workers > 1
            else ckpt.rollout_state(self._collector, self.env),
            "rng": rng_states(),
            "normalization": None if self.normalization is None else self.normalization.statistics_state(),
        }

    def _restore(self, state: dict) -> None:
        c = state["counters"]
        self.frames, self.seconds = c["frames"], c["seconds"]
        self.evals.next, self.checkpoints.next = c["next_eval"], c["next_checkpoint"]
        self.metrics.load_state_dict(state["metrics"])
        self._logger_positions = state["loggers"]
        self._resumed_state = state  # its rollout and RNG states are restored once the collector exists

    def _resume_rollout(self, collector: Collector) -> None:
        """Puts back the checkpoint's open rollout and env state, then the RNG states, last: building
        the collector reset the envs and may have drawn random numbers."""
        state = self._resumed_state
        rollout = state.get("rollout")
        if rollout is not None:
            self.env_exact, self.env_inexact_reason = ckpt.load_rollout_state(
                collector, self.env, rollout, self.run_dir
            )
            if not self.env_exact:  # the collector's fresh episodes stand in for the open ones
                print(
                    f"resume=true: the envs' simulator state could not be saved ({self.env_inexact_reason}); "
                    "the run continues from its checkpoint with fresh episodes, "
                    "so it will not match an uninterrupted run exactly",
                    file=sys.stderr,
                )
        set_rng_states(state["rng"])

    def save(self) -> Path:
        self._last_save = self.clock()
        return ckpt.save_checkpoint(
            self.run_dir,
            self.frames,
            self.meta(),
            self._state(),
            ckpt.run_buffers(self.replay_buffer, self.algo.replay_buffers()),
            keep=self.cfg.checkpoint.keep,
        )

    # ------------------------------------------------------------------ evaluation
    def evaluate(self) -> Window:
        """One evaluation of the current policy on the eval env (same seed every time): eval.episodes whole
        episodes, else the thesis's eval.steps window (greedy unless eval.deterministic=false)."""
        if self.cfg.eval.episodes is not None:
            return self.metrics.add_eval_episodes(self.evaluate_episodes(), self.frames, self.seconds)
        policy = self.algo.collect_policy
        was_training = policy.training
        policy.eval()  # dropout off
        self.eval_env.set_seed(self.cfg.seed + EVAL_SEED_OFFSET)
        if self.cfg.eval.deterministic:  # the thesis's window exactly as it always ran
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                rollout = self.eval_env.rollout(self.cfg.eval.steps, policy, break_when_any_done=False)
        else:
            with self._eval_randomness(), torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
                rollout = self.eval_env.rollout(self.cfg.eval.steps, policy, break_when_any_done=False)
        policy.train(was_training)
        envs = self.eval_env.batch_size.numel()
        rewards = rollout["next", "reward"].reshape(envs, -1).double().cpu()
        dones = rollout["next", "done"].reshape(envs, -1).cpu()
        successes = rollout.get(("next", SUCCESS), None)
        successes = None if successes is None else successes.reshape(envs, -1).cpu()
        return self.metrics.add_eval(rewards, dones, self.frames, self.seconds, successes)

    def evaluate_episodes(self) -> EvalEpisodes:
        """eval.episodes whole episodes of the current policy, split over the env.eval_num_envs copies as
        `episode_targets` fixes (`run_episodes`), with the eval seed's randomness (`_eval_randomness`)."""
        policy, eval_cfg = self.algo.collect_policy, self.cfg.eval
        was_training = policy.training
        policy.eval()  # dropout off
        exploration = ExplorationType.DETERMINISTIC if eval_cfg.deterministic else ExplorationType.RANDOM
        try:
            with self._eval_randomness(), torch.no_grad(), set_exploration_type(exploration):
                self.eval_env.set_seed(self.cfg.seed + EVAL_SEED_OFFSET)
                episodes = run_episodes(self.eval_env, policy, eval_cfg.episodes, eval_cfg.max_steps)
        finally:
            policy.train(was_training)
        episodes.deterministic = bool(eval_cfg.deterministic)
        return episodes

    @contextlib.contextmanager
    def _eval_randomness(self):
        """The global torch (CPU and this run's CUDA device), numpy and Python generators seeded from the eval seed
        inside, put back after: every evaluation of a policy draws the same numbers (a sampling policy's too), and
        training draws what it would without evaluations."""
        rng = rng_states()
        try:
            with torch.random.fork_rng(devices=[self.device] if self.device.type == "cuda" else []):
                seed_everything(self.cfg.seed + EVAL_SEED_OFFSET)
                yield
        finally:
            set_rng_states(rng)

    # ------------------------------------------------------------------ the loop
    def budget_left(self) -> bool:
        t = self._budget
        return (
            not self.metrics.target_reached(t.stop_at_target, getattr(t, "stop_at_window", None))
            and self.frames < t.frames
            and (t.seconds is None or self.seconds < t.seconds)
            and (t.episodes is None or self.metrics.episodes < t.episodes)
        )

    def _check_workers(self) -> None:
        """collector.workers > 1 is refused (one line) where worker processes could not collect what one process
        would."""
        k, cfg = self.workers, self.cfg
        if k == 1:
            return
        if self.normalization is not None:
            why = "env.normalize_obs / normalize_reward keep their statistics in this process's env"
        elif self.num_envs % k:
            why = (
                f"it must divide env.num_envs={self.num_envs} (each worker steps env.num_envs / collector.workers envs)"
            )
        elif self.device.type != "cpu":
            why = f"the workers act on the CPU and this run has device={self.device.type}; use device=cpu"
        elif not self.algo.collects_in_workers:
            why = (
                f"algo={cfg.algo.name} changes its collection policy in ways the workers do not receive "
                "(only weights and buffers are sent)"
            )
        else:
            return
        raise UserError(f"collector.workers={k} cannot be used here: {why}; or use collector.workers=1")

    def make_collector(self) -> Collector:
        frames_per_batch = self.algo.frames_per_batch(self.num_envs)  # with workers: the total, split evenly among them
        random_frames = max(0, self.algo.init_random_frames - self.frames)
        common = dict(
            frames_per_batch=frames_per_batch,
            total_frames=-1,
            # whole batches of random actions (the collector rounds up anyway, with a warning); with workers:
            # counted over all
            init_random_frames=-(-random_frames // frames_per_batch) * frames_per_batch,
            device=self.device,
            auto_register_policy_transforms=False,  # with_policy_transforms added them already
            trust_policy=True,  # our policies write the action spec's shapes: skip the per-step check
        )
        if self.workers == 1:  # nothing here reads trajectory ids (track_traj_ids=False saves work on every step)
            return fast.make_collector(
                self.env,
                self.algo.collect_policy,
                lean=self.fast,
                random_phase_limit=self._random_phase_limit,
                track_traj_ids=False,
                **common,
            )
        k, policy, seed = self.workers, self.algo.collect_policy, (self.cfg.seed + WORKER_SEED_OFFSET) % MAX_SEED
        collector = Collector(
            [
                functools.partial(
                    _worker_env, self.cfg.env, self.num_envs // k, self.device, (seed + i) % MAX_SEED, policy
                )
                for i in range(k)
            ],
            policy,
            backend="process",
            num_collectors=k,
            sync=True,  # every batch from the latest weights, as with one process
            cat_results=0,  # [num_envs, T]: worker i's envs are rows i*n .. i*n+n-1, the same rows every batch
            # the policy's weights and buffers (exploration state) go to the workers before each batch
            update_at_each_batch=True,
            postproc=_single_process_keys,
            use_buffers=True,
            num_threads=self.cfg.threads,  # this process's torch threads stay as `threads` set them
            init_fn=_worker_init,
            **common,
        )
        collector.set_seed(seed)  # worker i seeds torch, numpy and its envs from the i-th seed of TorchRL's seed chain
        return collector

    def _random_phase_limit(self) -> int:
        """The frames LeanCollector's next random-phase batch may hold: up to the first batch end at which this loop
        must look (the frame budget, a due evaluation, replay, video or checkpoint), so that it runs, logs and saves
        at the frame counts it would with one batch at a time; one batch where a stop depends on each batch's
        episodes."""
        t = self._budget
        if t.episodes is not None or t.stop_at_target != "none" or getattr(t, "stop_at_window", None) is not None:
            return 0
        # a point at or before self.frames is due already (a resumed run's checkpoint): the next batch end serves it
        schedules = (self.evals, self.checkpoints, self.replays, self.videos)
        due = [every.next for every in schedules if (every.next or 0) > self.frames]
        return min([t.frames, *due]) - self.frames

    def train(self, resume: bool = False, restart: bool = False, on_resumed=None) -> dict:
        """Trains to the budget. resume: continue from the run folder's newest checkpoint; restart: the
        folder holds a run stopped before its first checkpoint, whose logs are cut to start it over.
        on_resumed: called once the checkpoint and the logs were read and accepted (launch writes config.yaml
        there, so that a refused resume leaves the run folder as it was)."""
        cfg = self.cfg
        if resume and self.workers > 1:
            raise UserError(
                f"collector.workers={self.workers} cannot resume exactly; the workers' open episodes and "
                "random states are not checkpointed: start a new run from this one's policy "
                f"with checkpoint.load={self.run_dir} in another hydra.run.dir"
            )
        if resume:
            self.load_weights(str(self.run_dir), full=True)
        self.loggers = open_loggers(
            cfg.logger, self.run_dir, self._logger_positions if resume else ([] if restart else None)
        )
        self.loggers.log_hparams(self.tracked_params())
        if on_resumed is not None:
            on_resumed()
        self.replays = Every(cfg.logger.replay_every if cfg.logger.rerun else 0, self.frames)
        self.videos = video_schedule(
            cfg.logger, self.env, cfg.env.name, self.frames
        )  # refuses an env that draws no picture

        # learning before any interaction (IL's supervised stage), on the training clock: the first
        # batch is then collected by the trained policy; its scalars are logged with that batch
        start = time.perf_counter()
        first_scalars = self.algo.start()
        self.seconds += time.perf_counter() - start

        self._collector = collector = self.make_collector()
        if resume:
            self._resume_rollout(collector)
        t = cfg.train
        progress = Progress(
            cfg.progress,
            t.frames,
            f"{cfg.algo.name} {cfg.env.name}",
            budget={"frames": t.frames, "seconds": t.seconds, "episodes": t.episodes},
        )
        batches = iter(collector)
        self._last_save = self.clock()
        try:
            with self.stop_signals:
                while self.budget_left():
                    start = time.perf_counter()
                    batch = next(batches)  # [num_envs, T]
                    collected = time.perf_counter()
                    scalars = {**first_scalars, **self.algo.update(batch, self.replay_buffer)}
                    if scalars:  # nan / inf: stop before logging or saving it (no scalars: nothing was learned)
                        check_finite(scalars, self.algo.modules(), self.frames + batch.numel())
                    first_scalars = {}
                    self._account(batch, scalars, start, collected, time.perf_counter())
                    self._between_batches()
                    progress.update(
                        self.frames,
                        self.seconds,
                        self.metrics.best_train.last_reward,
                        self.metrics.recent_return,
                        self.metrics.episodes,
                        self.metrics.recent_success_rate,
                    )
                last = self.metrics.last_eval
                if cfg.eval.every > 0 and (last is None or last.frames != self.frames):
                    self._log_eval()  # the final policy is always evaluated (once: the last batch may have been)
                self.save()  # before the collector shuts down: its open rollout is part of the checkpoint
        finally:
            progress.close()
            batches.close()  # the collector's generator holds global contexts (exploration type): leave them now
            collector.shutdown()
            self._collector = None
        return self.finish()

    def _account(self, batch, scalars: dict, start: float, collected: float, learned: float) -> None:
        """The batch's rewards into the metrics (each step's time interpolated within its collection) and the
        loggers."""
        steps = batch.shape[-1]
        step_seconds = self.seconds + (collected - start) * np.arange(1, steps + 1) / steps
        # env.normalize_reward, Atari's clipping: the losses read the reward they change, the metrics the env's own;
        # Atari's episodic life: the metrics' episodes are whole games
        after = batch["next"]
        rewards = after[RAW_REWARD if RAW_REWARD in after.keys() else "reward"]
        rewards = rewards.reshape(self.num_envs, steps).double().cpu()
        dones = after[GAME_OVER if GAME_OVER in after.keys() else "done"].reshape(self.num_envs, steps).cpu()
        successes = batch.get(("next", SUCCESS), None)  # a goal env's is_success (None: the env reports none)
        successes = None if successes is None else successes.reshape(self.num_envs, steps).cpu()
        self.frames += batch.numel()
        self.seconds += learned - start
        returns, windows = self.metrics.add_batch(rewards, dones, step_seconds, self.frames, self.seconds, successes)
        for window in windows:
            self.loggers.log_window("train", window)
        scalars = {"fps": batch.numel() / (learned - start), **scalars}
        if returns:
            scalars["episode_return"] = float(np.mean(returns))
            if self.algo.reference_return:  # IL: as a share of the demonstrations' mean episode return
                scalars["return_vs_demonstrations"] = scalars["episode_return"] / self.algo.reference_return
            if successes is not None:  # the share of this batch's ended episodes that reached their goal
                scalars["success_rate"] = float(np.mean(ended_successes(successes, dones)))
        self.loggers.log_scalars(self.frames, self.seconds, scalars)

    def _between_batches(self) -> None:
        """Outside the training clock: evaluation, replay, checkpoint, a stop signal."""
        if self.evals.due(self.frames):
            self._log_eval()
            self.evals.advance(self.frames)
        if self.replays.due(self.frames):
            self._log_replay()
            self.replays.advance(self.frames)
        if self.videos.due(self.frames):
            self._log_video()
            self.videos.advance(self.frames)
        if self.stop_signals.received is not None:
            self.save()
            how = (
                f"start a new run from its policy with checkpoint.load={self.run_dir} "
                f"(collector.workers={self.workers} cannot resume)"
                if self.workers > 1
                else None
            )
            raise Interrupted(self.stop_signals.received, self.run_dir, self.frames, how)
        if self._checkpoint_due() and self.budget_left():
            self.save()
        self.checkpoints.advance(self.frames)

    def _checkpoint_due(self) -> bool:
        """Every checkpoint.every frames, and every checkpoint.every_seconds of wall clock (so a kill loses
        at most that); checkpoints are written between batches, where a resumed run can continue exactly."""
        every_seconds = self._checkpoint_seconds
        return self.checkpoints.due(self.frames) or (
            every_seconds is not None and self.clock() - self._last_save >= every_seconds
        )

    def _log_eval(self) -> None:
        self.loggers.log_window("eval", self.evaluate())

    def _greedy_episode(self, replayer):
        """One greedy episode of `replayer` (unified.replay), from the same start state each time.
        Outside the training clock, and the RNG states are put back, so a run with replays or videos
        learns exactly as one without."""
        rng = rng_states()
        replayer.reseed()
        episode = replayer.episode(max_steps=self.cfg.eval.steps)  # at most an evaluation's length
        set_rng_states(rng)
        return episode

    def _log_replay(self) -> None:
        """logger.replay_every: one greedy episode handed to the loggers that draw replays."""
        from unified.episodes.replayer import Replayer

        if self._replayer is None:
            self._replayer = Replayer.build(
                self.cfg, self.algo, self.device, self.cfg.seed + EVAL_SEED_OFFSET, self.normalization
            )
        self.loggers.log_replay(self.frames, self.seconds, self._greedy_episode(self._replayer))

    def _log_video(self) -> None:
        """logger.video_every: one greedy episode as a video (RUN/videos/<frames>.mp4, unified/loggers/video.py)
        handed to the loggers that show videos."""
        from unified.episodes.camera import video_replayer
        from unified.loggers.video import episode_video

        if self._video_replayer is None:
            self._video_replayer = video_replayer(
                self.cfg, self.algo, self.device, self.cfg.seed + EVAL_SEED_OFFSET, self.normalization
            )
        episode = self._greedy_episode(self._video_replayer)
        self.loggers.log_video(self.frames, self.seconds, episode_video(episode, self.run_dir, self.frames))

    # ------------------------------------------------------------------ results
    def summary(self) -> dict:
        return {
            "env": self.cfg.env.name,
            "algo": self.cfg.algo.name,
            "network": self.cfg.network.name,
            "seed": self.cfg.seed,
            **self.metrics.summary(self.frames, self.seconds, self.algo.demonstrations),
        }

    def tracked_params(self) -> dict:
        """The config trackers file the run under (flat dotted keys), without what a resume may change."""
        return tracker_values(flat_config(self.cfg, (*IGNORED_ON_RESUME, *FREE_ON_RESUME)))

    def finish(self) -> dict:
        """Writes summary.json, hands it to the loggers and closes them; returns the summary."""
        summary = self.summary()
        tmp = self.run_dir / ".summary.json.tmp"
        tmp.write_text(json.dumps(summary, indent=2))
        tmp.replace(self.run_dir / "summary.json")
        self.loggers.log_summary(self.frames, summary)
        self.loggers.close()
        return summary

    def run_eval_only(self) -> dict:
        """mode=eval: one evaluation of the loaded policy (the thesis's --run). With eval.episodes the summary
        returned carries its one line as "table", what the CLI prints in place of the results table."""
        self.loggers = open_loggers(self.cfg.logger, self.run_dir)
        self._log_eval()
        summary = self.finish()
        episodes = self.metrics.last_eval_episodes
        return summary if episodes is None else {**summary, "table": episodes.line()}
