"""The library behind every `sled` command (no ROS): a signature, a docstring and one call each.

Each function takes what the command's options say, in SI units, and returns what its
`--json` prints (docs/interface.md); bad input raises `ConfigError` or `BagError`, naming what
was wrong. The bodies live in their rooms (README, Layout); `sled_ros.cli` prints around these.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from .analysis.srs_conventions import FMIN_HZ, PER_OCTAVE, Q
from .runs import configuration

PathLike = str | Path
Config = PathLike | Mapping[str, Any]
OnStart = Callable[[int, int, Path], None] | None  # on_start(first, total, where)
Progress = Callable[[int, int], None] | None  # progress(done, total)


def run(config: Config, out: PathLike | None = None, *, model: str | None = None, rate_hz: float | None = None,
        overrides: Mapping[str, Any] | None = None, storage: str = 'mcap', compress: bool = False) -> dict[str, Any]:
    """A whole run without DDS, straight into a rosbag2 bag with the simulator's topics.

    Parameters
    ----------
    config : path or mapping
        A ROS parameter file (``sled_params``; ``sled_simulator``: model, rate) or a mapping.
    out : path, optional
        The bag folder to create (never an existing one). Default ``bags/<config>_<date-time>``.
    model, rate_hz : {'lateral', 'vertical', 'both'}, float, optional
        The model and sample rate [Hz]. Defaults: the file's, else 'both' and 1000.
    overrides : mapping, optional
        Parameters set on top of the file's.
    storage, compress : {'mcap', 'sqlite3'}, bool

    Returns
    -------
    dict
        What `sled run --json` prints (docs/interface.md).
    """
    from .runs import run_to_bag
    return run_to_bag(config, out, model=model, rate_hz=rate_hz, overrides=overrides, storage=storage,
                      compress=compress)


def modes(config: Config, speed: float | None = None, thrust: float | None = None,
          overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The linearized lateral modes and stability at a speed and thrust, and the vertical modes.

    Parameters
    ----------
    config, overrides : path or mapping, mapping
        As for `run`.
    speed, thrust : float, optional
        U [m/s], 0 to 3000 (the fastest a profile may reach), default ``profile.u_max``; the
        thrust surplus T* [N], within +-1e10, default the drag at that speed (coasting).

    Returns
    -------
    dict
        What `sled modes --json` prints (docs/interface.md).
    """
    from .analysis.modes_report import modes_report
    return modes_report(configuration(config, overrides), speed, thrust)


def analyze(bag: PathLike, plot: PathLike | None = None, ensemble: int = 0,
            workers: int | None = None) -> dict[str, Any]:
    """Frequencies, peak and RMS forces, the stations' SRS and the predictability of a recorded run.

    Parameters
    ----------
    bag : path
        A bag folder from `run` or the recorder; a cut-short one is read as far as it goes.
    plot : path, optional
        A PNG, PDF or SVG to draw the run into (as Fig. 11 of the 1961 paper).
    ensemble, workers : int
        Runs of an ensemble of its configuration to set its peaks beside (0: the bag's, if any),
        on this many processes (default: every core).

    Returns
    -------
    dict
        What `sled analyze --json` prints (docs/interface.md).
    """
    from .analyses import analyze_bag
    return analyze_bag(bag, plot, ensemble, workers)


def compare(bag: PathLike, ensemble: PathLike | None = None, *, config: Config | None = None, n: int | None = None,
            seed: int | None = None, plot: PathLike | None = None, workers: int | None = None) -> dict[str, Any]:
    """A recorded run judged against an ensemble's prediction: inside its 95 % range or not.

    Parameters
    ----------
    bag, ensemble : path, path or None
        A bag with stations (from `run`, the recorder or `import_recording`); an ensemble's
        folder (`ensemble`'s `out`, made with its spectra).
    config, n, seed, workers, plot : optional
        Instead: a configuration whose ensemble of `n` runs is made there and then; a plot.

    Returns
    -------
    dict
        What `sled compare --json` prints (docs/interface.md).
    """
    from .analyses import compare_bag
    return compare_bag(bag, ensemble, config, n, seed, plot, workers)


