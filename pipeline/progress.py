"""Progress display for long steps (rich), silenced by ``--quiet``."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


#: the bar on screen (one at a time: rich shows a single live display), as
#: ``(describe, description)``; a bar opened inside it relabels it instead
_ACTIVE: list = []


@contextlib.contextmanager
def progress_bar(description: str, total: int | None, quiet: bool = False) -> Iterator:
    """Context manager yielding an ``advance(n=1)`` callable.

    A bar opened while another is on screen does not draw a second one (rich cannot
    show two live displays): it shows its description on the outer bar until it
    closes, and its ``advance`` does nothing, since the outer bar counts the work
    (the fit's bar counts every batch of simulations, whatever stage runs them).

    Parameters
    ----------
    description : str
        Shown beside the bar.
    total : int or None
        Number of steps, or None when unknown.
    quiet : bool
        When True nothing is printed.
    """
    if quiet:
        yield lambda n=1: None
        return
    if _ACTIVE:
        describe, outer = _ACTIVE[-1]
        describe(description)
        try:
            yield lambda n=1: None
        finally:
            describe(outer)
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    console = Console(file=sys.stderr)
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=False,
    ) as prog:
        task = prog.add_task(description, total=total)
        _ACTIVE.append((lambda text: prog.update(task, description=text), description))
        try:
            yield lambda n=1: prog.advance(task, n)
        finally:
            _ACTIVE.pop()


def track(
    items: Iterable[T], description: str, total: int | None = None, quiet: bool = False
) -> Iterator[T]:
    """Iterate over ``items`` with a progress bar (none when ``quiet``)."""
    if total is None:
        try:
            total = len(items)  # type: ignore[arg-type]
        except TypeError:
            total = None
    with progress_bar(description, total, quiet) as advance:
        for item in items:
            yield item
            advance()
