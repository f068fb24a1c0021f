"""Report plots of a run (as the 1961 paper's Fig. 11), of a sweep (its Figs. 15, 16, 20, 21), of
a shock response spectrum and of an identification."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import matplotlib
import numpy as np
from matplotlib.figure import Figure  # files only: no pyplot, no screen (pyplot's import alone costs 0.2 s)
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from ..model.profile import PHASE_NAMES
from ..model.units import MACHINE_ERRORS, ConfigError
from ..outputs import PLOT_SUFFIXES, check_output, writing
from .report import phases_from_accel
from .spectrum import spectrogram

PHASE_COLOURS = ('#fde0c5', '#ffffff', '#d7e8f7')  # accelerate, coast, brake


def _plain_log_labels(axis) -> None:
    """A log axis labelled in one style, plain numbers: each decade (1, 10, 100), and on an axis
    of under two decades also 2 and 5 of each (2, 5, 20, 50), never a label between them."""
    lo, hi = sorted(abs(v) for v in axis.get_view_interval())
    plain = FuncFormatter(lambda v, _: f'{v:g}')
    axis.set_major_locator(LogLocator(base=10))
    axis.set_major_formatter(plain)
    if lo > 0 and np.log10(hi / lo) < 2:
        axis.set_minor_locator(LogLocator(base=10, subs=(2.0, 5.0)))
        axis.set_minor_formatter(plain)
    else:
        axis.set_minor_locator(LogLocator(base=10, subs=np.arange(2, 10)))
        axis.set_minor_formatter(NullFormatter())


def subplots(*grid, figsize, layout=None, **kw):
    """(figure, axes) as pyplot.subplots makes them, on a Figure of its own (not pyplot's)."""
    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(*grid, **kw)


def mosaic(mosaic, *, figsize, layout=None, **kw):
    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplot_mosaic(mosaic, **kw)


def save(fig, path: str | Path) -> Path:
    """Write the figure to `path` (PNG) and close it. Only the file asked for is made: its folder
    must exist (ConfigError, as for any write that fails). Log axes are labelled 1, 10, 100, ...
    as plain numbers, without mathtext: its first use costs a plot 0.4 s (the labels are Unicode
    for the same reason)."""
    path = Path(path)
    for ax in fig.axes:
        for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
            if scale == 'log':
                _plain_log_labels(axis)
    existed = path.exists()
    try:
        check_output(path, PLOT_SUFFIXES, 'plot')
        with writing(path):
            # zlib level 1: 0.1 s less a run's plot than the default 6, for a file 8 % larger
            fig.savefig(path, dpi=110, **({'pil_kwargs': {'compress_level': 1}} if path.suffix.lower() == '.png' else {}))
    except OSError as exc:
        if not existed:
            path.unlink(missing_ok=True)  # no half-written plot left behind
        if exc.errno in MACHINE_ERRORS:
            raise  # the machine, not the input: status 1 (docs/interface.md, exit statuses)
        raise ConfigError(f'{path}: cannot write the plot: {exc.strerror or exc}') from None
    return path


# Fig. 11, top to bottom: (telemetry key, label, unit, scale from SI)
LATERAL_TRACES = [
    ('front_beam.position', 'front beam end y', 'mm', 1e3),
    ('rear_beam.position', 'rear beam end y', 'mm', 1e3),
    ('y', 'c.g. y', 'mm', 1e3),
    ('psi', 'yaw ψ', 'mrad', 1e3),
    ('y_rate', 'lateral velocity dy/dt', 'mm/s', 1e3),
    ('psi_rate', 'yaw rate dψ/dt', 'mrad/s', 1e3),
    ('rear_beam.effort', 'rear beam force S', 'kN', 1e-3),
    ('front_beam.effort', 'front beam force S', 'kN', 1e-3),
]
# a run of both models: the lateral traces and the vertical motion's loads
BOTH_TRACES = LATERAL_TRACES + [
    ('theta', 'pitch θ', 'mrad', 1e3),
    ('front_vertical.effort', 'front vertical contact force', 'kN', 1e-3),
    ('rear_vertical.effort', 'rear vertical contact force', 'kN', 1e-3),
]
VERTICAL_TRACES = [
    ('z', 'body z', 'mm', 1e3),
    ('theta', 'pitch θ', 'mrad', 1e3),
    ('front_vertical.position', 'front slipper to rail', 'um', 1e6),
    ('rear_vertical.position', 'rear slipper to rail', 'um', 1e6),
    ('front_vertical.effort', 'front contact force', 'N', 1.0),
    ('rear_vertical.effort', 'rear contact force', 'N', 1.0),
]


def _shade_phases(axes, t: np.ndarray, phase: np.ndarray, label_axis) -> None:
    edges = np.concatenate(([0], np.nonzero(np.diff(phase))[0] + 1, [len(phase)]))
    for start, stop in zip(edges[:-1], edges[1:]):
        code = int(phase[start])
        for ax in axes:
            ax.axvspan(t[start], t[stop - 1], color=PHASE_COLOURS[code], zorder=0, lw=0)
        label_axis.text((t[start] + t[stop - 1]) / 2, 1.02, PHASE_NAMES[code], transform=label_axis.get_xaxis_transform(),
                        ha='center', va='bottom', fontsize=9)


def plot_run(run, report: Mapping, path: str | Path, traces: Sequence | None = None,
             spectrogram_key: str | None = None) -> Path:
    """The run's traces against time, the phases shaded, and a spectrogram underneath."""
    tel = run.telemetry
    if traces is None:
        lateral, vertical = 'front_beam.effort' in tel, 'front_vertical.effort' in tel
        traces = BOTH_TRACES if lateral and vertical else LATERAL_TRACES if lateral else VERTICAL_TRACES
        spectrogram_key = 'front_beam.effort' if lateral else 'front_vertical.effort'
    traces = [tr for tr in traces if tr[0] in tel]
    t = tel['t']
    phase = phases_from_accel(np.nan_to_num(tel.get('accel', np.zeros(len(t)))))
    stations = report.get('stations') or {}
    rows = len(traces) + 1 + bool(stations)  # the SRS of the stations last, on axes of their own
    fig, axes = subplots(rows, 1, figsize=(11, 1.35 * len(traces) + 3.2 + 3.4 * bool(stations)),
                             gridspec_kw={'height_ratios': [1] * len(traces) + [2.2] + [3.0] * bool(stations)})
    if stations:
        _plot_station_spectra(axes[-1], stations)
        axes = axes[:-1]
    for ax in axes[1:]:
        ax.sharex(axes[0])
    for ax in axes[:-2]:  # the last trace and the spectrogram carry the time axis' labels
        ax.tick_params(labelbottom=False)
    axes[-2].set_xlabel('time [s]', fontsize=8)
    for ax, (key, label, unit, scale) in zip(axes, traces):
        ax.plot(t, tel[key] * scale, lw=0.5, color='k')
        ax.set_ylabel(f'{label}\n[{unit}]', fontsize=8, rotation=0, ha='right', va='center')
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3, lw=0.5)
    _shade_phases(axes[:-1], t, phase, axes[0])
    freqs, times, power = spectrogram(tel[spectrogram_key], run.rate_hz, int(run.rate_hz), int(0.25 * run.rate_hz))
    band = freqs <= 60.0
    level = 10 * np.log10(power[band] + 1e-12)
    top = float(level.max())
    mesh = axes[-1].pcolormesh(times + t[0], freqs[band], level, shading='auto', cmap='viridis',
                               vmin=top - 60.0, vmax=top)  # 60 dB of range: the sled at rest stays dark
    axes[-1].set_ylabel(f'{spectrogram_key.split(".")[0].replace("_", " ")} force\nspectrogram [Hz]', fontsize=8,
                        rotation=0, ha='right', va='center')
    # the colour bar in an inset, so that every time axis keeps the same width
    # each bin the power of a sinusoid at its frequency (amplitude² / 2): decibels re 1 N²
    fig.colorbar(mesh, cax=axes[-1].inset_axes([1.01, 0.0, 0.015, 1.0]), label='power [dB re 1 N²]')
    axes[-1].set_xlabel('time [s]')
    axes[-1].set_xlim(t[0], t[-1])
    front = report['channels'].get('front_beam') or report['channels'].get('front_vertical') or {}
    fig.suptitle(f'{Path(str(run.path)).name}: model {run.model}, {run.rate_hz:g} Hz'
                 + (f'; front dominant {front["dominant_hz"]:.2f} Hz, peak {front["peak"] / 1e3:.2f} kN' if front else ''),
                 fontsize=11)
    fig.subplots_adjust(left=0.2, right=0.9, top=0.94, bottom=0.06, hspace=0.45 if stations else 0.12)
    return save(fig, path)


