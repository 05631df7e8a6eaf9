"""Keep the figures plot functions would save, open for a test to read their artists."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pvtpp.bench.plots as plots


@contextmanager
def captured_figures(monkeypatch: Any, *modules: Any) -> Iterator[list[Any]]:
    """Each module's ``save(fig, path)`` keeps the figure instead of writing it; closed after."""
    figs: list[Any] = []

    def keep(fig: Any, path: Any) -> Any:
        figs.append(fig)
        return path

    for module in (plots, *modules):
        monkeypatch.setattr(module, "save", keep)
    try:
        yield figs
    finally:
        for fig in figs:
            plots.pyplot().close(fig)
