"""A recorded run analysed as `sled analyze` reports it: the report of its bag, its
predictability, an ensemble of its configuration beside it, the plot. No ROS; above the
ensembles, whose distribution it may run."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .model.units import ConfigError
from .outputs import PLOT_SUFFIXES, check_output


def analyze_bag(bag: str | Path, plot: str | Path | None = None, ensemble: int = 0,
                workers: int | None = None) -> dict[str, Any]:
    """`sled_ros.analyze` (its parameters and result)."""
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
