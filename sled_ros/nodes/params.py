"""sled_params: the sled's configuration as ROS parameters, changeable live.

Loads a parameter file (the parameter `config_file`, config/holloman_1961.yaml by default;
`--ros-args --params-file FILE` overrides on top of it, as for any node), declares every
parameter of sled_ros.model.parameters with a descriptor (unit, range), refuses invalid
values with a reason and changes nothing, and publishes the effective configuration as YAML
on /sled/config (latched) at start and after every change.
"""

from __future__ import annotations

from rcl_interfaces.msg import SetParametersResult
from std_msgs.msg import String

from .. import ros_env
from ..model.parameters import SPECS, ConfigError, check_consistency, names, normalize, spec_of, updated
from ..model.parameter_files import load_config, to_parameter_yaml
from ..model.urdf import robot_description
from ..telemetry import topics
from ..telemetry.topics import CONFIG
from . import spinner, wiring


class ParamsNode(wiring.SledNode):
    def __init__(self, **kwargs):
        super().__init__(topics.PARAMS, **kwargs)
        default_file = ros_env.config_file()
        path = self.declare_parameter(
            'config_file', str(default_file or ''),
            wiring.simple_descriptor(str, 'parameter file loaded at start (section sled_params); '
                                  '--params-file overrides apply on top', read_only=True)).value
        try:
            base = load_config(path) if path else load_config(default_file) if default_file else None
        except ConfigError as exc:
            raise ValueError(str(exc)) from None
        if base is None:
            from ..model.parameters import defaults
            base = defaults()
            self.get_logger().warning('config/holloman_1961.yaml not found: using the built-in reference values')
        self._cfg = dict(base)
        self._declaring = True
        self.add_on_set_parameters_callback(self._check)
        self.add_post_set_parameters_callback(self._applied)
        self._pub = wiring.publisher(self, CONFIG, cls=String)
        self._description = wiring.publisher(self, topics.ROBOT_DESCRIPTION, cls=String)
        self._described = ''
        for spec in SPECS:
            self.declare_parameter(spec.name, base[spec.name], wiring.descriptor(spec))
        self._declare_stations(base)  # the stations as given, by the file or an override
        self._declaring = False
        self._refuse_unknown_overrides()
        reasons = check_consistency(self._cfg)
        if reasons:
            raise ValueError(f'sled_params: inconsistent start-up parameters: {reasons[0]}')
        self.get_logger().info(f'configuration from {path or "built-in defaults"}; {len(names(self._cfg))} parameters')
        self._publish()

    def _refuse_unknown_overrides(self) -> None:
        """rcl ignores a --params-file or -p name that no node declares; here a dotted one (every
        sled parameter is dotted: a typo of one) is refused, naming the nearest known names, and
        another is warned about (it may be meant for another node, in a /** section)."""
        import difflib
        unknown = sorted(set(self._parameter_overrides) - set(self._parameters))
        typos = [name for name in unknown if '.' in name]
        if typos:
            known = names(self._cfg)
            hints = [f'{name!r}' + (f' (did you mean {close[0]!r}?)' if (close := difflib.get_close_matches(name, known, 1))
                                    else '') for name in typos]
            raise ValueError(f'{topics.PARAMS}: unknown parameter{"s" if len(typos) > 1 else ""} {", ".join(hints)} '
                             '(the parameters: docs/interface.md; ros2 param list /sled_params)')
        for name in unknown:
            self.get_logger().warning(f'{name!r} is not a parameter of {topics.PARAMS}: ignored')

    def _declare_stations(self, values) -> None:
        """Declare the coordinates of every listed station that has none yet (at start-up,
        and when instruments.stations names a new one), at `values`' place or the default."""
        for name in names(self._cfg)[len(SPECS):]:
            if not self.has_parameter(name):
                spec = spec_of(name)
                self.declare_parameter(name, values.get(name, spec.default), wiring.descriptor(spec))

    @property
    def config(self) -> dict:
        return dict(self._cfg)

    def _check(self, parameters) -> SetParametersResult:
        """Refuse, with a reason and changing nothing, any value that is invalid on its own
        or makes the configuration inconsistent."""
        changes = {p.name: p.value for p in parameters if spec_of(p.name)}  # not config_file, use_sim_time
        try:
            # while declaring, the others still have their old values: the whole is checked after
            updated(self._cfg, changes, whole=not self._declaring)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _applied(self, parameters) -> None:
        changed = False
        for param in parameters:
            if spec_of(param.name):
                self._cfg[param.name] = normalize(param.name, param.value)
                changed = True
        if changed and not self._declaring:
            if any(p.name == 'instruments.stations' for p in parameters):
                self._declaring = True  # one /sled/config for the whole change
                try:
                    self._declare_stations(self._cfg)
                finally:
                    self._declaring = False
            self._publish()

    def _publish(self) -> None:
        """/sled/config, and /robot_description whenever it changes (a station added or moved)."""
        self._pub.publish(String(data=to_parameter_yaml(self._cfg)))
        description = robot_description(self._cfg)
        if description != self._described:
            self._described = description
            self._description.publish(String(data=description))


def main(args=None):
    return spinner.run([ParamsNode], args)


if __name__ == '__main__':
    raise SystemExit(main())
