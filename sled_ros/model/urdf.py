"""The sled as a URDF robot description, made from its configuration (no ROS): what
`/robot_description` carries, so that RViz and Foxglove draw the sled on its transforms.

Links: `sled` (the body at its c.g., with the lateral model's mass and yaw inertia), and one
link fixed to it for each frame of `frames.fixed_frames`: the two slipper beams, the four
lateral slippers, every station, each named as its frame on /tf_static, so that a viewer
places them by the description and the transforms alike. Shapes are for drawing only: a box
spanning the beams, the gauge wide; a bar across the gauge at each beam; a small box a slipper
and a cube a station.
"""

from __future__ import annotations

from typing import Mapping
from xml.etree import ElementTree as ET

from . import frames

BODY_HEIGHT = 0.3  # [m] drawn height of the body (the models have none)
SLIPPER_SIZE = (0.3, 0.1, 0.1)  # [m] drawn along, across, up
STATION_SIZE = 0.06  # [m] edge of a station's cube
BEAM_RADIUS = 0.04  # [m]


def _vector(values) -> str:
    return ' '.join(f'{float(v):.9g}' for v in values)


def _visual(link: ET.Element, shape: str, rpy=(0.0, 0.0, 0.0), rgba=(0.6, 0.6, 0.65, 1.0), **size) -> None:
    visual = ET.SubElement(link, 'visual')
    ET.SubElement(visual, 'origin', xyz='0 0 0', rpy=_vector(rpy))
    geometry = ET.SubElement(visual, 'geometry')
    ET.SubElement(geometry, shape, **{k: (_vector(v) if isinstance(v, tuple) else f'{v:.9g}') for k, v in size.items()})
    material = ET.SubElement(visual, 'material', name=f'{link.get("name")}_colour')
    ET.SubElement(material, 'color', rgba=_vector(rgba))


def robot_description(cfg: Mapping) -> str:
    """The URDF (XML text) of a configuration.

    Parameters
    ----------
    cfg : mapping
        A resolved configuration (sled_ros.model.parameters.resolve).

    Returns
    -------
    str
        A URDF `robot` named `sled`: the body link `sled` (mass `lateral.mass` [kg]; inertia
        izz `lateral.inertia_z` [kg m^2], the only body inertia of the lateral model, repeated
        on x and y, which no model uses) and one fixed link a frame of frames.fixed_frames.
    """
    robot = ET.Element('robot', name='sled')
    body = ET.SubElement(robot, 'link', name='sled')
    inertial = ET.SubElement(body, 'inertial')
    ET.SubElement(inertial, 'origin', xyz='0 0 0', rpy='0 0 0')
    ET.SubElement(inertial, 'mass', value=f'{cfg["lateral.mass"]:.9g}')
    izz = f'{cfg["lateral.inertia_z"]:.9g}'
    ET.SubElement(inertial, 'inertia', ixx=izz, ixy='0', ixz='0', iyy=izz, iyz='0', izz=izz)
    length = cfg['lateral.l_front'] + cfg['lateral.l_rear']
    _visual(body, 'box', size=(length, cfg['lateral.gauge'], BODY_HEIGHT))
    for name, origin in frames.fixed_frames(cfg).items():
        link = ET.SubElement(robot, 'link', name=name)
        if name in frames.BEAMS:
            _visual(link, 'cylinder', rpy=(1.5707963267948966, 0.0, 0.0), rgba=(0.2, 0.3, 0.7, 1.0), radius=BEAM_RADIUS,
                    length=cfg['lateral.gauge'])
        elif name.startswith(frames.SLIPPER_FRAME.format('')):
            _visual(link, 'box', rgba=(0.8, 0.4, 0.1, 1.0), size=SLIPPER_SIZE)
        else:
            _visual(link, 'box', rgba=(0.1, 0.7, 0.2, 1.0), size=(STATION_SIZE,) * 3)
        joint = ET.SubElement(robot, 'joint', name=f'sled_to_{name}', type='fixed')
        ET.SubElement(joint, 'parent', link='sled')
        ET.SubElement(joint, 'child', link=name)
        ET.SubElement(joint, 'origin', xyz=_vector(origin), rpy='0 0 0')
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding='unicode') + '\n'