def _plot_station_spectra(ax, stations: Mapping[str, Mapping]) -> None:
    """Each station's maximax SRS, lateral (solid) and vertical (dashed), log-log."""
    for i, (name, srs) in enumerate(stations.items()):
        for axis, style in (('lateral', '-'), ('vertical', '--')):
            if axis not in srs:  # (a run without that model's motion)
                continue
            ax.loglog(srs[axis]['frequencies_hz'], srs[axis]['maximax'], style, color=f'C{i}', lw=1.2,
                      label=f'{name}, {axis}')
    ax.set_xlabel('natural frequency [Hz]')
    ax.set_ylabel(f'maximax SRS, Q {next(iter(stations.values()))["q"]:g}\n[m/s²]', fontsize=8, rotation=0,
                  ha='right', va='center')
    ax.grid(True, which='both', alpha=0.3, lw=0.5)
    ax.legend(fontsize=7, ncol=2)


REPLICATE = 'rail.seed'  # an axis of repetitions (other rails), never a curve of its own


def _with_unit(name: str) -> str:
    """A parameter's name with its unit, for an axis label."""
    from ..model.parameters import spec_of
    spec = spec_of(name)
    return f'{name} [{spec.unit}]' if spec is not None and spec.unit else name


def plot_sweep(rows: Sequence[Mapping], axes_names: Sequence[str], path: str | Path) -> list[Path]:
    """Peak beam forces and dominant frequency against each varied parameter, one curve per
    value of another varied parameter (the paper's Figs. 15/16 against play, 20/21 against
    stiffness). Each point is the mean over the axes not shown (the rail seeds of
    `sled sweep --seeds`, say), their range a shaded band. One PNG per varied parameter:
    <path stem>_<parameter>.png."""
    path = Path(path)
    written = []
    ok = [r for r in rows if r.get('status') == 'finished']
    shown = [n for n in axes_names if n != REPLICATE] or list(axes_names)
    for name in shown:
        others = [n for n in shown if n != name]
        group_key = others[0] if others else None
        hidden = [n for n in axes_names if n not in (name, group_key)]
        groups: dict = {}
        for row in ok:
            groups.setdefault(row[group_key] if group_key else None, []).append(row)
        fig, (ax_force, ax_freq) = subplots(2, 1, figsize=(8, 7.5), sharex=True, layout='constrained')
        ordered = sorted(groups.items(), key=lambda kv: (kv[0] is None, kv[0]))
        # one axis: each beam its own colour; grouped: a colour per value of the other
        # parameter (a colour bar, not a legend of every value), the beams told by line style
        cmap = matplotlib.colormaps['viridis']
        values = [v for v, _ in ordered]
        span = (min(values), max(values)) if group_key else (0.0, 1.0)
        norm = matplotlib.colors.Normalize(*span) if span[1] > span[0] else matplotlib.colors.Normalize(span[0] - 1, span[0] + 1)
        for value, members in ordered:
            x, mean, low, high = _over_rest(members, name)
            colours = ([cmap(0.9 * norm(value))] * 2) if group_key else ['C0', 'C1']
            curves = [(ax_force, f'{channel}.peak', 1e-3, style, colour, channel.replace('_', ' '))
                      for (channel, style), colour in zip((('front_beam', '-'), ('rear_beam', '--')), colours)]
            frequency = 'front_beam.dominant_hz' if 'front_beam.dominant_hz' in mean else 'front_vertical.dominant_hz'
            curves.append((ax_freq, frequency, 1.0, '-', colours[0], None))
            for ax, key, scale, style, colour, curve_label in curves:
                if key in mean:
                    ax.plot(x, mean[key] * scale, style, marker='o', ms=3, color=colour,
                            label=curve_label if value == ordered[0][0] and not group_key else None)
                    if np.any(high[key] > low[key]):
                        ax.fill_between(x, low[key] * scale, high[key] * scale, color=colour, alpha=0.15, lw=0)
        ax_force.set_ylabel('peak beam force [kN]')
        ax_freq.set_ylabel('dominant frequency [Hz]\n(front beam, coast phase)')
        ax_freq.set_xlabel(_with_unit(name))
        for ax in (ax_force, ax_freq):
            ax.grid(alpha=0.3)
        if group_key:  # the colour is the other parameter's: the beams' legend in black, by line style
            from matplotlib.lines import Line2D
            ax_force.legend(handles=[Line2D([], [], color='k', ls=style, marker='o', ms=3, label=label)
                                     for style, label in (('-', 'front beam'), ('--', 'rear beam'))],
                            fontsize=7, loc='best', handlelength=4)  # long enough to show the dashes
        elif ax_force.get_legend_handles_labels()[0]:
            ax_force.legend(fontsize=7, loc='best', handlelength=4)
        if group_key:
            bar = fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), ax=(ax_force, ax_freq), shrink=0.6)
            bar.set_label(_with_unit(group_key), fontsize=8)
        title = f'{len(ok)} runs: peak forces and dominant frequency against {name}'
        if hidden and len(ok) > len({(r[name], r[group_key] if group_key else None) for r in ok}):
            title += f'\nmean over {", ".join(hidden)}; shaded: their range'
        ax_force.set_title(title, fontsize=10)
        out = path.with_name(f'{path.stem}_{name}.png')
        written.append(save(fig, out))
    return written


