"""ConfigFollower: a node's copy of the sled configuration, kept in step with sled_params.

The whole configuration comes from /sled/config (latched), each change after it from
/parameter_events; the simulator and the analyzer follow sled_params this way. Events before
the first /sled/config are not followed: a starting sled_params declares its parameters one
event at a time and publishes the whole only then, so a node that took the first events for
it would run a configuration half the file's and half the defaults.
"""

from __future__ import annotations

from typing import Callable, Sequence

from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

from ..model.parameters import ConfigError, defaults, spec_of
from ..model.parameter_files import from_parameter_yaml
from ..telemetry import topics
from .wiring import subscription


def parameter_changes(event, node_names: Sequence[str]) -> dict:
    """{name: value} of the new and changed parameters in a ParameterEvent, if it comes from
    one of `node_names` (fully qualified)."""
    if event.node not in node_names:
        return {}
    return {p.name: parameter_value_to_python(p.value) for p in (*event.new_parameters, *event.changed_parameters)}


def qualified(name: str, namespace: str = '/') -> str:
    """A node name made absolute in `namespace`."""
    return name if name.startswith('/') else (namespace.rstrip('/') + '/' + name)


class ConfigFollower:
    """Follows sled_params for a node: the whole configuration from /sled/config (latched:
    at start, and again after sled_params restarts) and every change from /parameter_events.

    `on_change(changes)` is called on the executor's thread with the parameters that differ
    from what the node had ({name: value}); the first configuration heard calls it even when
    nothing differs. `config` is the node's whole configuration after the change.
    """

    def __init__(self, node: Node, on_change: Callable[[dict], None], params_node: str = topics.PARAMS):
        self.node = node
        self.config = defaults()
        self.heard = False  # True once sled_params has been heard from
        self._on_change = on_change
        self._names = (qualified(params_node, node.get_namespace()),)  # sled_params of the same namespace
        subscription(node, topics.CONFIG, self._on_config)
        subscription(node, topics.PARAMETER_EVENTS, self._on_event)

    def _on_config(self, msg) -> None:
        try:
            cfg = from_parameter_yaml(msg.data, topics.CONFIG)
        except ConfigError as exc:
            self.node.get_logger().error(f'ignoring an invalid /sled/config: {exc}')
            return
        first = not self.heard
        self.heard = True
        if first:
            self.node.get_logger().info(f'configuration from {topics.PARAMS}')
        self._apply({k: v for k, v in cfg.items() if self.config.get(k) != v}, always=first)

    def _on_event(self, event) -> None:
        if not self.heard:
            return  # (sled_params declaring: the whole comes on /sled/config)
        changes = {k: v for k, v in parameter_changes(event, self._names).items() if spec_of(k) is not None}
        if changes:
            self._apply({k: v for k, v in changes.items() if self.config.get(k) != v})

    def _apply(self, changes: dict, always: bool = False) -> None:
        self.config.update(changes)
        if changes or always:
            self._on_change(changes)
