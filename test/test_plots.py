"""The plots as a test engineer reads them: each figure drawn at its saved size and its text
read back (labels, legends, tick labels and where they fall)."""

import numpy as np
import pytest

from helpers import REFERENCE_BAG, SHORT, config_file
from sled_ros.analysis import plot


@pytest.fixture
def figures(monkeypatch):
    """The figures the plots save, kept open (drawn: savefig drew them) to be read."""
    kept, save = [], plot.save
    monkeypatch.setattr(plot, 'save', lambda fig, path: kept.append(fig) or save(fig, path))
    yield kept
    for fig in kept:
        fig.clf()


@pytest.fixture(scope='module')
def both_run(tmp_path_factory):
    """The short run of both models, read back, and its report."""
    from sled_ros import api
    from sled_ros.analysis.recorded import read_run
    from sled_ros.analysis.report import analyze
    tmp = tmp_path_factory.mktemp('both')
    api.run(config_file(tmp, SHORT), tmp / 'run', model='both', rate_hz=400.0)
    run = read_run(tmp / 'run')
    return run, analyze(run)


def labels(fig) -> list[str]:
    return [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()]


def test_a_run_of_both_models_plots_its_vertical_loads_and_pitch(both_run, figures, tmp_path):
    plot.plot_run(*both_run, tmp_path / 'run.png')
    shown = ' '.join(labels(figures[0]))
    assert 'pitch' in shown and 'front vertical' in shown and 'rear vertical' in shown


def test_no_trace_label_names_its_beam_twice(both_run, figures, tmp_path):
    plot.plot_run(*both_run, tmp_path / 'run.png')
    twice = [label for label in labels(figures[0]) if label.count('front') > 1 or label.count('rear') > 1]
    assert twice == []


def test_the_traces_time_axis_is_labelled_above_the_spectrogram(both_run, figures, tmp_path):
    plot.plot_run(*both_run, tmp_path / 'run.png')
    traces = [ax for ax in figures[0].axes if ax.get_ylabel().endswith(']') and 'spectrogram' not in ax.get_ylabel()
              and 'SRS' not in ax.get_ylabel()]
    assert traces[-1].get_xlabel() == 'time [s]'


def test_the_spectrograms_decibels_say_their_reference(both_run, figures, tmp_path):
    plot.plot_run(*both_run, tmp_path / 'run.png')
    every = [inner for ax in figures[0].axes for inner in (ax, *ax.child_axes)]  # (the colour bar is an inset)
    bars = [ax.get_ylabel() for ax in every if 'dB' in ax.get_ylabel()]
    assert bars == ['power [dB re 1 N²]']


def visible_tick_labels(axis):
    lo, hi = sorted(axis.get_view_interval())
    ticks = axis.get_major_ticks() + axis.get_minor_ticks()
    return [t.label1 for t in ticks if t.label1.get_visible() and t.label1.get_text() and lo <= t.get_loc() <= hi]


@pytest.fixture
def srs_from_2_hz(figures, tmp_path):
    from sled_ros import api
    api.srs(REFERENCE_BAG, 'payload', fmin=2.0, plot=tmp_path / 'srs.png')
    return figures[0].axes[0]


def test_srs_tick_labels_are_plain_numbers(srs_from_2_hz):
    texts = [label.get_text() for axis in (srs_from_2_hz.xaxis, srs_from_2_hz.yaxis)
             for label in visible_tick_labels(axis)]
    assert texts and [t for t in texts if not t.replace('.', '').replace('-', '').isdigit()] == []


def test_srs_tick_labels_do_not_overlap(srs_from_2_hz):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    renderer = FigureCanvasAgg(srs_from_2_hz.figure).get_renderer()
    boxes = sorted((label.get_window_extent(renderer) for label in visible_tick_labels(srs_from_2_hz.xaxis)),
                   key=lambda box: box.x0)
    assert all(a.x1 <= b.x0 for a, b in zip(boxes, boxes[1:]))


def test_the_tripartite_lines_carry_their_values(figures, tmp_path):
    from sled_ros import api
    api.srs(REFERENCE_BAG, 'payload', pseudo_velocity=True, plot=tmp_path / 'pv.png')
    texts = [t.get_text() for t in figures[0].axes[0].texts]
    assert any(t.endswith(' m/s²') for t in texts) and any(t.endswith(('mm', 'µm', ' m')) for t in texts)


def test_a_grouped_sweeps_legend_tells_the_beams_apart_by_line_style_in_black(figures, tmp_path):
    rows = [{'status': 'finished', 'slipper.play_inner': p, 'slipper.front.stiffness': k, 'front_beam.peak': 1e3 * p * k,
             'rear_beam.peak': 2e3 * p * k, 'front_beam.dominant_hz': 10.0 + k * 1e-6}
            for p in (1e-4, 5e-4, 1e-3) for k in (1e6, 2e6)]
    plot.plot_sweep(rows, ['slipper.play_inner', 'slipper.front.stiffness'], tmp_path / 's.csv')
    handles = figures[0].axes[0].get_legend().legend_handles
    assert {h.get_color() for h in handles} == {'k'}
    assert len({h.get_linestyle() for h in handles}) == 2


@pytest.fixture
def identification(figures, tmp_path):
    t = np.arange(200) / 500.0
    measured = np.column_stack([np.sin(40 * t), np.cos(40 * t)])
    data = {'t': t, 'stations': ['nose', 'payload'], 'measured': measured, 'predicted': measured * 0.99,
            'rate_hz': 500.0, 'play_factors': np.linspace(0.8, 1.2, 5), 'stiffness_factors': np.linspace(0.8, 1.2, 5),
            'cost': np.add.outer(np.linspace(-1, 1, 5) ** 2, np.linspace(-1, 1, 5) ** 2) + 1.0}
    plot.plot_identification(data, tmp_path / 'fit.png')
    return figures[0]


def test_every_stations_panel_of_an_identification_has_its_time_axis(identification):
    stations = [ax for ax in identification.axes if 'lateral' in ax.get_ylabel()]
    assert len(stations) == 2 and all(ax.get_xlabel().startswith('time [s]') for ax in stations)


def test_the_estimates_marker_is_in_a_legend(identification):
    cost = [ax for ax in identification.axes if ax.get_ylabel() == 'plays / estimate'][0]
    assert [t.get_text() for t in cost.get_legend().get_texts()] == ['the estimate']
