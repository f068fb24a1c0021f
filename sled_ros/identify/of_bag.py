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
                 rail_from_seed: bool = False) -> dict[str, Any]:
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
    if plot:
        from ..analysis.plot import plot_identification
        from . import plot_data
        try:
            out['plot'] = str(plot_identification(plot_data(result), plot, f'{Path(bag).name}: identified'))
        except OSError as exc:  # a full disk, say: the fit is not lost with the plot
            out['plot_error'] = f'{plot}: cannot write the plot: {exc.strerror or exc}'
    return out