def _over_rest(members: Sequence[Mapping], name: str):
    """The values of `name` (sorted), and per numeric column the mean, minimum and maximum
    over the rows that share each value, of their finite entries (a run without a coast
    phase has no frequency)."""
    by_value: dict = {}
    for m in members:
        by_value.setdefault(m[name], []).append(m)
    x = sorted(by_value)
    keys = [k for k, v in members[0].items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    mean, low, high = ({k: np.full(len(x), np.nan) for k in keys} for _ in range(3))
    for i, value in enumerate(x):
        for k in keys:
            column = np.array([float(row[k]) for row in by_value[value]])
            column = column[np.isfinite(column)]
            if column.size:
                mean[k][i], low[k][i], high[k][i] = column.mean(), column.min(), column.max()
    return np.array(x, dtype=float), mean, low, high


def plot_srs(spectra: Mapping[str, object], path: str | Path, title: str) -> Path:
    """Shock response spectra, log-log as test engineers read them: for each label its
    maximax (solid) and, dotted, its positive and negative sides. spectra: label -> Spectrum."""
    fig, ax = subplots(figsize=(8, 5))
    for i, (label, spectrum) in enumerate(spectra.items()):
        color = f'C{i}'
        ax.loglog(spectrum.frequencies_hz, spectrum.maximax, color=color, lw=1.8, label=f'{label}: maximax')
        ax.loglog(spectrum.frequencies_hz, spectrum.positive, ':', color=color, lw=1.0, label=f'{label}: positive')
        ax.loglog(spectrum.frequencies_hz, spectrum.negative, '--', color=color, lw=0.8, label=f'{label}: negative')
    ax.set_xlabel('natural frequency [Hz]')
    ax.set_ylabel('peak absolute acceleration [m/s²]')
    ax.set_title(title, fontsize=10)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path)


