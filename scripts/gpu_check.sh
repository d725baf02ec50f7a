#!/usr/bin/env bash
# The GPU path in one go, on a machine with a CUDA device (under 8 minutes): the tests marked cuda, then
# scripts/bench_gpu.py (Catch PPO with 1024 envs, HalfCheetah SAC updates at batch 256 and 1024, each on cuda
# and on cpu) as the markdown table that docs/benchmarks.md keeps, with the card that gave it.
#   bash scripts/gpu_check.sh            (PY=path/to/python to use another interpreter than .venv's)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || echo "gpu_check: no nvidia-smi here"
"$PY" -c "import torch; assert torch.cuda.is_available(), 'torch sees no CUDA device'; print('torch', torch.__version__, 'cuda', torch.version.cuda)"
"$PY" -m pytest -q -p no:cacheprovider -m cuda
"$PY" scripts/bench_gpu.py --markdown
