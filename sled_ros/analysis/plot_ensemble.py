"""The plots of an ensemble (`sled ensemble --plot`) and of a run judged against one (`sled
compare --plot`): exceedance curves, envelopes over time, the stations' bands over frequency."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .plot import mosaic, subplots, save


def _plot_environment(ax, station: str, env: Mapping, f: np.ndarray) -> None:
    """A station's environment over frequency: each axis' P2.5-P97.5 band, P50, MPE, P95/90."""
    for k, axis in enumerate(a for a in ('lateral', 'vertical') if a in env):
        colour, e = f'C{k}', {name: np.asarray(v) for name, v in env[axis].items()}
        ax.fill_between(f, e['p2_5'], e['p97_5'], color=colour, alpha=0.2, lw=0, label=f'{axis}: P2.5 to P97.5')
        ax.loglog(f, e['p50'], color=colour, lw=1.0, label=f'{axis}: P50')
        ax.loglog(f, e['mpe'], '--', color=colour, lw=1.4, label=f'{axis}: MPE (P95/50)')
        ax.loglog(f, e['p95_90'], ':', color=colour, lw=1.0, label=f'{axis}: P95/90')
        if 'envelope' in e:
            corners = env[f'{axis}_envelope']
            ax.loglog(corners['corners_hz'], corners['levels'], '-o', color='k' if k == 0 else 'dimgray', lw=1.0,
                      ms=3, label=f'{axis}: spec envelope')
    ax.set_xlabel('natural frequency [Hz]')
    ax.set_ylabel('peak absolute acceleration [m/s²]')
    ax.set_title(f'station {station}: shock response spectrum over the runs (Q 10)', fontsize=9)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=6, ncol=2)


def plot_ensemble(rows: Sequence[Mapping], envelopes: np.ndarray, forces: Sequence[str], bin_s: float,
                  path: str | Path, title: str, stations: Mapping[str, Mapping] | None = None,
                  frequencies_hz: Sequence[float] = ()) -> Path:
    """An ensemble's loads: above, for each force its peak's exceedance curve (the probability
    that a run's peak exceeds a force, against the force) with the 95 % interval of the
    quantile at each probability; below, one panel a force, its envelope over time (the median
    and the largest over the runs of each bin's largest |force|, shaded from the 5th to the
    95th percentile); last, with `stations` (the summary's environments), a panel a station on
    `sled srs`'s axes: the P2.5 to P97.5 band, P50, the MPE and P95/90, and a spec's envelope.
    `envelopes`: runs x forces x bins."""
    from .distribution import exceedance, quantile_interval
    finished = [i for i, r in enumerate(rows) if r['status'] == 'finished']
    columns = 2 if len(forces) > 1 else 1
    below = [[f'env{j}' if j < len(forces) else '.' for j in range(k, k + columns)]
             for k in range(0, len(forces), columns)]
    spectra = [[f'srs{i}'] * columns for i in range(len(stations or {}))]
    fig, axes = mosaic([['exc'] * columns, ['exc'] * columns, *below, *spectra],
                        figsize=(9, 4 + 2.2 * len(below) + 3.2 * len(spectra)), layout='constrained')
    for i, (station, env) in enumerate((stations or {}).items()):
        _plot_environment(axes[f'srs{i}'], station, env, np.asarray(frequencies_hz))
    ax_exc = axes['exc']
    for j, channel in enumerate(forces):
        colour, label = f'C{j}', channel.replace('_', ' ')
        x, p = exceedance([float(rows[i][f'{channel}.peak']) for i in finished])
        if len(x) == 0:
            continue
        ax_exc.step(x * 1e-3, p, where='post', color=colour, label=label)
        if np.ptp(x) > 0:
            probs = p[(p > 0) & (p < 1)]
            band = np.array([quantile_interval(x, 1 - q)['ci95'] for q in probs])
            ax_exc.fill_betweenx(probs, band[:, 0] * 1e-3, band[:, 1] * 1e-3, color=colour, alpha=0.15, lw=0,
                                 step='post')
        ax = axes[f'env{j}']
        env = envelopes[finished, j, :]
        t = (np.arange(env.shape[1]) + 0.5) * bin_s
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', RuntimeWarning)  # a bin past every run's end is NaN
            lo, mid, hi = np.nanpercentile(env, [5, 50, 95], axis=0)
            top = np.nanmax(env, axis=0)
        ax.fill_between(t, lo * 1e-3, hi * 1e-3, color=colour, alpha=0.25, lw=0, label='5th to 95th percentile')
        ax.plot(t, mid * 1e-3, color=colour, lw=1.2, label='median')
        ax.plot(t, top * 1e-3, color='k', lw=0.6, ls=':', label='largest')
        ax.set_title(f'{label}: largest |force| in each {bin_s:g} s', fontsize=9)
        ax.set_xlabel('time [s]')
        ax.set_ylabel('[kN]')
        ax.grid(alpha=0.3)
        if j == 0:
            ax.legend(fontsize=7, loc='upper left')
    _exceedance_axes(ax_exc, 'peak force over the run [kN]',
                     f'{title}: exceedance of the peak forces (shaded: 95 % interval of the quantile)')
    return save(fig, path)


def _exceedance_axes(ax, xlabel: str, title: str) -> None:
    """The labels, scale, grid and legend of a panel of exceedance curves."""
    ax.set_yscale('log')
    ax.set_xlabel(xlabel)
    ax.set_ylabel('probability a run exceeds it')
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, which='both')
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc='upper right')


def plot_compare(result: Mapping[str, Any], rows: Sequence[Mapping], spectra: Mapping[str, Any],
                 path: str | Path) -> Path:
    """A run against its ensemble: above, each channel's peak among the runs' (the exceedance
    curve, the run's peak a vertical line, red when outside P2.5 to P97.5); below, a panel a
    station and axis, the run's SRS over the ensemble's P2.5 to P97.5 band."""
    from .distribution import exceedance
    panels = [(s, a) for s, axes in result['stations'].items() for a in axes]
    fig, axes = subplots(1 + len(panels), 1, figsize=(9, 3.6 + 3.0 * len(panels)), layout='constrained')
    axes = np.atleast_1d(axes)
    ax = axes[0]
    for j, (channel, per) in enumerate(result['channels'].items()):
        if 'peak' not in per or not channel.endswith(('beam', 'vertical')):
            continue
        x, p = exceedance([float(r[f'{channel}.peak']) for r in rows])
        ax.step(x * 1e-3, p, where='post', color=f'C{j}', label=channel.replace('_', ' '))
        ax.axvline(per['peak']['value'] * 1e-3, color='red' if per['peak']['outside'] else f'C{j}', lw=1.5, ls='--')
    _exceedance_axes(ax, 'peak force over the run [kN] (dashed: this run; red: outside P2.5 to P97.5)',
                     f'{result["bag"]} against {result["runs"]} runs')
    f = np.asarray(spectra['frequencies_hz'])
    for ax, (station, axis) in zip(axes[1:], panels):
        band, judged = spectra['stations'][station][axis], result['stations'][station][axis]
        ax.fill_between(f, band['p2_5'], band['p97_5'], color='C0', alpha=0.25, lw=0, label='ensemble P2.5 to P97.5')
        ax.loglog(f, band['p50'], color='C0', lw=1.0, label='ensemble P50')
        ax.loglog(f, judged['maximax'], color='red' if judged['outside'] else 'k', lw=1.5, label='this run')
        ax.set_xlabel('natural frequency [Hz]')
        ax.set_ylabel('peak absolute acceleration [m/s²]')
        ax.set_title(f'station {station}, {axis}: {100 * judged["fraction_outside"]:.0f} % of the frequencies '
                     'outside the band', fontsize=9)
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=7)
    return save(fig, path)
