#!/usr/bin/env bash
# Install anywhere: builds the wheel (from a copy of the sources, so the repo gets no build/ or
# egg-info), installs it into a fresh venv, and from a temporary folder outside the repo runs a tiny
# experiment, its replay and its report through its console scripts (unified-export too). CI runs it after `make test`.
# Usage: scripts/check_wheel.sh   (PYTHON=python3.X to pick the interpreter; KEEP=1 keeps the temp folder)
set -euo pipefail
REPO="$(cd "$(dirname "$0")/.." && pwd)"
PYTHON="${PYTHON:-python3}"
# the fresh venv is ~2 GB (torch & co.): on tmpfs when there is room, since writing and deleting it on
# this disk takes minutes; WHEEL_CHECK_TMP=DIR picks the folder
BASE="${WHEEL_CHECK_TMP:-}"
if [ -z "$BASE" ]; then
  BASE="${TMPDIR:-/tmp}"
  if [ -d /dev/shm ] && [ -w /dev/shm ] && ! grep -qE '^[^ ]+ /dev/shm [^ ]+ [^ ]*noexec' /proc/mounts 2>/dev/null \
     && [ "$(df -Pk /dev/shm | awk 'NR==2 {print $4}')" -gt $((6 * 1024 * 1024)) ]; then
    BASE=/dev/shm
  fi
fi
WORK="$(mktemp -d "$BASE/unified-wheel.XXXXXX")"
[ "${KEEP:-0}" = 1 ] && echo "check_wheel: keeping $WORK" || trap 'rm -rf "$WORK"' EXIT
step() { printf 'check_wheel [%4ss] %s\n' "$SECONDS" "$*"; }

step "sources: a copy of what the build reads"
mkdir "$WORK/src"
tar -C "$REPO" --exclude=__pycache__ --exclude='*.egg-info' -cf - pyproject.toml setup.py MANIFEST.in README.md conf unified \
  | tar -xf - -C "$WORK/src"

step "a fresh venv"
"$PYTHON" -m venv "$WORK/venv"
BIN="$WORK/venv/bin"

step "the wheel (pip wheel, with build isolation as a user's pip would)"
(cd "$WORK/src" && "$BIN/pip" wheel . --no-deps -q -w "$WORK/dist")
WHEEL="$(ls "$WORK"/dist/unified-*.whl)"
"$BIN/python" - "$WHEEL" "$WORK/src/conf" <<'PY'
import sys, zipfile
from pathlib import Path
names = set(zipfile.ZipFile(sys.argv[1]).namelist())
conf = Path(sys.argv[2])
want = {f"unified/conf/{p.relative_to(conf).as_posix()}" for p in conf.rglob("*.yaml")}
shipped = {n for n in names if n.startswith("unified/conf/")}
assert "unified/conf/config.yaml" in shipped, "the wheel has no unified/conf/config.yaml"
assert shipped == want, f"missing {sorted(want - shipped)}, extra {sorted(shipped - want)}"
stray = sorted(n for n in names if not n.startswith(("unified/", "unified-")))
assert not stray, f"stray files in the wheel: {stray}"
print(f"check_wheel: {Path(sys.argv[1]).name} ships {len(shipped)} yaml files under unified/conf")
PY

step "installing the wheel and its dependencies into the fresh venv"
# --no-compile: no bytecode for torch & co. up front (minutes on 2 cores); pip's notes on the local indexes filtered out
"$BIN/pip" install -q --no-compile "$WHEEL" 2> >(grep -v "^WARNING: Location .* is ignored" >&2)

step "a tiny experiment, its replay and its report, from a folder outside the repo"
mkdir "$WORK/elsewhere" && cd "$WORK/elsewhere"
unset PYTHONPATH
export MPLBACKEND=Agg
"$BIN/python" - "$REPO" <<'PY'
import sys
from pathlib import Path
import unified
from unified.config.settings import CONF_DIR
package = Path(unified.__file__).resolve().parent
assert Path(sys.argv[1]).resolve() not in package.parents, f"unified came from the repo: {package}"
assert Path(CONF_DIR) == package / "conf" and (Path(CONF_DIR) / "config.yaml").is_file(), CONF_DIR
print(f"check_wheel: unified from {package}, CONF_DIR {CONF_DIR}")
PY
step "unified-run"
"$BIN/unified-run" env=cartpole algo=ppo train.frames=256 metrics.window=16 eval.every=0 \
  checkpoint.every=256 progress=none hydra.run.dir=RUN
test -s RUN/summary.json || { echo "check_wheel: RUN/summary.json missing" >&2; exit 1; }
step "unified-replay"
"$BIN/unified-replay" RUN out=RUN/r.rrd max_steps=20
test -s RUN/r.rrd || { echo "check_wheel: RUN/r.rrd missing" >&2; exit 1; }
step "unified-export"
"$BIN/unified-export" RUN --out RUN/policy.pt
test -s RUN/policy.pt || { echo "check_wheel: RUN/policy.pt missing" >&2; exit 1; }
step "unified-report"
"$BIN/unified-report" RUN --out REPORT
test -n "$(ls -A REPORT)" || { echo "check_wheel: REPORT is empty" >&2; exit 1; }
step "ok: $(ls REPORT | tr '\n' ' ')"
