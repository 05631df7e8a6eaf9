"""The few shims that let the onboard part (``companion`` and the ``pvtpp`` runtime it imports) run on
Python 3.8, JetPack 5's Python on a Jetson AGX Xavier.

On Python 3.11 each name here is the standard library's own (``StrEnum``, ``typing.get_type_hints``,
``types.UnionType``, slotted dataclasses): nothing changes there. On 3.8:

- :class:`StrEnum` is ``str`` + ``Enum`` with ``str()`` giving the value, as 3.11's;
- :data:`SLOTS` is empty, so ``@dataclass(frozen=True, **SLOTS)`` is a plain frozen dataclass;
- :func:`get_type_hints` evaluates the PEP 604 / 585 annotation strings the code is written in
  (``int | None``, ``tuple[float, ...]``, ``Mapping[str, Any]``) into their ``typing`` equivalents;
- :data:`UNION_TYPES` is what ``typing.get_origin`` answers for a union on this interpreter;
- :func:`shutdown_cancelling` is ``executor.shutdown(wait=..., cancel_futures=True)`` (3.9 on).
"""

from __future__ import annotations

import ast
import collections.abc
import concurrent.futures
import enum
import queue
import sys
import types
import typing
from typing import Any

__all__ = ["SLOTS", "UNION_TYPES", "StrEnum", "get_type_hints", "shutdown_cancelling"]

#: ``@dataclass(frozen=True, **SLOTS)``: slotted where dataclasses can (3.10 on), plain before
SLOTS: dict[str, bool] = {"slots": True} if sys.version_info >= (3, 10) else {}

#: what ``typing.get_origin`` gives for ``X | Y`` and ``Union[X, Y]``
UNION_TYPES: tuple[Any, ...] = (
    (typing.Union, types.UnionType) if sys.version_info >= (3, 10) else (typing.Union,)
)

if sys.version_info >= (3, 11):
    from enum import StrEnum
else:

    class StrEnum(str, enum.Enum):
        """Python 3.11's ``enum.StrEnum``: members are strings; ``str()`` and ``format()`` give the value."""

        def __str__(self) -> str:
            return str.__str__(self)

        def _generate_next_value_(name: str, start: int, count: int, last_values: list[Any]) -> str:  # type: ignore[misc]
            return name.lower()


def shutdown_cancelling(executor: concurrent.futures.ThreadPoolExecutor, *, wait: bool) -> None:
    """Shut ``executor`` down, cancelling the work it has not started (3.9's ``cancel_futures``)."""
    if sys.version_info >= (3, 9):
        executor.shutdown(wait=wait, cancel_futures=True)
        return
    while True:  # what 3.9's shutdown does: drain the queue, cancelling each pending item
        try:
            item = executor._work_queue.get_nowait()  # type: ignore[attr-defined]
        except queue.Empty:
            break
        if item is not None:
            item.future.cancel()
    executor.shutdown(wait=wait)


if sys.version_info >= (3, 10):
    from typing import get_type_hints
else:
    # the run-time generic each builtin / collections.abc class stands for before PEP 585 (3.9)
    _GENERIC = {
        list: typing.List,
        tuple: typing.Tuple,
        dict: typing.Dict,
        set: typing.Set,
        frozenset: typing.FrozenSet,
        type: typing.Type,
        collections.abc.Callable: typing.Callable,
        collections.abc.Iterable: typing.Iterable,
        collections.abc.Iterator: typing.Iterator,
        collections.abc.Sequence: typing.Sequence,
        collections.abc.Mapping: typing.Mapping,
        collections.abc.MutableMapping: typing.MutableMapping,
        collections.abc.MutableSequence: typing.MutableSequence,
        collections.abc.Set: typing.AbstractSet,
        collections.abc.Collection: typing.Collection,
    }

    def _subscript(origin: Any, args: Any) -> Any:
        return _GENERIC.get(origin, origin)[args]

    def _union(left: Any, right: Any) -> Any:
        return typing.Union[left, right]

    class _Pep604(ast.NodeTransformer):
        """``A | B`` -> ``_union(A, B)`` and ``G[X]`` -> ``_subscript(G, X)`` in an annotation."""

        def visit_BinOp(self, node: ast.BinOp) -> ast.AST:
            self.generic_visit(node)
            if not isinstance(node.op, ast.BitOr):
                return node
            return ast.Call(ast.Name("__compat_union", ast.Load()), [node.left, node.right], [])

        def visit_Subscript(self, node: ast.Subscript) -> ast.AST:
            self.generic_visit(node)
            index = node.slice.value if isinstance(node.slice, ast.Index) else node.slice  # type: ignore[attr-defined]
            return ast.Call(ast.Name("__compat_subscript", ast.Load()), [node.value, index], [])

    def _evaluate(text: str, globalns: dict[str, Any], localns: dict[str, Any]) -> Any:
        tree = _Pep604().visit(ast.parse(text.strip(), mode="eval"))
        code = compile(ast.fix_missing_locations(tree), f"<annotation {text!r}>", "eval")
        namespace = {**globalns, "__compat_union": _union, "__compat_subscript": _subscript}
        return eval(code, namespace, localns)

    def get_type_hints(obj: type) -> dict[str, Any]:
        """``typing.get_type_hints`` for a class whose annotations are PEP 604 / 585 strings."""
        hints: dict[str, Any] = {}
        for base in reversed(obj.__mro__):
            module = sys.modules.get(base.__module__)
            globalns = dict(vars(module)) if module is not None else {}
            for name, ann in vars(base).get("__annotations__", {}).items():
                hints[name] = _evaluate(ann, globalns, dict(vars(base))) if isinstance(ann, str) else ann
        return hints
