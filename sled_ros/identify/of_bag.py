"""A bag identified: its stations' records read, the sled fitted to them (the rounds of
identify()), the result with where the bag is cut short, and the plot (no ROS).

    result = identify_bag('bags/run', 'config/nominal.yaml')      # what `sled identify --json` prints
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from ..model.units import ConfigError
from ..runs import PathLike


def identify_bag(bag: PathLike, config: PathLike | Mapping[str, Any], *, fit: Sequence[str] | None = None,
                 stations: Sequence[str] | None = None, workers: int | None = None, scheduler: str | None = None,
                 plot: PathLike | None = None, progress: Callable[..., None] | None = None,
                 rail_from_seed: bool = False, save: PathLike | None = None) -> dict[str, Any]:
    """sled_ros.api.identify: its parameters and result."""
    from ..analysis.recorded import read_station
    from ..bag import Bag
    from ..engine import check_engine
    from ..outputs import PLOT_SUFFIXES, check_output
    from ..runs import configuration
    from ..telemetry.topics import is_imu_topic, station_of
    from . import FIT_DEFAULT, identify as fit_records
    cfg = configuration(config)
    check_engine(workers, scheduler)
    if plot:
        check_output(plot, PLOT_SUFFIXES, 'plot')
    if save:
        check_output(save, ('.yaml', '.yml'), 'identified sled', fresh=True)
    recorded = Bag(bag)
    in_bag = sorted(station_of(t) for t, info in recorded.topics.items() if is_imu_topic(t) and info.count)
    if not in_bag:
        raise ConfigError(f'{bag}: no /sled/imu/<station> messages: nothing to identify the sled from')
    chosen = list(stations) if stations else in_bag
    missing = [s for s in chosen if s not in in_bag]
    if missing:
        raise ConfigError(f'{bag}: no station {", ".join(missing)} (it has {", ".join(in_bag)})')
    records = {name: read_station(bag, name) for name in chosen}
    result = fit_records(records, cfg, list(fit or FIT_DEFAULT), workers=workers, scheduler=scheduler,
                         progress=progress, rail_from_seed=rail_from_seed)
    out = {**result.as_dict(), 'cut_short': recorded.cut_short()}
    if save and out['fit']['explains']:
        out['saved'] = str(save_identified(save, config, cfg, out, bag))
    if plot:
        from ..analysis.plot import plot_identification
        from . import plot_data
        try:
            out['plot'] = str(plot_identification(plot_data(result), plot, f'{Path(bag).name}: identified'))
        except OSError as exc:  # a full disk, say: the fit is not lost with the plot
            out['plot_error'] = f'{plot}: cannot write the plot: {exc.strerror or exc}'
    return out


def save_identified(path: PathLike, nominal: PathLike | Mapping[str, Any], cfg: Mapping[str, Any],
                    result: Mapping[str, Any], bag: PathLike) -> Path:
    """The identified sled as a parameter file (parameter_files.identified_yaml): the nominal's
    with each fitted parameter at its estimate, its 95 % interval and the estimates'
    correlation beside it."""
    from ..model.parameter_files import identified_yaml
    from ..model.parameters import resolve
    from ..outputs import writing
    fitted = result['parameters']
    identified = resolve({**cfg, **{name: p['value'] for name, p in fitted.items()}})
    text = identified_yaml(None if isinstance(nominal, Mapping) else nominal, identified,
                           {name: tuple(p['ci95']) for name, p in fitted.items()}, str(bag),
                           result.get('correlation', ()))
    path = Path(path)
    with writing(path), path.open('x') as handle:  # (never over a file made meanwhile)
        handle.write(text)
    return path
