"""A dataset recorded on a gymnasium env as a Minari dataset (the optional `minari[hdf5]` package)."""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from unified.common.errors import UserError
from unified.datasets.loader import load_dataset


def export_minari(
    path: str | Path, dataset_id: str, out_dir: Optional[str | Path] = None, env_id: Optional[str] = None
) -> Path:
    """Writes a dataset recorded on a gymnasium env (`env=gym env.id=ID`, no pixels, no frame
    stacking) as a Minari dataset `dataset_id` (e.g. "cartpole/ppo-expert-v0") under `out_dir`
    (default: Minari's own root, MINARI_DATASETS_PATH or ~/.minari/datasets). Needs the optional
    `minari[hdf5]` package. Each episode becomes a Minari episode (T+1 observations, T actions);
    a stream's last episode, cut by the end of the recording, ends with truncation=True."""
    try:
        import gymnasium
        import minari
        from minari.data_collector import EpisodeBuffer
    except ImportError:
        raise UserError('the Minari export needs Minari: .venv/bin/pip install "minari[hdf5]"') from None
    import re

    if not re.fullmatch(r"([\w.-]+/)*[\w.]+(-[\w.]+)*-v\d+", dataset_id):
        raise UserError(
            f"Minari dataset id {dataset_id!r} must look like NAMESPACE/NAME-vVERSION, e.g. cartpole/ppo-expert-v0"
        )
    demos = load_dataset(path, option="dataset")
    info, env_cfg = demos.info, demos.info.get("env_config", {})
    env_cfg = env_cfg if isinstance(env_cfg, dict) else {}
    gym_id = env_id or (env_cfg.get("id") if env_cfg.get("adapter") == "gym" else None)
    if gym_id is None:
        raise UserError(
            f"dataset {path} was recorded on env={info.get('env')}, not a gymnasium env (env=gym env.id=ID); "
            "pass its gymnasium id (--env-id ID) only if its observations and actions are exactly that env's"
        )
    if env_cfg.get("frame_stack", 1) > 1 or env_cfg.get("pixels"):
        raise UserError(
            f"dataset {path} holds stacked or rendered observations, not {gym_id}'s own: "
            "Minari datasets keep the env's observation space"
        )
    env = gymnasium.make(gym_id)
    obs_space, act_space = env.observation_space, env.action_space
    if tuple(obs_space.shape or ()) != tuple(info["observation"]["shape"]) or (
        info["action"]["kind"] == "discrete"
    ) != isinstance(act_space, gymnasium.spaces.Discrete):
        raise UserError(
            f"dataset {path}'s observations/actions do not have {gym_id}'s spaces ({obs_space}, {act_space})"
        )
    data = demos.data
    episode = torch.as_tensor(data["episode"]).numpy()
    starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    ends = np.r_[starts[1:], len(episode)]
    obs, nxt = torch.as_tensor(data["observation"]).numpy(), torch.as_tensor(data["next", "observation"]).numpy()
    act = torch.as_tensor(data["action"]).numpy()
    rew = torch.as_tensor(data["next", "reward"]).numpy().reshape(-1)
    term = torch.as_tensor(data["next", "terminated"]).numpy().reshape(-1)
    trunc = torch.as_tensor(data["next", "truncated"]).numpy().reshape(-1).copy()
    done = torch.as_tensor(data["next", "done"]).numpy().reshape(-1)
    buffers = []
    for i, (a, b) in enumerate(zip(starts, ends)):
        if not done[b - 1]:
            trunc[b - 1] = True  # cut by the end of the recording
        buffers.append(
            EpisodeBuffer(
                id=i,
                observations=np.concatenate([obs[a:b], nxt[b - 1 : b]]).astype(obs_space.dtype),
                actions=act[a:b].astype(act_space.dtype),
                rewards=rew[a:b].astype(np.float64).tolist(),
                terminations=term[a:b].tolist(),
                truncations=trunc[a:b].tolist(),
            )
        )
    previous = os.environ.get("MINARI_DATASETS_PATH")
    if out_dir is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(Path(out_dir).resolve())
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings(
                "ignore", category=UserWarning, module="minari"
            )  # its advice to add an e-mail, permalink, eval env
            made = minari.create_dataset_from_buffers(
                dataset_id,
                buffers,
                env=gym_id,
                algorithm_name=str(info.get("demonstrator")),
                author="unified (mode=record)",
                description=(
                    f"Recorded by unified from {info.get('checkpoint')} on {gym_id}, seed {info.get('seed')}, "
                    f"{len(demos)} interactions"
                ),
                data_format="hdf5",
                jpeg_encoding=False,
            )  # no JPEG: Minari's default encoding of images is lossy
        return Path(made.spec.data_path).parent
    except ValueError as err:  # e.g. the id is malformed or already taken (Minari never overwrites either)
        raise UserError(
            f"Minari refused {dataset_id!r}: {str(err).splitlines()[0] if str(err) else type(err).__name__}"
        ) from None
    finally:
        if out_dir is not None:
            if previous is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = previous