def srs(bag: PathLike, station: str, axis: str = 'lateral', q: float = Q, fmin: float = FMIN_HZ,
        fmax: float | None = None, per_octave: int = PER_OCTAVE, plot: PathLike | None = None, keep_static: bool = False,
        pseudo_velocity: bool = False) -> dict[str, Any]:
    """The absolute-acceleration shock response spectrum of a station's recorded acceleration.

    Parameters
    ----------
    bag, station, axis : path, str, {'along', 'lateral', 'vertical'}
        The station's ``/sled/imu/<station>`` in the bag, and its axis.
    q, fmin, fmax, per_octave : float, float, float, int
        The oscillators' quality factor (above 0.5); lowest and highest natural frequency [Hz],
        fmax below half the sample rate (default a fifth); frequencies an octave, 1 to 96.
    plot, keep_static, pseudo_velocity : path or None, bool, bool
        A log-log plot of the spectrum (tripartite with `pseudo_velocity`); count the record's
        first level in the response; add ``pseudo_velocity`` [m/s].

    Returns
    -------
    dict
        What `sled srs --json` prints (docs/interface.md).
    """
    from .analysis.station_srs import station_srs
    return station_srs(bag, station, axis, q, fmin, fmax, per_octave, plot, keep_static, pseudo_velocity)


def sweep(config: Config, axes: Sequence[str], out: PathLike | None = None, *, fix: Mapping[str, Any] | None = None,
          seeds: int | None = None, model: str | None = None, rate_hz: float | None = None,
          workers: int | None = None, scheduler: str | None = None, resume: bool = False, plot: bool = True,
          on_start: OnStart = None, progress: Progress = None) -> dict[str, Any]:
    """A grid of runs to a CSV (rows in case order, written as cases finish) and plots.

    Parameters
    ----------
    config : path or mapping
    axes : sequence of str
        ``NAME=START:STOP:COUNT`` or ``NAME=V1,V2,...``; the last varies fastest.
    out : path, optional
        The CSV (default ``sweeps/<config>_<date-time>.csv``); ``<out>.sweep.json`` beside it.
    fix, model, rate_hz, seeds : optional
        Parameters held at other values than the file's; as for `run`; every case on `seeds`
        rails (rail.seed, rail.seed + 1, ...).
    workers, scheduler, resume, plot : int, str, bool, bool
        Processes on this machine (default: every core), or a Dask scheduler (``tcp://HOST:PORT``);
        continue the interrupted sweep in `out`; draw its plots beside the CSV.
    on_start, progress : callable, optional
        ``on_start(first, total, csv)`` before the first case (`first` are in the CSV already);
        ``progress(done, total)`` as cases finish.

    Returns
    -------
    dict
        ``csv``, ``cases``, ``first``, ``rows``, ``failed``, ``seconds``, ``plots``.
    """
    from .grids import run_sweep
    return run_sweep(config, axes, out, fix=fix, seeds=seeds, model=model, rate_hz=rate_hz, workers=workers,
                     scheduler=scheduler, resume=resume, plot=plot, on_start=on_start, progress=progress)


