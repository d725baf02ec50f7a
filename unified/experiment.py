"""The experiment: setup (seed, env, algorithm, collector, loggers), then the loop
(collect, update, evaluate, checkpoint). Algorithms, metrics and loggers plug in through their
hooks; the loop has no branch per algorithm.

Time accounting (thesis 4.1): the training clock runs only while collecting and learning;
evaluation rollouts and checkpoint writes are outside it.
"""

from __future__ import annotations

import json
import random
import signal
import sys
import threading
import time
from dataclasses import asdict
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, EnvBase, InitTracker, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import get_primers_from_module

from unified import checkpoint as ckpt
from unified.algorithms import ALGORITHMS, Algorithm
from unified.algorithms.base import describe_action_spec, is_discrete
from unified.envs import make_env
from unified.envs.base import env_state, env_state_exact, load_env_state
from unified.errors import Interrupted, UserError
from unified.loggers import CSVLogger, Logger
from unified.metrics import BestWindow, ReturnTarget, RewardWindows, Window, episode_returns, mean_step_ms
from unified.metrics.windows import TIE_TOLERANCE
from unified.networks import NETWORKS
from unified.progress import Progress
from unified.state import rng_states, set_rng_states, tensordict_from_items, tensordict_items
from unified.validation import check_finite, check_run_dir, stop_on_full_disk, validate  # noqa: F401  (validate: also unified.experiment's)

EVAL_SEED_OFFSET = 1_000_003  # the evaluation env's seed, away from the training envs'


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def resolve_device(name: str) -> torch.device:
    name = getattr(name, "value", name)
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise UserError("device=cuda but no CUDA device is visible; use device=cpu or device=auto")
    return torch.device(name)


def observation_shape(env: EnvBase) -> tuple[int, ...]:
    return tuple(env.observation_spec["observation"].shape[len(env.batch_size):])


def check_supported(algo_cls: type[Algorithm], algo_name: str, network_name: str, env_name: str, action_spec) -> None:
    """An algorithm asked to act where it cannot is a user mistake."""
    if is_discrete(action_spec) and not algo_cls.supports_discrete():
        raise UserError(f"algo={algo_name} needs continuous actions, env={env_name} has discrete ones; pick another algo or env")
    if not is_discrete(action_spec) and not algo_cls.supports_continuous():
        raise UserError(f"algo={algo_name} needs discrete actions, env={env_name} has continuous ones; pick an algo such as ppo, or another env")
    if network_name not in algo_cls.networks:
        raise UserError(f"algo={algo_name} does not work with network={network_name}; use network={'|'.join(algo_cls.networks)}")


def with_policy_transforms(env: EnvBase, policy) -> EnvBase:
    """A recurrent policy needs its hidden-state primer and an InitTracker on the env."""
    primers = get_primers_from_module(policy, warn=False, strict=False)
    if primers is None:
        return env
    return TransformedEnv(env, Compose(InitTracker(), primers))


