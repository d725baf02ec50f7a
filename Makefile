# Everything installs into .venv in the repo; each target sets it up first.
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup run lint test test-ray test-long test-fast bench wheel-check clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch==2.13.0 is pinned: pip takes the CPU wheel on this disk (a range could pull a CUDA build)
	$(BIN)/pip install -q -e ".[test]"
	touch $(STAMP)

run: setup  ## the main job: PPO on the thesis's CartPole, printing the thesis's results table
	$(BIN)/unified-run experiment=cartpole_seed_ppo

lint: setup  ## ruff: pyflakes, pycodestyle (lines up to 120) and import order
	$(BIN)/ruff check unified tests scripts

test: lint  ## ruff, then the whole suite (CI runs this), one worker per core
	$(BIN)/pytest -n auto --dist worksteal

test-ray: setup  ## the Ray launcher's scale test, after installing the ray extra (torchrl imports ray at start-up once it is installed)
	$(BIN)/pip install -q -e ".[ray]"
	$(BIN)/pytest -m scale -k ray

test-long: setup  ## the learning tests that make test leaves out (SAC + HER on FetchReach: ~12 min; TD3, DDPG on Pendulum)
	$(BIN)/pytest -m long

test-fast: setup  ## everything but the learning tests
	$(BIN)/pytest -n auto -m "not learning"

bench: setup  ## thesis Table 5 protocol: our PPO and DQN on seed-protocol CartPole (5 seeds)
	$(BIN)/python scripts/bench_cartpole.py

wheel-check:  ## install anywhere: the wheel into a fresh venv, a tiny run, replay and report from a temp folder
	bash scripts/check_wheel.sh

clean:
	rm -rf outputs multirun .pytest_cache
