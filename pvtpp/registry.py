"""Small registries with versioned ids and lazy imports.

An entry maps an id to ``"module:attr"``; nothing is imported until the entry is used, so
``import pvtpp`` stays free of torch, cv2 and jsbsim. Ids may carry a version suffix
(``follow-car-v0``, ``siamrpn-mobilev2-v1``); asking for the bare name (``follow-car``) returns the
highest registered version.
"""

from __future__ import annotations

import difflib
import importlib
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["Registry", "RegistryEntry", "UnknownEntryError", "import_target"]

_VERSIONED = re.compile(r"^(?P<name>[a-z0-9][a-z0-9_.+-]*?)-v(?P<version>\d+)$")
_ID = re.compile(r"^[a-z0-9][a-z0-9_.+-]*$")


class UnknownEntryError(KeyError):
    """An id that is not registered; the message lists the known ids."""

    def __str__(self) -> str:  # KeyError quotes its argument; keep the message readable
        return str(self.args[0])


def import_target(ref: str) -> Any:
    """The object ``"package.module:attr.sub"`` names (imported now)."""
    module_name, _, attr = ref.partition(":")
    obj: Any = importlib.import_module(module_name)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


@dataclass(frozen=True)
class RegistryEntry:
    id: str
    target: str  # "package.module:attribute"
    description: str = ""
    #: "package.module:attribute" of the path (a file or a folder) of the weights the entry loads
    #: when given none: declared with its registration, read by :meth:`shipped_weights`; "" none
    weights: str = ""

    @property
    def name(self) -> str:
        m = _VERSIONED.match(self.id)
        return m.group("name") if m else self.id

    @property
    def version(self) -> int | None:
        m = _VERSIONED.match(self.id)
        return int(m.group("version")) if m else None

    def load(self) -> Any:
        return import_target(self.target)

    def shipped_weights(self) -> Path | None:
        """The weights the entry loads when given none (None: it ships none)."""
        return Path(import_target(self.weights)) if self.weights else None


class Registry:
    """A named collection of entries (trackers, predictors, datasets, scenarios, profiles...)."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._entries: dict[str, RegistryEntry] = {}

    def register(self, id: str, target: str, description: str = "", weights: str = "") -> RegistryEntry:
        if not _ID.match(id):
            raise ValueError(f"{self.kind} id {id!r} must be lower-case letters, digits and '_.+-'")
        if ":" not in target:
            raise ValueError(f"{self.kind} {id!r}: target {target!r} must look like 'module:attr'")
        if weights and ":" not in weights:
            raise ValueError(f"{self.kind} {id!r}: weights {weights!r} must look like 'module:attr'")
        if id in self._entries and self._entries[id].target != target:
            raise ValueError(f"{self.kind} {id!r} is already registered as {self._entries[id].target}")
        entry = RegistryEntry(id, target, description, weights)
        self._entries[id] = entry
        return entry

    def resolve(self, id: str) -> RegistryEntry:
        """The entry for ``id``; a bare name picks its highest version."""
        if id in self._entries:
            return self._entries[id]
        versions = [e for e in self._entries.values() if e.version is not None and e.name == id]
        if versions:
            return max(versions, key=lambda e: e.version or 0)
        known = sorted(self._entries)
        close = difflib.get_close_matches(id, known, n=3)
        hint = f" Did you mean {', '.join(close)}?" if close else ""
        raise UnknownEntryError(f"unknown {self.kind} {id!r}.{hint} Known: {', '.join(known) or '(none)'}")

    def load(self, id: str) -> Any:
        return self.resolve(id).load()

    def ids(self) -> list[str]:
        return sorted(self._entries)

    def entries(self) -> list[RegistryEntry]:
        return [self._entries[k] for k in self.ids()]

    def __contains__(self, id: object) -> bool:
        if not isinstance(id, str):
            return False
        try:
            self.resolve(id)
        except UnknownEntryError:
            return False
        return True

    def __iter__(self) -> Iterator[str]:
        return iter(self.ids())

    def __len__(self) -> int:
        return len(self._entries)