class Experiment:
    def __init__(self, cfg: DictConfig, run_dir: Path):
        self.cfg, self.run_dir = cfg, Path(run_dir)
        torch.set_num_threads(cfg.threads)
        self.device = resolve_device(cfg.device)
        seed_everything(cfg.seed)

        # --- env and algorithm: networks are sized from the env's specs ---
        NETWORKS[cfg.network.name]  # unknown network name -> UserError before any work
        algo_cls = ALGORITHMS[cfg.algo.name].target
        env = make_env(cfg.env, cfg.env.num_envs, self.device, cfg.seed)
        self.obs_shape = observation_shape(env)
        action_spec = env.action_spec_unbatched
        check_supported(algo_cls, cfg.algo.name, cfg.network.name, cfg.env.name, action_spec)
        self.algo: Algorithm = algo_cls(cfg.algo, cfg.network, self.obs_shape, action_spec.to(self.device), self.device)
        if self.algo.demonstrations is not None:  # IL: the dataset must fit this env (observation dtype included)
            self.algo.demonstrations.check(self.obs_shape, action_spec, env.observation_spec["observation"].dtype)
        self.env = with_policy_transforms(env, self.algo.collect_policy)
        eval_env = make_env(cfg.env, cfg.env.eval_num_envs, self.device, cfg.seed + EVAL_SEED_OFFSET)
        self.eval_env = with_policy_transforms(eval_env, self.algo.collect_policy)
        self.num_envs = cfg.env.num_envs

        # --- replay buffer (off-policy algorithms only): TorchRL's, on the run's device ---
        self.replay_buffer: Optional[TensorDictReplayBuffer] = None
        if not algo_cls.on_policy():
            size = self.algo.replay_buffer_size()
            self.replay_buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(size, device=self.device), batch_size=getattr(cfg.algo, "batch_size", 1))

        # --- counters and metrics (all restored on resume) ---
        self.frames, self.seconds, self.episodes, self.evaluations = 0, 0.0, 0, 0
        self.train_windows = RewardWindows(self.num_envs, cfg.metrics.window)
        self.best_train, self.best_eval = BestWindow(), BestWindow()
        self.last_eval: Optional[Window] = None
        self.max_eval_return: Optional[float] = None
        self.target = ReturnTarget(cfg.metrics.target_return, cfg.metrics.target_episodes)
        self.next_eval = cfg.eval.every if cfg.eval.every > 0 else None
        self.next_checkpoint = cfg.checkpoint.every
        self.episode_returns = torch.zeros(self.num_envs, dtype=torch.float64)
        self.loggers: list[Logger] = []
        self._replayer = None  # logger.replay_every: built at the first replay (unified/replay.py)
        self._collector: Optional[Collector] = None  # while training: its open rollout goes into checkpoints
        self._stop_signal: Optional[int] = None  # SIGINT / SIGTERM received: checkpoint and stop at the batch's end
        self.clock = time.monotonic  # wall clock of checkpoint.every_seconds (tests replace it)
        self.env_exact, self.env_inexact_reason = True, ""  # after a resume: was the envs' simulator state restored

    # ------------------------------------------------------------------ identity / checkpoints
    def meta(self) -> dict:
        return {
            "env": self.cfg.env.name,
            "algo": self.cfg.algo.name,
            "network": self.cfg.network.name,
            "observation_shape": list(self.obs_shape),
            "action_spec": describe_action_spec(self.algo.action_spec),
        }

    def load_weights(self, source: str, full: bool) -> Path:
        """Loads a checkpoint: the policy (and, when `full`, optimisers, buffer, counters)."""
        path = ckpt.find_checkpoint(source)
        meta, state = ckpt.read_checkpoint(path)
        expected = self.meta()
        ckpt.check_compatible(meta, expected, source)
        try:
            self.algo.load_state_dict(state["algorithm"])
        except (KeyError, RuntimeError, ValueError, TypeError, IndexError, AttributeError) as err:
            raise UserError(f"checkpoint {source} does not fit this algorithm/network ({type(err).__name__}); load a checkpoint made with the same config") from None
        if full:
            try:
                self._restore(state)
            except (KeyError, RuntimeError, ValueError, TypeError, IndexError, AttributeError) as err:  # a state.pt damaged inside
                raise UserError(f"checkpoint {source}: state.pt lacks or garbles the run's counters ({type(err).__name__}); resume from an intact checkpoint") from None
            obs = (self.obs_shape, self.env.observation_spec["observation"].dtype)  # the buffers' rows must be this env's
            ckpt.load_replay_buffer(path, ckpt.run_buffers(self.replay_buffer, self.algo.replay_buffers()),
                                    expect={"observation": obs, "next/observation": obs})
        return path

    def _state(self) -> dict:
        return {
            "algorithm": self.algo.state_dict(),
            "counters": {"frames": self.frames, "seconds": self.seconds, "episodes": self.episodes, "evaluations": self.evaluations,
                         "next_eval": self.next_eval, "next_checkpoint": self.next_checkpoint},
            "metrics": {"train_windows": self.train_windows.state_dict(), "best_train": self.best_train.state_dict(),
                        "best_eval": self.best_eval.state_dict(), "episode_returns": self.episode_returns.clone(),
                        "max_eval_return": self.max_eval_return, "target": self.target.state_dict()},
            "loggers": [lg.position() for lg in self.loggers],
            "last_eval": None if self.last_eval is None else asdict(self.last_eval),
            # the collector's open rollout (its carrier: observations, recurrent and noise states) and
            # the envs' simulator state, so that a resumed run collects exactly what this one would
            "rollout": None if self._collector is None else {"carrier": tensordict_items(self._collector._carrier),
                                                              "env": env_state(self.env)},
            "rng": rng_states(),
        }

    def _restore(self, state: dict) -> None:
        c = state["counters"]
        self.frames, self.seconds, self.episodes, self.evaluations = c["frames"], c["seconds"], c["episodes"], c["evaluations"]
        self.next_eval, self.next_checkpoint = c["next_eval"], c["next_checkpoint"]
        m = state["metrics"]
        self.train_windows.load_state_dict(m["train_windows"])
        self.best_train.load_state_dict(m["best_train"])
        self.best_eval.load_state_dict(m["best_eval"])
        self.episode_returns = m["episode_returns"].clone()
        self.max_eval_return = m["max_eval_return"]
        self.target.load_state_dict(m["target"])
        self._logger_positions = state["loggers"]
        self.last_eval = None if state.get("last_eval") is None else Window(**state["last_eval"])
        self._resumed_state = state  # its rollout and RNG states are restored once the collector exists

    def _resume_rollout(self, collector: Collector) -> None:
        """Puts back the checkpoint's open rollout and env state, then the RNG states, last: building
        the collector reset the envs and may have drawn random numbers."""
        state = self._resumed_state
        rollout = state.get("rollout")
        if rollout is not None:
            self.env_exact, self.env_inexact_reason = env_state_exact(rollout["env"])
        if rollout is not None and self.env_exact:
            try:
                carrier = collector._carrier
                carrier.update(tensordict_from_items(rollout["carrier"], carrier.batch_size, carrier.device))
                load_env_state(self.env, rollout["env"])
            except (KeyError, TypeError, ValueError, RuntimeError) as err:
                raise UserError(f"checkpoint in {self.run_dir}: its open rollout does not fit this env ({type(err).__name__}: "
                                f"{str(err).splitlines()[0] if str(err) else ''}); resume with the run's own code version") from None
        elif rollout is not None:  # the collector's fresh episodes stand in for the open ones
            print(f"resume=true: the envs' simulator state could not be saved ({self.env_inexact_reason}); the run continues "
                  "from its checkpoint with fresh episodes, so it will not match an uninterrupted run exactly", file=sys.stderr)
        set_rng_states(state["rng"])

    def save(self) -> Path:
        self._last_save = self.clock()
        return ckpt.save_checkpoint(self.run_dir, self.frames, self.meta(), self._state(),
                                    ckpt.run_buffers(self.replay_buffer, self.algo.replay_buffers()), keep=self.cfg.checkpoint.keep)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self) -> Window:
        """A fixed rollout (same seed every time) of the current policy, without exploration."""
        steps = self.cfg.eval.steps
        policy = self.algo.collect_policy
        was_training = policy.training
        policy.eval()  # dropout off
        self.eval_env.set_seed(self.cfg.seed + EVAL_SEED_OFFSET)
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            rollout = self.eval_env.rollout(steps, policy, break_when_any_done=False)
        policy.train(was_training)
        envs = self.eval_env.batch_size.numel()
        rewards = rollout["next", "reward"].reshape(envs, -1).double()
        dones = rollout["next", "done"].reshape(envs, -1)
        returns = episode_returns(rewards, dones)
        self.evaluations += 1
        return Window(self.evaluations, self.frames, self.seconds, float(rewards.sum(-1).mean()),
                      episode_return=float(np.mean(returns)) if returns else None)

    # ------------------------------------------------------------------ the loop
    def open_loggers(self) -> None:
        self.loggers = [CSVLogger(self.run_dir)]
        if self.cfg.logger.rerun:
            from unified.loggers.rerun import RerunLogger

            self.loggers.append(RerunLogger(self.run_dir, self.run_dir.name, spawn=self.cfg.logger.spawn))

    def budget_left(self) -> bool:
        t = self.cfg.train
        stop_at = getattr(t.stop_at_target, "value", t.stop_at_target)
        train_reached, eval_reached = self.target.train is not None, self.target.eval is not None
        reached = {"none": False, "train": train_reached, "eval": eval_reached, "both": train_reached and eval_reached}[stop_at]
        window_target = getattr(t, "stop_at_window", None)
        if window_target is not None and self.best_train.best is not None:
            reached = reached or self.best_train.best.reward >= window_target - TIE_TOLERANCE
        return (not reached and self.frames < t.frames and (t.seconds is None or self.seconds < t.seconds)
                and (t.episodes is None or self.episodes < t.episodes))

    def train(self, resume: bool = False, restart: bool = False) -> dict:
        """Trains to the budget. resume: continue from the run folder's newest checkpoint; restart: the
        folder holds a run stopped before its first checkpoint, whose logs are cut to start it over."""
        cfg = self.cfg
        if resume:
            self.load_weights(str(self.run_dir), full=True)
        self.open_loggers()
        if resume or restart:
            positions = self._logger_positions if resume else [{} for _ in self.loggers]
            for logger, position in zip(self.loggers, positions):
                logger.rewind(position)
        replay_every = cfg.logger.replay_every  # replays: see _log_replay
        self.next_replay = (self.frames // replay_every + 1) * replay_every if replay_every > 0 and cfg.logger.rerun else None

        # learning before any interaction (IL's supervised stage), on the training clock: the first
        # batch is then collected by the trained policy; its scalars are logged with that batch
        start = time.perf_counter()
        first_scalars = self.algo.start()
        self.seconds += time.perf_counter() - start

        frames_per_batch = self.algo.frames_per_batch(self.num_envs)
        random_frames = max(0, self.algo.init_random_frames - self.frames)
        collector = Collector(
            self.env,
            self.algo.collect_policy,
            frames_per_batch=frames_per_batch,
            total_frames=-1,
            # whole batches of random actions (the collector rounds up anyway, with a warning)
            init_random_frames=-(-random_frames // frames_per_batch) * frames_per_batch,
            device=self.device,
            auto_register_policy_transforms=False,  # with_policy_transforms added them already
            trust_policy=True,  # our policies write the action spec's shapes: skip the per-step check
            track_traj_ids=False,  # nothing here reads trajectory ids; saves work on every step
        )
        self._collector = collector
        if resume:
            self._resume_rollout(collector)
        progress = Progress(cfg.progress.value if hasattr(cfg.progress, "value") else cfg.progress, cfg.train.frames, f"{cfg.algo.name} {cfg.env.name}")
        batches = iter(collector)
        self._last_save = self.clock()
        previous_handlers = self._catch_stop_signals()
        try:
            while self.budget_left():
                start = time.perf_counter()
                batch = next(batches)  # [num_envs, T]
                collected = time.perf_counter()
                scalars = {**first_scalars, **self.algo.update(batch, self.replay_buffer)}
                check_finite(scalars, self.algo.modules(), self.frames + batch.numel())  # nan / inf: stop before logging or saving it
                first_scalars = {}
                learned = time.perf_counter()

                # --- metrics: each step's time interpolated within the batch's collection ---
                steps = batch.shape[-1]
                step_times = self.seconds + (collected - start) * np.arange(1, steps + 1) / steps
                rewards = batch["next", "reward"].reshape(self.num_envs, steps).double().cpu()
                dones = batch["next", "done"].reshape(self.num_envs, steps).cpu()
                returns = self._finishedepisode_returns(rewards, dones)
                self.frames += batch.numel()
                self.seconds += learned - start
                self.episodes += len(returns)
                self.target.add_train(returns, self.frames, self.seconds)
                for window in self.train_windows.add(rewards.numpy(), step_times):
                    self.best_train.update(window)
                    for logger in self.loggers:
                        logger.log_window("train", window)
                scalars = {"fps": batch.numel() / (learned - start), **scalars}
                if returns:
                    scalars["episode_return"] = float(np.mean(returns))
                    if self.algo.reference_return:  # IL: as a share of the demonstrations' mean episode return
                        scalars["return_vs_demonstrations"] = scalars["episode_return"] / self.algo.reference_return
                for logger in self.loggers:
                    logger.log_scalars(self.frames, self.seconds, scalars)

                # --- outside the training clock: evaluation, checkpoint ---
                if self.next_eval is not None and self.frames >= self.next_eval:
                    self._log_eval()
                    while self.next_eval <= self.frames:
                        self.next_eval += cfg.eval.every
                if self.next_replay is not None and self.frames >= self.next_replay:
                    self._log_replay()
                    while self.next_replay <= self.frames:
                        self.next_replay += replay_every
                if self._stop_signal is not None:
                    self.save()
                    raise Interrupted(self._stop_signal, self.run_dir, self.frames)
                if self._checkpoint_due() and self.budget_left():
                    self.save()
                while self.next_checkpoint <= self.frames:
                    self.next_checkpoint += cfg.checkpoint.every
                progress.update(self.frames, self.seconds, self.best_train.last_reward)
            if cfg.eval.every > 0 and (self.last_eval is None or self.last_eval.frames != self.frames):
                self._log_eval()  # the final policy is always evaluated (once: the last batch may have been)
            self.save()  # before the collector shuts down: its open rollout is part of the checkpoint
        finally:
            _restore_signal_handlers(previous_handlers)
            progress.close()
            batches.close()  # the collector's generator holds global contexts (exploration type): leave them now
            collector.shutdown()
            self._collector = None
        summary = self.summary()
        self.write_summary(summary)
        for logger in self.loggers:
            logger.close()
        return summary

    def _checkpoint_due(self) -> bool:
        """Every checkpoint.every frames, and every checkpoint.every_seconds of wall clock (so a kill loses
        at most that); checkpoints are written between batches, where a resumed run can continue exactly."""
        every_seconds = self.cfg.checkpoint.every_seconds
        return self.frames >= self.next_checkpoint or (every_seconds is not None and self.clock() - self._last_save >= every_seconds)

    def _catch_stop_signals(self) -> dict:
        """SIGINT and SIGTERM end the run at the next batch boundary, with a checkpoint; a second one stops
        at once. Only the main thread may install handlers (a sweep launcher's worker thread keeps Python's)."""
        self._stop_signal = None
        if threading.current_thread() is not threading.main_thread():
            return {}

        def on_signal(signum, frame):
            if self._stop_signal is not None:
                raise KeyboardInterrupt
            self._stop_signal = signum

        return {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}

    def _finishedepisode_returns(self, rewards: torch.Tensor, dones: torch.Tensor) -> list[float]:
        """Returns of the episodes that ended in this batch; carries the open ones over."""
        return episode_returns(rewards, dones, self.episode_returns)

    def _log_eval(self) -> None:
        window = self.evaluate()
        self.last_eval = window
        self.best_eval.update(window)
        if window.episode_return is not None:
            self.max_eval_return = max(window.episode_return, self.max_eval_return or -float("inf"))
        self.target.add_eval(window.episode_return, self.frames, self.seconds)
        for logger in self.loggers:
            logger.log_window("eval", window)

    def _log_replay(self) -> None:
        """logger.replay_every: one greedy episode (unified/replay.py), from the same start state each
        time, handed to the loggers that draw replays. Outside the training clock, and the RNG states
        are put back, so a run with replays learns exactly as one without."""
        from unified.replay import Replayer

        if self._replayer is None:
            self._replayer = Replayer.build(self.cfg, self.algo, self.device, self.cfg.seed + EVAL_SEED_OFFSET)
        rng = rng_states()
        self._replayer.reseed()
        episode = self._replayer.episode(max_steps=self.cfg.eval.steps)  # at most an evaluation's length
        set_rng_states(rng)
        for logger in self.loggers:
            logger.log_replay(self.frames, self.seconds, episode)

    # ------------------------------------------------------------------ results
    def summary(self) -> dict:
        return {
            "env": self.cfg.env.name,
            "algo": self.cfg.algo.name,
            "network": self.cfg.network.name,
            "seed": self.cfg.seed,
            "frames": self.frames,
            "seconds": self.seconds,
            "episodes": self.episodes,
            "windows": self.train_windows.closed,
            **self.best_train.summary(),
            "mean_step_ms": mean_step_ms(self.seconds, self.frames),
            "eval": {**self.best_eval.summary(), "last_reward": None if self.last_eval is None else self.last_eval.reward,
                     "last_episode_return": None if self.last_eval is None else self.last_eval.episode_return,
                     "max_episode_return": self.max_eval_return, "evaluations": self.evaluations},
            "target_return": self.target.summary(),
            **self._versus_demonstrations(),
        }

    def _versus_demonstrations(self) -> dict:
        """IL runs: the dataset's rewards beside the run's, and the run's as shares of them (thesis 4.1)."""
        demos = self.algo.demonstrations
        if demos is None or not demos.stats:
            return {}
        episode, window = demos.stats["episodes"]["average_reward"], demos.stats["windows"]["average_reward"]
        best_window = self.best_train.summary().get("max_reward")

        def share(value, of):
            return None if value is None or not of else value / of

        return {"demonstrations": {"dataset": str(demos.path), "average_episode_reward": episode, "average_window_reward": window,
                                   "max_reward_share": share(best_window, window),
                                   "max_eval_episode_return_share": share(self.max_eval_return, episode),
                                   "last_eval_episode_return_share": share(None if self.last_eval is None else self.last_eval.episode_return, episode)}}

    def write_summary(self, summary: dict) -> None:
        tmp = self.run_dir / ".summary.json.tmp"
        tmp.write_text(json.dumps(summary, indent=2))
        tmp.replace(self.run_dir / "summary.json")

    def run_eval_only(self) -> dict:
        """mode=eval: one evaluation rollout of the loaded policy (the thesis's --run)."""
        self.open_loggers()
        self._log_eval()
        for logger in self.loggers:
            logger.close()
        summary = self.summary()
        self.write_summary(summary)
        return summary

    def record(self) -> dict:
        """mode=record: the loaded policy, greedy as in evaluation, rolled out on the training env
        (env.num_envs copies) into RUN_DIR/dataset, with its statistics (unified/datasets.py)."""
        from unified.datasets import describe_action_spec, describe_observation, record_demonstrations

        info = {"env": self.cfg.env.name, "demonstrator": self.cfg.algo.name, "network": self.cfg.network.name,
                "checkpoint": str(self.cfg.checkpoint.load), "seed": self.cfg.seed,
                "observation": describe_observation(self.obs_shape, self.env.observation_spec["observation"].dtype),
                "action": describe_action_spec(self.algo.action_spec.cpu()),
                "env_config": OmegaConf.to_container(self.cfg.env, resolve=True)}
        mode = self.cfg.progress.value if hasattr(self.cfg.progress, "value") else self.cfg.progress
        progress = Progress(mode, self.cfg.record.frames, f"record {self.cfg.algo.name} {self.cfg.env.name}")
        try:
            return record_demonstrations(self.env, self.algo.collect_policy, self.cfg.record.frames, self.run_dir, info,
                                         self.cfg.metrics.window, self.device, progress)
        finally:
            progress.close()


def _restore_signal_handlers(handlers: dict) -> None:
    for sig, handler in handlers.items():
        signal.signal(sig, handler)


IGNORED_ON_RESUME = ("resume", "train", "progress", "checkpoint")  # may change when a run is continued
BUDGET_KEYS = ("train.frames", "train.seconds", "train.episodes")  # given beside resume=true, they extend the run
FREE_ON_RESUME = ("resume", "progress")  # change nothing the run computes


def resume_config(cfg: DictConfig, run_dir: Path, overrides: Sequence[str]) -> DictConfig:
    """`resume=true hydra.run.dir=RUN [budget keys]`: RUN's own config.yaml, with the budget keys given.
    Any other key must repeat the run's value; one that would change it is refused, naming it."""
    from unified.replay import load_run_config

    if not (run_dir / "config.yaml").is_file():
        raise UserError(f"resume=true: {run_dir} holds no run (no config.yaml); pass hydra.run.dir=RUN_DIR of the run to continue")
    run_cfg = load_run_config(run_dir)
    given = {_override_key(o) for o in overrides}
    for key in sorted(given):
        if key.startswith("hydra.") or key in FREE_ON_RESUME or key in BUDGET_KEYS:
            continue
        now, before = _config_at(cfg, key), _config_at(run_cfg, key)
        if now != before:
            raise UserError(f"resume=true continues {run_dir} with its own config.yaml, so {key} cannot change (run: {_short(before)}, "
                            f"given: {_short(now)}); drop it (only {', '.join(BUDGET_KEYS)} extend a run), or start a new run")
    for key in (*BUDGET_KEYS, "progress"):
        if key in given:
            OmegaConf.update(run_cfg, key, OmegaConf.select(cfg, key))
    run_cfg.resume = True
    return run_cfg


def _override_key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def _config_at(cfg: DictConfig, key: str):
    """What `key` (a dotted key, a group such as algo, or experiment: the whole config) sets, as plain data."""
    if key == "experiment":
        node = OmegaConf.masked_copy(cfg, [k for k in cfg if k not in IGNORED_ON_RESUME])
    else:
        node = OmegaConf.select(cfg, key, default=None)
    return OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else getattr(node, "value", node)


def _short(value) -> str:
    text = str(value)
    return text if len(text) <= 60 else text[:57] + "..."


@stop_on_full_disk  # ENOSPC / EDQUOT from any write: one line (DiskFullError), not a traceback
def run_experiment(cfg: DictConfig, run_dir: Path, overrides: Optional[Sequence[str]] = None) -> dict:
    """What `unified-run OVERRIDES` does with the config composed from them: train or evaluate, in
    `run_dir`. With resume=true the run's own config.yaml is used, extended by the budget keys among
    `overrides` (the command line's key=value list)."""
    run_dir = Path(run_dir)
    check_run_dir(run_dir)  # never into / or a folder holding other files
    saved = run_dir / "config.yaml"
    restart = False
    if cfg.resume:
        cfg = resume_config(cfg, run_dir, overrides or [])
        validate(cfg)
        ckpt.remove_leftovers(run_dir)  # a checkpoint being written when the run was killed
        restart = not (run_dir / "checkpoints" / ckpt.LATEST).is_file()
        if restart:
            print(f"resume=true: {run_dir} has no checkpoint yet (stopped before its first); starting it over from its config.yaml",
                  file=sys.stderr)
    else:
        validate(cfg)
        if saved.exists() or (run_dir / "checkpoints").exists():
            raise UserError(f"{run_dir} already holds a run; pass resume=true to continue it, or choose another hydra.run.dir")
    experiment = Experiment(cfg, run_dir)  # user mistakes in env/algo/network surface here, before any file
    if cfg.checkpoint.load and not cfg.resume:
        experiment.load_weights(cfg.checkpoint.load, full=False)  # start from (or evaluate) a trained policy
    run_dir.mkdir(parents=True, exist_ok=True)
    write_config(saved, cfg)  # on resume too: a budget extended there is the run's budget from now on
    mode = getattr(cfg.mode, "value", cfg.mode)
    if mode == "eval":
        return experiment.run_eval_only()
    if mode == "record":
        return experiment.record()
    return experiment.train(resume=cfg.resume and not restart, restart=restart)


def write_config(path: Path, cfg: DictConfig) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(OmegaConf.to_yaml(cfg, resolve=True))
    tmp.replace(path)


def _only_keys_in(config, reference):
    """`config` without the keys that `reference` lacks (recursively)."""
    if not (OmegaConf.is_dict(config) and OmegaConf.is_dict(reference)):
        return config
    return OmegaConf.create({k: _only_keys_in(config[k], reference[k]) for k in config if k in reference})


def _first_difference(a, b, prefix: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                return _first_difference(a.get(key), b.get(key), f"{prefix}{key}.")
    return f"{prefix.rstrip('.')} (run: {a}, now: {b})"
