"""The env / algo / network config dataclasses as a JSON description, cached per version of the package's
source, so that composing a config (`unified-run --help`, `--cfg job`, a config mistake) needs neither torch
nor the registries that import it.

The registries stay the one source: the description is derived from them (`describe`), written to the user's
cache keyed by a hash of every source file of the package, and rebuilt into dataclasses of the same names,
fields, types, defaults and ranges (`rebuild`). Any change to the source makes a new key, so a stale
description is never used; a schema this format cannot describe is simply not cached (the registries are
imported then). Reading a description builds plain dataclasses from a fixed set of types: nothing in the file
is executed. The file carries a sha256 of its own content: a damaged or hand-edited file is ignored and
rebuilt, with one line on stderr (`--cfg job` and `--help`, which never import the registries, rely on it); a
run also compares the description it composed with against the registries before it builds anything
(unified.config.schemas `check_cached_description`, called by unified.config.validation `registry_typed`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
import time
import typing
from pathlib import Path
from typing import Any, Optional, Union

from omegaconf import MISSING

from unified.config.settings import RANGE, Choice, Range

FORMAT = 2  # bump when the description's layout changes (2: the file's checksum)
PACKAGE = Path(__file__).resolve().parent.parent  # unified/: every source file is hashed
PRUNE_AFTER_DAYS = (
    7  # descriptions of other source versions (other installs, earlier edits) older than this are removed
)
_SCALARS = {int: "int", float: "float", bool: "bool", str: "str"}


class Undescribable(Exception):
    """A schema holds something the description has no form for (the registries are used instead)."""


def cache_dir() -> Path:
    """UNIFIED_CACHE_DIR, else $XDG_CACHE_HOME/unified, else ~/.cache/unified."""
    if os.environ.get("UNIFIED_CACHE_DIR"):
        return Path(os.environ["UNIFIED_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "unified"


def source_key() -> str:
    """A hash of every source file of the package (its path and bytes) and of the description's format."""
    digest = hashlib.sha256(f"format {FORMAT}".encode())
    for path in sorted(PACKAGE.rglob("*.py")):
        digest.update(str(path.relative_to(PACKAGE)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:24]


def cache_path(key: str) -> Path:
    return cache_dir() / f"schemas-{key}.json"


# ---------------------------------------------------------------------------------------------- describe
def describe(schemas: dict[str, dict[str, type]]) -> dict:
    """group -> option -> dataclass, as JSON-able data (Undescribable when a field's type has no form here)."""
    return {group: {name: _describe_class(cls) for name, cls in options.items()} for group, options in schemas.items()}


def _describe_class(cls: type) -> dict:
    hints = typing.get_type_hints(cls)
    fields = []
    for f in dataclasses.fields(cls):
        if set(f.metadata) - {RANGE}:
            raise Undescribable(f"{cls.__name__}.{f.name}: metadata {sorted(f.metadata)}")
        rng = f.metadata.get(RANGE)
        fields.append(
            {
                "name": f.name,
                "type": _describe_type(hints[f.name]),
                "default": _describe_default(f),
                "range": None if rng is None else dataclasses.asdict(rng),
            }
        )
    return {"class": cls.__name__, "fields": fields}


def _describe_type(hint) -> Any:
    if hint in _SCALARS:
        return _SCALARS[hint]
    if hint is Any:
        return "any"
    if isinstance(hint, type) and issubclass(hint, Choice):
        return {"enum": hint.__name__, "members": [[m.name, m.value] for m in hint]}
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is Union and len(args) == 2 and type(None) in args:
        return {"optional": _describe_type(next(a for a in args if a is not type(None)))}
    if origin is list and len(args) == 1:
        return {"list": _describe_type(args[0])}
    if origin is dict and len(args) == 2:
        return {"dict": [_describe_type(args[0]), _describe_type(args[1])]}
    raise Undescribable(repr(hint))


def _describe_default(f: dataclasses.Field) -> dict:
    if f.default_factory is not dataclasses.MISSING:
        return {"factory": _json_value(f.default_factory())}
    if f.default is dataclasses.MISSING or f.default == MISSING:
        return {"missing": True}
    if isinstance(f.default, Choice):
        return {"member": f.default.name}
    return {"value": _json_value(f.default)}


def _json_value(value):
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    if isinstance(value, dict) and all(isinstance(k, str) for k in value):
        return {k: _json_value(v) for k, v in value.items()}
    raise Undescribable(repr(value))


# ---------------------------------------------------------------------------------------------- rebuild
def rebuild(description: dict) -> dict[str, dict[str, type]]:
    """The dataclasses `describe` described: same names, fields, types, defaults and ranges."""
    return {
        group: {name: _rebuild_class(spec) for name, spec in options.items()} for group, options in description.items()
    }


def _rebuild_class(spec: dict) -> type:
    fields = []
    for f in spec["fields"]:
        hint = _rebuild_type(f["type"])
        metadata = {} if f["range"] is None else {RANGE: Range(**f["range"])}
        default = f["default"]
        if "factory" in default:
            field = dataclasses.field(default_factory=_copier(default["factory"]), metadata=metadata)
        elif "missing" in default:
            field = dataclasses.field(default=MISSING, metadata=metadata)
        elif "member" in default:
            field = dataclasses.field(default=_enum_of(hint)[default["member"]], metadata=metadata)
        else:
            field = dataclasses.field(default=default["value"], metadata=metadata)
        fields.append((f["name"], hint, field))
    return dataclasses.make_dataclass(spec["class"], fields)


def _copier(value):
    return lambda: json.loads(json.dumps(value))  # a fresh list / dict per instance, as a default_factory gives


def _rebuild_type(spec):
    if isinstance(spec, str):
        return Any if spec == "any" else {v: k for k, v in _SCALARS.items()}[spec]
    if "enum" in spec:
        return Choice(spec["enum"], [tuple(m) for m in spec["members"]])
    if "optional" in spec:
        inner = _rebuild_type(spec["optional"])
        return Optional[inner]
    if "list" in spec:
        return list[_rebuild_type(spec["list"])]
    key, value = spec["dict"]
    return dict[_rebuild_type(key), _rebuild_type(value)]


def _enum_of(hint) -> type:
    args = typing.get_args(hint)
    return next(a for a in args if a is not type(None)) if args else hint


# ---------------------------------------------------------------------------------------------- the cache file
def checksum(key: str, description: dict) -> str:
    """sha256 of the key and the description as canonical JSON (sorted keys, no spaces): what the file must match."""
    canonical = json.dumps({"key": key, "schemas": description}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def described(schemas: dict[str, dict[str, type]]) -> Optional[dict]:
    """`describe(schemas)` as it reads back from the file (tuples as lists), None when it cannot be described."""
    try:
        return json.loads(json.dumps(describe(schemas)))
    except Undescribable:
        return None


def read(key: str) -> tuple[Optional[dict[str, dict[str, type]]], Optional[dict], bool]:
    """(schemas, their description, damaged) of the file cached for `key`: (None, None, False) when there is none,
    (None, None, True) when it is unreadable, is not this key's, or does not match its checksum."""
    path = cache_path(key)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None, None, False
    except (OSError, ValueError):  # ValueError: bytes that are not UTF-8
        return None, None, True
    try:
        data = json.loads(text)
        description = data["schemas"]
        if data.get("key") != key or data.get("sha256") != checksum(key, description):
            return None, None, True
        return rebuild(description), description, False
    except (ValueError, KeyError, TypeError, AttributeError, IndexError, RecursionError):
        return None, None, True


def load(key: str) -> Optional[dict[str, dict[str, type]]]:
    """The schemas cached for this source `key`; None when there are none (or the file is damaged)."""
    return read(key)[0]


def report_rebuilt(key: str, why: str = "was damaged or edited") -> None:
    """The one line a rebuilt cache file is worth (stderr: stdout may be a config being shown)."""
    print(f"unified: the schema cache {cache_path(key)} {why}; rebuilt it", file=sys.stderr, flush=True)


def save(key: str, schemas: dict[str, dict[str, type]]) -> None:
    """Writes the description for `key` (atomically), with its checksum; a cache that cannot be written leaves
    nothing, a schema that cannot be described removes this key's file (the next call imports the registries)."""
    description = described(schemas)
    path = cache_path(key)
    if description is None:
        try:
            path.unlink(missing_ok=True)
        except OSError:
            pass
        return
    text = json.dumps({"key": key, "sha256": checksum(key, description), "schemas": description})
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
        cutoff = time.time() - PRUNE_AFTER_DAYS * 86400
        for old in path.parent.glob("schemas-*.json"):
            if old != path and old.stat().st_mtime < cutoff:
                old.unlink(missing_ok=True)
    except OSError:
        pass
