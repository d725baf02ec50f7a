"""One registry per kind of component (envs, algorithms, networks).

A component is registered once, with its config dataclass; the Hydra ConfigStore schemas are
derived from the registries (see `unified.config.schemas.store_schemas`), so no second list is kept in
step by hand.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Generic, TypeVar

from unified.common.errors import UserError

T = TypeVar("T")


@dataclass(frozen=True)
class Entry(Generic[T]):
    name: str
    target: T  # the class or builder function
    config: type  # its config dataclass (the Hydra schema)


class Registry(Generic[T]):
    def __init__(self, kind: str):
        self.kind = kind  # "env", "algo", "network": also the Hydra group the schemas go to
        self._entries: dict[str, Entry[T]] = {}

    def register(self, name: str, config: type) -> Callable[[T], T]:
        def decorator(target: T) -> T:
            if name in self._entries:
                raise ValueError(f"{self.kind} {name!r} is registered twice")
            self._entries[name] = Entry(name, target, config)
            return target

        return decorator

    def __getitem__(self, name: str) -> Entry[T]:
        if name not in self._entries:
            known = ", ".join(sorted(self._entries))
            raise UserError(f"unknown {self.kind} {name!r}; choose one of: {known}")
        return self._entries[name]

    def __contains__(self, name: str) -> bool:
        return name in self._entries

    def __iter__(self):
        return iter(sorted(self._entries))

    def entries(self) -> list[Entry[T]]:
        return [self._entries[n] for n in sorted(self._entries)]

    def get(self, name: str, default: Any = None):
        return self._entries.get(name, default)
