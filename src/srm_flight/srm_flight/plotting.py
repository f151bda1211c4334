"""What the flight commands share: figures (``srm fly compare``, ``srm fly dispersion``), warnings
on stderr, the ``--elevation`` list.

Figures are PNG files at 110 dpi, cut to their content, with the project's axis style
(light grid); matplotlib is imported on first use with the non-interactive Agg backend.
This module never imports rclpy.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from srm_flight.rocket import Rocket, load_rocket
from srm_flight.trajectory import check_elevation

__all__ = ['finish_axes', 'parse_elevations', 'pyplot', 'report_warnings', 'rocket_for', 'save_figure']

#: Resolution of the flight figures, dots per inch.
DPI = 110


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def finish_axes(
    ax: Any,
    *,
    xlabel: str | None = None,
    ylabel: str | None = None,
    title: str | None = None,
    legend: bool = True,
    grid: bool = True,
    legend_size: float | None = None,
) -> None:
    """Labels, title, light grid and legend of one axes (None: left as it is)."""
    if xlabel is not None:
        ax.set_xlabel(xlabel)
    if ylabel is not None:
        ax.set_ylabel(ylabel)
    if grid:
        ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(**({'fontsize': legend_size} if legend_size else {}))
    if title is not None:
        ax.set_title(title)


def save_figure(fig: Any, path: Path) -> Path:
    """Write ``fig`` to ``path`` (PNG, :data:`DPI`, tight) and close it; returns ``path``."""
    fig.savefig(path, dpi=DPI, bbox_inches='tight')
    pyplot().close(fig)
    return path


def report_warnings(caught: list[warnings.WarningMessage], prog: str) -> None:
    """Each distinct recorded warning once on stderr as ``PROG: warning: TEXT``."""
    seen = set()
    for w in caught:
        text = str(w.message)
        if text not in seen:
            seen.add(text)
            print(f'{prog}: warning: {text}', file=sys.stderr)


def parse_elevations(text: str, parser: argparse.ArgumentParser) -> list[float]:
    """``--elevation 45,20`` as floats, deg (a usage error for other text or none at all)."""
    try:
        els = [float(e) for e in text.split(',') if e.strip()]
    except ValueError:
        parser.error(f'--elevation {text!r}: expected comma-separated numbers')
    if not els:
        parser.error(f'--elevation {text!r}: give at least one elevation, deg')
    return els


def rocket_for(elevations: Sequence[float], rocket: str) -> Rocket:
    """The rocket file ``rocket``, after checking each ``--elevation`` is in (0, 90) deg.

    Raises
    ------
    FlightError
        An elevation outside (0, 90) deg (named ``--elevation``), or a bad rocket file.
    """
    for el in elevations:
        check_elevation(el, name='--elevation')
    return load_rocket(rocket)
