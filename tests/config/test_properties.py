"""Property tests of the validator (hypothesis): random and mutated override lists, composed and validated as
`unified-run` does, either validate or are refused by a UserError / a Hydra error the CLI turns into one line;
never another exception, never a value of `${oc.env:...}` in the line, nothing run, nothing written.

In-process first (unified.config.schemas.compose_config, then validate; Hydra's and OmegaConf's errors through
unified.cli._one_line, the line main() prints), then a few examples through the real `unified-run`: exit 0, or
exit 2 with one stderr line and no folder left behind. derandomize: CI draws the same examples every time.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml
from hydra.errors import HydraException
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from unified import cli
from unified.common.errors import UserError
from unified.config.validation import validate

from conftest import compose_config, run_cli

SECRET_VARIABLE, SECRET = "UNIFIED_PROPERTY_SECRET", "hunter2-the-secret-value"
MARKER = Path(os.environ.get("TMPDIR", "/tmp")) / f"unified-property-marker-{os.getpid()}"
HYDRA_ERRORS = (
    HydraException,
    OmegaConfBaseException,
    yaml.YAMLError,
    ValueError,
    *cli.COMPOSITION_CRASHES,
)  # main maps
SHOWN = 60  # a value quoted in a line is cut to this many characters


def _leaf_keys(overrides: list[str]) -> list[str]:
    cfg = OmegaConf.to_container(compose_config(overrides), resolve=False)
    keys = []

    def walk(node, prefix):
        for key, value in node.items():
            if isinstance(value, dict) and value:
                walk(value, f"{prefix}{key}.")
            else:
                keys.append(f"{prefix}{key}")

    walk(cfg, "")
    return keys


REAL_KEYS = sorted(
    {k for o in ([], ["algo=dqn", "env=catch", "network=cnn"], ["algo=sac", "env=pendulum"]) for k in _leaf_keys(o)}
)
GROUPS = ["env", "algo", "network", "logger", "metrics", "experiment", "sweep"]
JUNK_KEYS = ["algo.", ".lr", "algo..lr", "algo.lr.x", "newkey", "algo.newkey", "train.lr", "hydra.run.dir", "ü", "a b"]

NUMBERS = st.one_of(
    st.integers(-(2**70), 2**70).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["0", "-0", "0.0", "1e400", "-1e400", "1e-400", "nan", "-nan", "inf", "-inf", "+inf", "1_000"]),
)
TEXT = st.text(st.characters(codec="utf-8", exclude_categories=["Cs"], exclude_characters="\x00"), max_size=12)
INTERPOLATIONS = st.sampled_from(
    [
        "${oc.env:PATH}",
        f"${{oc.env:{SECRET_VARIABLE}}}",
        "${oc.env:UNIFIED_PROPERTY_UNSET}",
        "${oc.env:UNIFIED_PROPERTY_UNSET,3}",
        "${algo.lr}",
        "${env}",
        "${nope}",
        "${",
        "${oc.decode:'[1,2]'}",
        "${oc.select:algo.lr,1}",
        "${now:%H}",
        "${oc.create:{a:1}}",
    ]
)
PAYLOADS = st.sampled_from(  # would create MARKER if anything ran them
    [f"'!!python/object/apply:os.system [\"touch {MARKER}\"]'", f"'$(touch {MARKER})'", f"'`touch {MARKER}`'"]
)
LONG = st.one_of(  # cut in any line that quotes them
    st.text("abcxyz0123456789/._-", min_size=SHOWN + 10, max_size=200),
    st.integers(10**70, 10**90).map(str),
    st.text("abc/", min_size=SHOWN + 10, max_size=100).map(lambda s: f"'{s}'"),
)
SCALARS = st.one_of(
    NUMBERS,
    LONG,
    TEXT,
    TEXT.map(lambda s: f"'{s}'"),
    TEXT.map(lambda s: f'"{s}"'),
    INTERPOLATIONS,
    PAYLOADS,
    st.sampled_from(["", "null", "true", "false", "???", "dqn", "cnn", "catch", "[]", "{}", "{a:1}", "a,b", "x\ny"]),
)
VALUES = st.one_of(
    SCALARS, st.lists(st.one_of(NUMBERS, INTERPOLATIONS, TEXT), max_size=3).map(lambda v: f"[{','.join(v)}]")
)
KEYS = st.one_of(st.sampled_from(REAL_KEYS), st.sampled_from(GROUPS), st.sampled_from(JUNK_KEYS))
OVERRIDES = st.builds(
    lambda prefix, key, value: f"{prefix}{key}={value}", st.sampled_from(["", "", "+", "++", "~"]), KEYS, VALUES
)
OVERRIDE_LISTS = st.lists(st.one_of(OVERRIDES, st.sampled_from(["~algo", "algo", "=1", "~env.num_envs"])), max_size=4)

GOOD = [  # valid command lines the mutations start from
    ["algo=dqn", "algo.lr=0.001"],
    ["env=catch", "algo=dqn", "network=cnn", "seed=3"],
    ["experiment=cartpole_dqn"],
    ["algo=sac", "env=pendulum", "algo.tau=0.5", "network.hidden=[32,32]"],
    ["train.frames=1000", "eval.every=0", "logger=[csv]"],
]
NASTY = list("${}[],='\"\n\\ :~+ü.-0e") + ["${oc.env:PATH}", "nan", "-", "1e999"]


@st.composite
def mutated(draw) -> list[str]:
    """A valid command line with one to three mutations: a character put in or taken out, a value or a key
    replaced, an override repeated or dropped."""
    overrides = list(draw(st.sampled_from(GOOD)))
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(overrides) - 1))
        text = overrides[i]
        how = draw(st.sampled_from(["insert", "delete", "value", "key", "repeat", "drop"]))
        if how == "insert":
            at = draw(st.integers(0, len(text)))
            overrides[i] = text[:at] + draw(st.sampled_from(NASTY)) + text[at:]
        elif how == "delete" and text:
            at = draw(st.integers(0, len(text) - 1))
            overrides[i] = text[:at] + text[at + 1 :]
        elif how == "value":
            overrides[i] = f"{text.partition('=')[0]}={draw(VALUES)}"
        elif how == "key":
            overrides[i] = f"{draw(KEYS)}={text.partition('=')[2]}"
        elif how == "repeat":
            overrides.append(text)
        elif how == "drop" and len(overrides) > 1:
            overrides.pop(i)
    return overrides


def refusal_line(overrides: list[str]) -> str | None:
    """None when the overrides validate, else the line `unified-run` prints for them (the contract's checks on it
    are the caller's); any other exception propagates and fails the test."""
    try:
        validate(compose_config(overrides))
    except UserError as err:
        return str(err)
    except HYDRA_ERRORS as err:
        line = cli._one_line(err)
        if line is None:
            raise
        return line
    return None


def assert_one_line(line: str, overrides) -> None:
    assert line and len(line.splitlines()) == 1 and line == line.strip(), (overrides, line)
    assert SECRET not in line and os.environ["PATH"] not in line, (overrides, line)
    for override in overrides:
        value = override.partition("=")[2].strip("'\"")
        assert len(value) <= SHOWN or value not in line, (overrides, "a long value is quoted whole", line)


PROPERTY = settings(
    max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow], database=None
)


