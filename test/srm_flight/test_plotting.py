"""What the flight commands share: the figure style and saving, warnings on stderr, --elevation."""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import pytest

from srm_flight.plotting import finish_axes, parse_elevations, pyplot, report_warnings, save_figure


def test_figure_is_saved_as_png_and_closed(tmp_path: Path):
    plt = pyplot()
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 2], label='a line')
    finish_axes(ax, xlabel='t [s]', ylabel='x [m]', title='T')
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_title()) == ('t [s]', 'x [m]', 'T')
    assert ax.get_legend() is not None
    path = save_figure(fig, tmp_path / 'f.png')
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert fig.number not in plt.get_fignums()


def test_finish_axes_leaves_what_it_is_not_given():
    fig, ax = pyplot().subplots()
    ax.set_xlabel('kept')
    finish_axes(ax, legend=False, grid=False, title=None)
    assert ax.get_xlabel() == 'kept' and ax.get_legend() is None and ax.get_title() == ''
    pyplot().close(fig)


def test_each_warning_once_on_stderr(capsys):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        for _ in range(3):
            warnings.warn('thrust gap bridged', stacklevel=1)
        warnings.warn('no burnout', stacklevel=1)
    report_warnings(caught, 'srm fly')
    assert capsys.readouterr().err.splitlines() == [
        'srm fly: warning: thrust gap bridged',
        'srm fly: warning: no burnout',
    ]


def test_elevation_list(capsys):
    parser = argparse.ArgumentParser(prog='srm fly compare')
    assert parse_elevations('45, 20,', parser) == [45.0, 20.0]
    with pytest.raises(SystemExit, match='2'):
        parse_elevations('45,high', parser)
    assert "--elevation '45,high': expected comma-separated numbers" in capsys.readouterr().err
    with pytest.raises(SystemExit, match='2'):
        parse_elevations(' , ', parser)
    assert "--elevation ' , ': give at least one elevation, deg" in capsys.readouterr().err