def ensemble(config: Config, n: int, out: PathLike | None = None, *, seed: int | None = None, vary: Sequence[str] = (),
             model: str | None = None, rate_hz: float | None = None, overrides: Mapping[str, Any] | None = None,
             workers: int | None = None, scheduler: str | None = None, resume: bool = False,
             until_p95: float | None = None, plot: PathLike | None = None, spectra: bool = True,
             spec_margin_db: float | None = None, on_start: OnStart = None, progress: Progress = None) -> dict[str, Any]:
    """N runs of one configuration, each perturbed in what is uncertain: loads and environments.

    Parameters
    ----------
    config : path or mapping
        As for `run`; its ``ensemble.*`` parameters set the default perturbation.
    n, until_p95 : int, float, optional
        Runs, 1 to ensembles.MAX_RUNS; with `until_p95`, the most runs: stop once every
        channel's peak p95 is known within +-until_p95 (a fraction).
    out : path, optional
        The folder to create (default ``ensembles/<config>_<date-time>``).
    seed, model, rate_hz, overrides : optional
        The perturbations' seed (default ``ensemble.seed``); as for `run`.
    vary : sequence of str
        Also drawn: ``NAME=normal:MEAN:SD``, ``uniform:LO:HI`` or ``lognormal:MEDIAN:SIGMA``.
    workers, scheduler, resume, on_start, progress
        As for `sweep` (`on_start` gets the folder).
    plot : path, optional
        Exceedance curves of the peak forces, each force's envelope over time, the stations' bands.
    spectra, spec_margin_db : bool, float
        Each station's SRS in every run (`sled srs`'s defaults), and their environments; with a
        margin [dB], a test specification: the MPE plus it, and its straight-line envelope.

    Returns
    -------
    dict
        What `sled ensemble --json` prints (docs/interface.md).
    """
    from .ensembles import run_ensemble
    return run_ensemble(config, n, out, seed=seed, vary=vary, model=model, rate_hz=rate_hz, overrides=overrides,
                        workers=workers, scheduler=scheduler, resume=resume, until_p95=until_p95, plot=plot,
                        spectra=spectra, spec_margin_db=spec_margin_db, on_start=on_start, progress=progress)


def identify(bag: PathLike, config: Config, *, fit: Sequence[str] | None = None,
             stations: Sequence[str] | None = None, workers: int | None = None, scheduler: str | None = None,
             plot: PathLike | None = None, progress: Callable[..., None] | None = None,
             rail_from_seed: bool = False, save: PathLike | None = None) -> dict[str, Any]:
    """Slipper play and beam stiffness (or other `fit` parameters) from a run's accelerometers.

    Parameters
    ----------
    bag, config : path, path or mapping
        A bag with /sled/imu/<station> messages (nothing else in it is read); the nominal
        parameter file (and the fitted parameters' starting values).
    fit, stations : sequence of str, optional
        Default: the plays and the beams' stiffness (identify.windows.FIT_DEFAULT); every station.
    workers, scheduler, progress
        As for `sweep`; ``progress(done, total, round, rounds)`` as fits finish.
    plot : path, optional
        Measured and identified accelerations, residual spectrum, cost (a failed write: ``plot_error``).
    rail_from_seed, save : bool, path
        The run's rails are the nominal file's generated ones (else straight, or ``rail.file``);
        a YAML file to create: the nominal with the estimates and intervals, for every command.

    Returns
    -------
    dict
        What `sled identify --json` prints (docs/interface.md).
    """
    from .identify.of_bag import identify_bag
    return identify_bag(bag, config, fit=fit, stations=stations, workers=workers, scheduler=scheduler, plot=plot,
                        progress=progress, rail_from_seed=rail_from_seed, save=save)


def import_recording(source: PathLike, out: PathLike, *, map_path: PathLike | None = None,
                     config: PathLike | None = None, fmt: str | None = None, t0_s: float | None = None,
                     resample_hz: float | None = None, compress: bool = False,
                     skip_bad_packets: bool = False) -> dict[str, Any]:
    """A measured recording (CSV, HDF5, TDMS, Chapter 10) as a bag of /sled/imu/<station>
    topics: sled_ros.exchange.bags.import_recording (its parameters and result)."""
    from .exchange.bags import import_recording as run_import
    return run_import(source, out, map_path=map_path, config=config, fmt=fmt, t0_s=t0_s, resample_hz=resample_hz,
                      compress=compress, skip_bad_packets=skip_bad_packets)


def export_bag(bag: PathLike, out: PathLike, *, topics: Sequence[str] | None = None,
               fmt: str | None = None) -> dict[str, Any]:
    """A bag's stations, odometry and slipper forces as CSV, HDF5, TDMS or Chapter 10:
    sled_ros.exchange.bags.export_bag (its parameters and result)."""
    from .exchange.bags import export_bag as run_export
    return run_export(bag, out, topics, fmt)
