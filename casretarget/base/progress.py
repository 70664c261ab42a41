"""Progress of long steps (input, build, solver iterations, simulation, FPCA motions).

Library code reports through :func:`stage` and :func:`advance`; nothing is shown unless a
reporter is installed, which the CLI does on an interactive terminal (:func:`show`: a rich
display on stderr, so stdout keeps the one-line summaries). Tests and batch workers run
without one: each call is then a global lookup. Stages nest (a run's solve inside an FPCA
motion): nested stages are shown while they run and removed when they end, so an FPCA run
shows one line per top-level stage, not one per motion and step.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from typing import Any, Protocol


class Reporter(Protocol):
    """What :func:`stage` and :func:`advance` drive (the rich display, or a test's recorder)."""

    def start(self, name: str, total: int | None, nested: bool) -> Any: ...

    def advance(self, handle: Any, info: str) -> None: ...

    def finish(self, handle: Any, nested: bool) -> None: ...


_REPORTER: Reporter | None = None
_OPEN: list[Any] = []  # handles of the stages running now, outermost first


@contextlib.contextmanager
def stage(name: str, total: int | None = None) -> Iterator[None]:
    """A named step of a run (``total``: its count of :func:`advance` calls, if known)."""
    rep = _REPORTER
    if rep is None:
        yield
        return
    nested = bool(_OPEN)
    handle = rep.start(name, total, nested)
    _OPEN.append(handle)
    try:
        yield
    finally:
        _OPEN.pop()
        rep.finish(handle, nested)


def advance(info: str = "") -> None:
    """One unit of the innermost running stage done (e.g. a solver iteration), with a note."""
    rep = _REPORTER
    if rep is not None and _OPEN:
        rep.advance(_OPEN[-1], info)


def active() -> bool:
    """Whether a reporter is installed (solvers then add their iteration callback)."""
    return _REPORTER is not None


@contextlib.contextmanager
def reporting(reporter: Reporter) -> Iterator[None]:
    """Install ``reporter`` for the block (the previous one is restored after)."""
    global _REPORTER
    previous, _REPORTER = _REPORTER, reporter
    try:
        yield
    finally:
        _REPORTER = previous


class RichReporter:
    """A rich progress display on stderr: description, bar, count, elapsed time, note."""

    def __init__(self) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        self.progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("{task.fields[info]}"),
            console=Console(stderr=True),
        )

    def start(self, name: str, total: int | None, nested: bool) -> Any:
        return self.progress.add_task(("  " if nested else "") + name, total=total, info="")

    def advance(self, handle: Any, info: str) -> None:
        self.progress.update(handle, advance=1, info=info)

    def finish(self, handle: Any, nested: bool) -> None:
        if nested:
            self.progress.remove_task(handle)
            return
        task = next(t for t in self.progress.tasks if t.id == handle)
        self.progress.update(handle, total=task.total or max(task.completed, 1))
        self.progress.update(handle, completed=task.total, info="done")
        self.progress.stop_task(handle)


@contextlib.contextmanager
def show(enabled: bool | None = None) -> Iterator[None]:
    """Show progress on stderr for the block (default: when stderr is a terminal)."""
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled or _REPORTER is not None:
        yield
        return
    rich = RichReporter()
    with rich.progress, reporting(rich):
        yield
