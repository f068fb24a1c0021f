"""The library behind every `sled` command (no ROS): run, modes, analyze, srs, sweep, identify.

    import sled_ros
    result = sled_ros.run('config/holloman_1961.yaml', out='bags/ref')
    report = sled_ros.analyze('bags/ref')

Each function takes what the command's options say, in SI units, and returns what its
`--json` prints; bad input raises `ConfigError` (a configuration or an argument that cannot
be used) or `BagError` (a bag that cannot be read or written), each naming what was wrong.
`sled_ros.cli` is argument parsing and printing around these.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from .model.channels import MAX_RATE_HZ
from .model.units import ConfigError
from .engine import check_engine
from .outputs import PLOT_SUFFIXES, check_output
from .runs import configuration, simulator_settings

PathLike = str | Path
MAX_THRUST_N = 1e10  # |T*| at most: a 1000-t sled at 1000 g


def run(config: PathLike | Mapping[str, Any], out: PathLike | None = None, *, model: str | None = None,
        rate_hz: float | None = None, overrides: Mapping[str, Any] | None = None, storage: str = 'mcap',
        compress: bool = False) -> dict[str, Any]:
    """A whole run without DDS, straight into a rosbag2 bag with the simulator's topics.

    Parameters
    ----------
    config : path or mapping
        A ROS parameter file (section ``sled_params``; its ``sled_simulator`` section gives
        the model and rate), or a configuration mapping.
    out : path, optional
        The bag folder to create; it must not exist. Default ``bags/<config>_<date-time>``.
    model : {'lateral', 'vertical', 'both'}, optional
        Default: the file's, else 'both'.
    rate_hz : float, optional
        Sample rate [Hz]. Default: the file's, else 1000.
    overrides : mapping, optional
        Parameters set on top of the file's.
    storage : {'mcap', 'sqlite3'}
    compress : bool
        zstd-compressed mcap chunks.

    Returns
    -------
    dict
        ``bag``, ``storage``, ``model``, ``rate_hz`` [Hz], ``samples``, ``messages``, ``sim_s``
        and ``wall_s`` [s], ``realtime_factor``, ``integration_wall_s`` [s] (integrating and
        serializing, without the bag), ``status`` ('finished' or 'diverged'), ``reason`` and
        ``channels`` ({channel: {dominant_hz [Hz], peak, rms}}, forces in N, angles in rad),
        ``gaps`` (each sample topic's missing samples: telemetry faults' dropouts; as a
        recorder's, sled_ros.telemetry.completeness).
    """
    from .runs import run_to_bag
    return run_to_bag(config, out, model=model, rate_hz=rate_hz, overrides=overrides, storage=storage,
                      compress=compress)


def modes(config: PathLike | Mapping[str, Any], speed: float | None = None, thrust: float | None = None,
          overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The linearized lateral modes and stability at a speed and thrust, and the vertical modes.

    Parameters
    ----------
    config : path or mapping
        A ROS parameter file (section ``sled_params``) or a configuration mapping.
    speed : float, optional
        U [m/s], from 0 to the fastest a profile may reach (3000). Default: ``profile.u_max``.
    thrust : float, optional
        The thrust surplus T* [N], within +-MAX_THRUST_N. Default: the drag at that speed (coasting).
    overrides : mapping, optional

    Returns
    -------
    dict
        ``lateral``: ``speed`` [m/s], ``thrust`` [N], ``stable``, ``reason``, ``coefficients``
        (A4 .. A0), ``hurwitz``, ``modes`` ([{frequency_hz [Hz], damping_per_s [1/s]}] by
        descending frequency) and ``rigid_body_hz``; ``vertical``: ``modes`` ([{frequency_hz,
        shape (z_b [m], theta_b [rad], z_w1, z_w2 [m], unit norm), damped_frequency_hz,
        damping_ratio}] by ascending frequency).
    """
    from .analysis.linear import coast_thrust, lateral_analysis, rigid_body_frequencies
    from .analysis.modal import vertical_modes

    from .model.parameters import spec_of
    cfg = configuration(config, overrides)
    speed = cfg['profile.u_max'] if speed is None else speed
    fastest = spec_of('profile.u_max').high  # what a sled's profile may reach
    if not (math.isfinite(speed) and 0 <= speed <= fastest):
        raise ConfigError(f'speed must be from 0 to {fastest:g} m/s, not {speed:g}')
    if thrust is not None and not (math.isfinite(thrust) and abs(thrust) <= MAX_THRUST_N):
        raise ConfigError(f'thrust must be a number within +-{MAX_THRUST_N:g} N, not {thrust:g}')
    thrust = coast_thrust(cfg, speed) if thrust is None else thrust
    lat = lateral_analysis(cfg, speed, thrust)
    return {
        'lateral': {'speed': speed, 'thrust': thrust, 'stable': lat.stable, 'reason': lat.reason,
                    'coefficients': dict(zip(('A4', 'A3', 'A2', 'A1', 'A0'), lat.coefficients)),
                    'hurwitz': lat.hurwitz,
                    'modes': [{'frequency_hz': m.frequency_hz, 'damping_per_s': m.damping_per_s} for m in lat.modes],
                    'rigid_body_hz': list(rigid_body_frequencies(cfg))},
        'vertical': {'modes': [{'frequency_hz': m.frequency_hz, 'shape': list(m.shape),
                                'damped_frequency_hz': m.damped_frequency_hz, 'damping_ratio': m.damping_ratio}
                               for m in vertical_modes(cfg)]},
    }


def analyze(bag: PathLike, plot: PathLike | None = None, ensemble: int = 0,
            workers: int | None = None) -> dict[str, Any]:
    """Frequencies, peak and RMS forces and the stations' SRS of a recorded run, and how far it
    can be trusted.

    Parameters
    ----------
    bag : path
        A bag folder from `run` or the recorder; a cut-short one is read as far as it goes.
    plot : path, optional
        A PNG to draw the run into (as Fig. 11 of the 1961 paper).
    ensemble : int
        Runs of an ensemble of the bag's configuration (sled_ros.ensembles) to set its peaks
        beside (0: only the one the bag holds, from `sled demo`, if any).
    workers : int, optional
        Processes for the ensemble (default: every core).

    Returns
    -------
    dict
        The report of `sled_ros.analysis.report.analyze`, with ``predictability`` (the bag's,
        else computed from its configuration: `method` says which), ``ensemble`` where there is
        one (sled_ros.ensembles.summarize, and ``seed``) and ``plot`` (the PNG's path).
    """
    import json

    from .analysis.recorded import read_run
    from .analysis.report import analyze as analyze_run
    from .telemetry.topics import ENSEMBLE_KEY, PREDICTABILITY_KEY

    if not 0 <= ensemble:
        raise ConfigError(f'ensemble {ensemble}: must be 0 or more runs')
    if plot:
        check_output(plot, PLOT_SUFFIXES, 'plot')
    recorded = read_run(bag)
    report = analyze_run(recorded)
    custom = recorded.custom_data
    if PREDICTABILITY_KEY in custom:
        report['predictability'] = json.loads(custom[PREDICTABILITY_KEY])
    else:  # an older bag, or one cut short: the twin pair of its configuration
        from .model.predictability import predictability
        found = predictability(recorded.config, recorded.model, recorded.rate_hz).as_dict()
        found['method'] += ', from the bag\'s configuration'
        report['predictability'] = found
    if ensemble:
        from .ensembles import distribution
        report['ensemble'] = distribution(recorded.config, ensemble, recorded.model, recorded.rate_hz, workers=workers)
    elif ENSEMBLE_KEY in custom:
        report['ensemble'] = json.loads(custom[ENSEMBLE_KEY])
    if plot:
        from .analysis.plot import plot_run
        report['plot'] = str(plot_run(recorded, report, plot))
    return report


def srs(bag: PathLike, station: str, axis: str = 'lateral', q: float = 10.0, fmin: float = 5.0,
        fmax: float | None = None, per_octave: int = 12, plot: PathLike | None = None, keep_static: bool = False,
        pseudo_velocity: bool = False) -> dict[str, Any]:
    """The absolute-acceleration shock response spectrum of a station's recorded acceleration.

    Parameters
    ----------
    bag : path
    station : str
        The station (``/sled/imu/<station>`` in the bag).
    axis : {'along', 'lateral', 'vertical'}
    q : float
        Quality factor of the oscillators, more than 0.5.
    fmin, fmax : float
        Lowest and highest natural frequency [Hz]; fmax defaults to a fifth of the sample
        rate and must stay below half of it.
    per_octave : int
        Natural frequencies per octave, 1 to 96 (sled_ros.analysis.station_srs.MAX_PER_OCTAVE).
    plot : path, optional
        A log-log PNG of the spectrum (a tripartite one of the pseudo-velocity with
        `pseudo_velocity`).
    keep_static : bool
        Count the record's first level (gravity, the steady acceleration it starts in) as
        part of the response (sled_ros.analysis.srs: its conventions).
    pseudo_velocity : bool
        Add ``pseudo_velocity`` [m/s], maximax / (2 pi fn).

    Returns
    -------
    dict
        ``station``, ``axis``, ``q``, ``samples``, ``rate_hz`` [Hz], ``keep_static``,
        ``frequencies_hz`` [Hz], ``maximax``, ``positive``, ``negative`` [m/s^2] (and
        ``pseudo_velocity``, ``plot``).
    """
    from .analysis.station_srs import station_srs
    return station_srs(bag, station, axis, q, fmin, fmax, per_octave, plot, keep_static, pseudo_velocity)


def sweep(config: PathLike | Mapping[str, Any], axes: Sequence[str], out: PathLike | None = None, *,
          fix: Mapping[str, Any] | None = None, seeds: int | None = None, model: str | None = None,
          rate_hz: float | None = None, workers: int | None = None, scheduler: str | None = None,
          resume: bool = False, plot: bool = True,
          on_start: Callable[[int, int, Path], None] | None = None,
          progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """A grid of runs to a CSV (rows in case order, written as cases finish) and plots.

    Parameters
    ----------
    config : path or mapping
    axes : sequence of str
        ``NAME=START:STOP:COUNT`` or ``NAME=V1,V2,...`` (NAME may list parameters that take
        the same value, comma-separated); the last axis varies fastest.
    out : path, optional
        The CSV. Default ``sweeps/<config>_<date-time>.csv``; ``<out>.sweep.json`` beside it
        records the sweep for `resume`.
    fix : mapping, optional
        Parameters held at other values than the file's.
    seeds : int, optional
        Every case on this many rails (rail.seed, rail.seed + 1, ...).
    model, rate_hz
        As for `run`.
    workers : int, optional
        Processes on this machine (default: every core).
    scheduler : str, optional
        A Dask scheduler's address (``tcp://HOST:PORT``): run the cases there instead.
    resume : bool
        Continue the interrupted sweep in `out`; its finished cases are not run again.
    plot : bool
        Draw the sweep's plots beside the CSV.
    on_start : callable, optional
        ``on_start(first, total, csv)`` before the first case: `first` cases are in the CSV already.
    progress : callable, optional
        ``progress(done, total)`` as cases finish.

    Returns
    -------
    dict
        ``csv`` (path), ``cases``, ``first`` (cases found in the CSV), ``rows`` (read back),
        ``failed`` (rows whose status is not 'finished'), ``seconds``, ``plots`` (paths).
        `KeyboardInterrupt` and `sled_ros.engine.EngineError` leave the CSV resumable.
    """
    from .grids import run_sweep
    return run_sweep(config, axes, out, fix=fix, seeds=seeds, model=model, rate_hz=rate_hz, workers=workers,
                     scheduler=scheduler, resume=resume, plot=plot, on_start=on_start, progress=progress)


def import_recording(source: PathLike, out: PathLike, *, map_path: PathLike | None = None,
                     config: PathLike | None = None, fmt: str | None = None, t0_s: float | None = None,
                     resample_hz: float | None = None, compress: bool = False,
                     skip_bad_packets: bool = False) -> dict[str, Any]:
    """A measured recording (CSV, HDF5, TDMS, Chapter 10) as a bag of /sled/imu/<station>
    topics: sled_ros.exchange.bags.import_recording (its parameters and result)."""
    from .exchange.bags import import_recording as run_import
    if resample_hz is not None and not (math.isfinite(resample_hz) and 0 < resample_hz <= MAX_RATE_HZ):
        raise ConfigError(f'--resample {resample_hz!r}: a rate above 0 and at most {MAX_RATE_HZ:g} Hz')
    return run_import(source, out, map_path=map_path, config=config, fmt=fmt, t0_s=t0_s, resample_hz=resample_hz,
                      compress=compress, skip_bad_packets=skip_bad_packets)


def export_bag(bag: PathLike, out: PathLike, *, topics: Sequence[str] | None = None,
               fmt: str | None = None) -> dict[str, Any]:
    """A bag's stations, odometry and slipper forces as CSV, HDF5, TDMS or Chapter 10:
    sled_ros.exchange.bags.export_bag (its parameters and result)."""
    from .exchange.bags import export_bag as run_export
    return run_export(bag, out, topics, fmt)


def identify(bag: PathLike, config: PathLike | Mapping[str, Any], *, fit: Sequence[str] | None = None,
             stations: Sequence[str] | None = None, workers: int | None = None, scheduler: str | None = None,
             plot: PathLike | None = None, progress: Callable[..., None] | None = None,
             rail_from_seed: bool = False) -> dict[str, Any]:
    """Slipper play and beam stiffness (or other `fit` parameters) from a run's accelerometers.

    Parameters
    ----------
    bag : path
        A bag with /sled/imu/<station> messages; nothing else in it is read (a track's run has
        nothing else).
    config : path or mapping
        The nominal parameter file: speed profile, geometry, rails, wind, station positions,
        sensor filter, and the fitted parameters' starting values.
    fit : sequence of str, optional
        Parameters to fit (default slipper.play_inner, slipper.play_outer,
        slipper.front.stiffness, slipper.rear.stiffness).
    stations : sequence of str, optional
        The stations to fit to (default: every station in the bag).
    workers, scheduler
        As for `sweep`: the fit's starts run on this machine's processes or a Dask cluster.
    plot : path, optional
        A PNG: measured and identified accelerations, the residual's spectrum, the cost around
        the estimate. Its folder is checked first; a write that fails on the machine (a full
        disk) leaves the result whole, with ``plot_error`` saying why.
    progress : callable, optional
        ``progress(done, total, round, rounds)`` as fits finish, round by round
        (sled_ros.identify.identify).
    rail_from_seed : bool
        The run's rails are the nominal file's generated ones (`rail.seed`): a run of this
        emulator from the same file. Otherwise a generated rail is not taken for the track's
        and the fit is on straight rails (a surveyed `rail.file` is always used).

    Returns
    -------
    dict
        ``{"parameters": {NAME: {"value", "ci95": [LO, HI], "nominal", "unit"}}, "fit":
        {"nrmse", "seconds", "evaluations", "windows_s"}, "warnings": [...], "cut_short"}``, SI
        units (``cut_short``: where a bag that ends before its run ends, else None).
    """
    from .identify.of_bag import identify_bag
    return identify_bag(bag, config, fit=fit, stations=stations, workers=workers, scheduler=scheduler, plot=plot,
                        progress=progress, rail_from_seed=rail_from_seed)


def ensemble(config: PathLike | Mapping[str, Any], n: int, out: PathLike | None = None, *, seed: int | None = None,
             vary: Sequence[str] = (), model: str | None = None, rate_hz: float | None = None,
             overrides: Mapping[str, Any] | None = None, workers: int | None = None, scheduler: str | None = None,
             resume: bool = False, until_p95: float | None = None, plot: PathLike | None = None,
             on_start: Callable[[int, int, Path], None] | None = None,
             progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """N runs of one configuration, each perturbed in what is uncertain (sled_ros.ensembles), and
    their loads as distributions.

    Parameters
    ----------
    config : path or mapping
        As for `run`; its ``ensemble.*`` parameters set the default perturbation.
    n : int
        Runs, 1 to ensemble.MAX_RUNS (with `until_p95`, the most runs).
    out : path, optional
        The ensemble's folder, which must not exist (but with `resume`). Default
        ``ensembles/<config>_<date-time>``.
    seed : int, optional
        The perturbations' seed. Default: ``ensemble.seed``.
    vary : sequence of str
        ``NAME=normal:MEAN:SD``, ``NAME=uniform:LO:HI``, ``NAME=lognormal:MEDIAN:SIGMA``: number
        parameters drawn as well (replacing the default model's draw of the same name).
    model, rate_hz, overrides
        As for `run`.
    workers, scheduler
        As for `sweep`.
    resume : bool
        Continue the interrupted ensemble in `out`.
    until_p95 : float, optional
        Stop once every channel's peak p95 has its 95 % interval within +-until_p95 (a
        fraction, 0.05 for 5 %) of it, or at `n` runs: rounds of runs, the first of
        ensemble.FIRST_ROUND, each next as many as the widest interval still needs.
    plot : path, optional
        A PNG: exceedance curves of the peak forces and the envelope of each force over time.
    on_start : callable, optional
        ``on_start(first, total, folder)`` before the first run.
    progress : callable, optional
        ``progress(done, total)`` as runs finish (`total` the current round's end).

    Returns
    -------
    dict
        ``dir``, ``csv``, ``summary`` (paths), ``runs``, ``first`` (runs found already done),
        ``finished``, ``failed``, ``seed``, ``model``, ``rate_hz``, ``perturbation`` (what was
        drawn), ``seconds``, ``channels`` (sled_ros.ensembles.summarize), ``p95_within``,
        ``plot``. KeyboardInterrupt and sled_ros.engine.EngineError leave the folder resumable.
    """
    from .ensembles import run_ensemble
    return run_ensemble(config, n, out, seed=seed, vary=vary, model=model, rate_hz=rate_hz, overrides=overrides, workers=workers,
                        scheduler=scheduler, resume=resume, until_p95=until_p95, plot=plot, on_start=on_start,
                        progress=progress)
