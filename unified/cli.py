"""`unified-run`: the Hydra app. It turns a config into an experiment and reports user mistakes
as one line on stderr with exit status 2; the library (unified.experiment) does the work."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from hydra.errors import HydraException
from omegaconf import DictConfig
from omegaconf.errors import OmegaConfBaseException

from unified.config import CONF_DIR, store_schemas
from unified.errors import UserError

store_schemas()


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="config")
def _task(cfg: DictConfig):
    from unified.experiment import run_experiment
    from unified.metrics.thesis import format_table

    hydra_cfg = HydraConfig.get()
    run_dir = Path(hydra_cfg.runtime.output_dir)
    try:
        summary = run_experiment(cfg, run_dir)
    except UserError as err:
        if run_dir.is_dir() and not any(run_dir.iterdir()):
            run_dir.rmdir()  # leave no empty folder behind for a mistyped command
        if hydra_cfg.mode == RunMode.MULTIRUN:
            raise  # the sweep reports it once all jobs are done
        _fail(str(err))
    # mode=record returns the dataset's statistics table (thesis Tables 4, 7, 9); the others, the results table
    print(summary["table"] if "table" in summary else format_table([summary]))
    print(f"run folder: {run_dir}")
    return summary


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    line = text[0] if text else type(err).__name__
    if isinstance(err, (HydraException, OmegaConfBaseException)):
        cause = err.__cause__
        detail = str(cause).strip().splitlines()[0] if cause is not None and str(cause).strip() else ""
        if detail and detail not in line:
            line = f"{line}: {detail}"
        line += "; see `unified-run --help` for the groups and keys"
    return line


def _fail(message: str):
    print(f"unified-run: error: {message}", file=sys.stderr)
    sys.exit(2)


def main() -> None:
    # Let Hydra's errors reach us (instead of its multi-line report), to answer in one line.
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        _task()
    except UserError as err:
        _fail(str(err))
    except (HydraException, OmegaConfBaseException) as err:
        _fail(_one_line(err))
    except KeyboardInterrupt:
        print("unified-run: interrupted; continue with resume=true hydra.run.dir=RUN_DIR", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