@pytest.fixture
def sandbox(tmp_path, monkeypatch):
    """A fresh working folder (nothing may be written in it) and the secret an interpolation may reach."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv(SECRET_VARIABLE, SECRET)
    MARKER.unlink(missing_ok=True)
    yield tmp_path
    assert not MARKER.exists(), "an override ran code"
    assert not list(tmp_path.iterdir()), "composing or validating wrote into the working folder"


ALWAYS = [  # drawn first every time: the cases and the kinds of value a line must not print whole
    ["algo.lr=${oc.env:PATH}"],
    [f"algo.lr=${{oc.env:{SECRET_VARIABLE}}}"],
    [f"mode=${{oc.env:{SECRET_VARIABLE}}}"],
    ["+algo.newkey=1"],
    ["algo.lr=0.1\n2"],
    ['env.id="Cart\u2028Pole"'],
    ["seed=" + "9" * 100],
    ["network.hidden=[" + "1," * 50 + "0]"],
    ["hydra.run.dir=" + "d" * 100 + "/a=b"],
    ["env=[32,32]"],
    ["experiment=${oc.select:algo.lr,1}"],
    ["~algo=[]"],
]


def test_random_overrides_validate_or_are_one_line(sandbox):
    @PROPERTY
    @given(OVERRIDE_LISTS)
    def check(overrides):
        line = refusal_line(overrides)
        if line is not None:
            assert_one_line(line, overrides)

    for overrides in ALWAYS:
        check = example(overrides)(check)
    check()


def test_mutated_command_lines_validate_or_are_one_line(sandbox):
    @settings(PROPERTY, max_examples=30)
    @given(mutated())
    def check(overrides):
        line = refusal_line(overrides)
        if line is not None:
            assert_one_line(line, overrides)

    check()


def test_the_good_command_lines_validate():  # the mutations start from valid command lines
    for overrides in GOOD:
        assert refusal_line(overrides) is None, overrides


CLI_EXAMPLES = 4  # a new interpreter each: seconds apiece
CLI_TINY = ["env.num_envs=2", "algo.steps_per_batch=16", "train.frames=32", "eval.every=0", "progress=none"]


def test_through_the_real_cli_exit_0_or_one_line_exit_2_and_no_folder(tmp_path, monkeypatch):
    monkeypatch.setenv(SECRET_VARIABLE, SECRET)
    seen = []

    @settings(PROPERTY, max_examples=CLI_EXAMPLES - 1)
    @given(st.one_of(OVERRIDE_LISTS.filter(bool), mutated()))  # [] is the example below
    @example([])  # one that runs: exit 0, its folder written
    def check(overrides):
        cwd = tmp_path / f"example{len(seen)}"
        cwd.mkdir()
        result = run_cli(*CLI_TINY, *overrides, "hydra.run.dir=runs/x", cwd=cwd)
        seen.append((overrides, result.returncode))
        assert "Traceback" not in result.stderr and not MARKER.exists(), (overrides, result.stderr[-3000:])
        if result.returncode != 0:
            lines = [line for line in result.stderr.splitlines() if line.strip()]
            assert result.returncode == 2 and len(lines) == 1, (overrides, result.returncode, result.stderr[-3000:])
            assert lines[0].startswith("unified-run: error: "), lines
            assert_one_line(lines[0], overrides)
            assert not list(cwd.iterdir()), (overrides, "a refused command left a folder")

    check()
    assert len(seen) == CLI_EXAMPLES and seen[0] == ([], 0), seen
    assert (tmp_path / "example0" / "runs" / "x" / "summary.json").is_file()