def plot_tripartite(spectra: Mapping[str, object], path: str | Path, title: str) -> Path:
    """Pseudo-velocity SRS on tripartite paper: PV [m/s] against f [Hz], log-log, with the
    lines of constant peak relative displacement (PV / 2 pi f) and acceleration (PV 2 pi f)."""
    fig, ax = subplots(figsize=(7, 6))
    f_lo = min(float(s.frequencies_hz.min()) for s in spectra.values())
    f_hi = max(float(s.frequencies_hz.max()) for s in spectra.values())
    pv = np.concatenate([s.pseudo_velocity for s in spectra.values()])
    pv = pv[pv > 0]
    v_lo, v_hi = (pv.min() / 3, pv.max() * 3) if len(pv) else (1e-3, 1.0)
    f = np.geomspace(f_lo, f_hi, 50)
    for decade in range(-8, 6):  # constant displacement 10^d m (rising) and acceleration 10^d m/s² (falling)
        value = 10.0**decade
        for line, colour, label in ((value * 2 * np.pi * f, '#aaaaaa', _length(value)),
                                    (value / (2 * np.pi * f), '#cccccc', f'{value:g} m/s²')):
            ax.loglog(f, line, color=colour, lw=0.6, zorder=0)
            inside = np.nonzero((line >= v_lo) & (line <= v_hi))[0]
            if len(inside) and f[inside[-1]] > 1.3 * f_lo:  # the value, where the line leaves the plot
                k = inside[-1]
                ax.text(f[k], line[k], label, color='#777777', fontsize=6, ha='right', va='bottom', zorder=1)
    for i, (label, spectrum) in enumerate(spectra.items()):
        ax.loglog(spectrum.frequencies_hz, spectrum.pseudo_velocity, color=f'C{i}', lw=1.8, label=label)
    ax.set_xlim(f_lo, f_hi)
    ax.set_ylim(v_lo, v_hi)
    ax.set_xlabel('natural frequency [Hz]')
    ax.set_ylabel('pseudo-velocity [m/s]')
    ax.set_title(title + '\ngrey: constant peak displacement (rising) and acceleration (falling), per decade',
                 fontsize=9)
    ax.grid(True, which='major', alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save(fig, path)


def _length(metres: float) -> str:
    """A length as a test engineer writes it: 1 µm, 10 mm, 1 m."""
    for unit, scale in (('m', 1.0), ('mm', 1e-3), ('µm', 1e-6), ('nm', 1e-9)):
        if metres >= scale:
            return f'{metres / scale:g} {unit}'
    return f'{metres:g} m'


def plot_identification(data: Mapping, path: str | Path, title: str = 'identification') -> Path:
    """Each station's measured and identified lateral acceleration over the fitted stretch, the
    residual's spectrum, and the cost over play against stiffness around the estimate (the
    data of sled_ros.identify.plot_data)."""
    stations = data['stations']
    fig, axes = subplots(len(stations) + 2, 1, figsize=(10, 3 + 2.4 * (len(stations) + 2)))
    t = data['t']
    for i, name in enumerate(stations):
        ax = axes[i]
        ax.plot(t, data['measured'][:, i], '.', ms=2, color='0.4', label='measured')
        ax.plot(t, data['predicted'][:, i], '-', lw=0.8, color='C3', label='identified model')
        ax.set_ylabel(f'{name}\nlateral [m/s²]')
        ax.set_xlabel('time [s] (the fitted windows)')
        ax.legend(loc='upper right', fontsize=8)
    residual = data['measured'] - data['predicted']
    from scipy import signal
    f, psd = signal.welch(residual, fs=data['rate_hz'], nperseg=min(256, len(residual)), axis=0)
    ax = axes[len(stations)]
    for i, name in enumerate(stations):
        ax.semilogy(f, psd[:, i], label=name)
    ax.set_xlabel('frequency [Hz]')
    ax.set_ylabel('residual PSD\n[(m/s²)²/Hz]')
    ax.legend(fontsize=8)
    ax = axes[-1]
    cost = np.asarray(data['cost'])
    if np.isfinite(cost).any():
        shown = ax.contourf(data['stiffness_factors'], data['play_factors'], np.log10(cost), levels=20, cmap='viridis')
        fig.colorbar(shown, ax=ax, label='log10 of the cost, ½ Σ residual² [(m/s²)²]')
        ax.plot([1.0], [1.0], 'r+', ms=12, mew=2, label='the estimate')
        ax.legend(fontsize=8, loc='upper right')
    ax.set_xlabel('stiffnesses / estimate')
    ax.set_ylabel('plays / estimate')
    fig.suptitle(title)
    fig.tight_layout()
    return save(fig, path)
