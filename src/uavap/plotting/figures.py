"""Figure objects and files: the matplotlib backend, new figures, formats, atomic saving.

The only module of :mod:`uavap.plotting` that imports ``matplotlib.pyplot`` directly: it
chooses the Agg backend first when there is no display, and the other modules take ``plt``
from here.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import matplotlib

if not os.environ.get("DISPLAY") and "MPLBACKEND" not in os.environ:
    matplotlib.use("Agg")

import matplotlib.pyplot as plt
from matplotlib.backend_bases import FigureCanvasBase

from uavap.errors import FileFormatError
from uavap.io.atomic import atomic_path
from uavap.result import Result

#: Figure formats matplotlib writes (by file suffix).
_FORMATS = frozenset(FigureCanvasBase.get_supported_filetypes())


def _as_results(results: Result | Sequence[Result]) -> list[Result]:
    items = [results] if isinstance(results, Result) else list(results)
    if not items:
        raise ValueError("plot_trajectory needs at least one result")
    return items


def settle_layout(figure: Any) -> None:
    """Run the layout engine to its fixed point before a figure is saved.

    Constrained layout with fixed-aspect maps needs a second pass: after a single draw a
    label can sit a few pixels off the figure.
    """
    if figure.get_layout_engine() is not None:
        figure.canvas.draw()


def figure_format(path: str | os.PathLike[str]) -> str:
    """The figure format of ``path`` by its suffix (``png`` without one), if matplotlib has it.

    Raises
    ------
    FileFormatError
        For a suffix matplotlib cannot write (the message lists the ones it can).
    """
    suffix = os.path.splitext(os.fspath(path))[1].lstrip(".").lower() or "png"
    if suffix not in _FORMATS:
        raise FileFormatError(f"{os.fspath(path)}: cannot write a figure of type {suffix!r}; "
                              f"use one of {', '.join(sorted(_FORMATS))}")
    return suffix


def animation_format(path: str | os.PathLike[str]) -> str:
    """The animation format of ``path`` by its suffix, if Pillow writes animations of it.

    Raises
    ------
    FileFormatError
        For a suffix Pillow cannot write as an animation (``.gif``, ``.webp``, ``.png``
        can).
    """
    from PIL import Image

    suffix = os.path.splitext(os.fspath(path))[1].lower()
    registered = Image.registered_extensions()
    usable = sorted(ext for ext, fmt in registered.items() if fmt in Image.SAVE_ALL
                    and ext in (".gif", ".webp", ".png", ".apng"))
    if suffix not in usable:
        raise FileFormatError(f"{os.fspath(path)}: cannot write an animation of type "
                              f"{suffix or 'without a suffix'!r}; use {', '.join(usable)}")
    return registered[suffix]


def save_figure(figure: Any, path: str | os.PathLike[str], *, dpi: int = 130) -> None:
    """Save ``figure`` atomically (temporary file + rename); the format follows the suffix.

    The layout is settled first (:func:`settle_layout`), so what is saved is what the
    figure tests check.
    """
    suffix = figure_format(path)
    settle_layout(figure)
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format=suffix, dpi=dpi)


def close(figure: Any) -> None:
    """Release a figure's memory."""
    plt.close(figure)


def new_figure(
    rows: int = 1, cols: int = 1, *, figsize: tuple[float, float] | None = None
) -> tuple[Any, Any]:
    """A new figure with a ``rows`` x ``cols`` grid of axes (constrained layout).

    Returns
    -------
    figure, axes
        One Axes when ``rows == cols == 1``, else an array of them (as ``plt.subplots``);
        no axes (None) when ``rows`` or ``cols`` is 0, for ``figure.subfigures``.
    """
    if rows == 0 or cols == 0:
        return plt.figure(figsize=figsize, layout="constrained"), None
    return plt.subplots(rows, cols, figsize=figsize, layout="constrained", squeeze=True)
