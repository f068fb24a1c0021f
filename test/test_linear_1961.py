"""The linearized lateral analysis against the 1961 paper's table (docs/model.md part A)."""

import math

import pytest

from sled_ros.analysis.linear import coast_thrust, lateral_analysis, quartic, rigid_body_frequencies
from sled_ros.model.parameters import resolve
from sled_ros.model.units import FT, LB, LB_PER_FT

# The paper's table, every number as printed (strings: the digits say how precisely). Three
# blocks of (k_F + k_R) [lb/ft], always k_R = 2 k_F, each at four conditions (U [ft/s],
# T* [lb]); per condition A4 .. A0 of the quartic [lb^2 s^4 .. lb^2] in units of the block's
# powers of ten (the OCR lost them; the magnitudes fix them), omega1, omega2 [1/s], n1, n2
# [cps], nu1, nu2 [1/s]. None: the paper prints "unstable" there.
CONDITIONS = [(500, 9973), (1000, 13011), (1500, 18074), (1500, 9114)]
UNITS = {6e5: (1e4, 1e4, 1e9, 1e8, 1e13), 6e4: (1e4, 1e4, 1e8, 1e7, 1e11), 6e3: (1e4, 1e4, 1e7, 1e6, 1e9)}
PRINTED = {
    6e5: {'A4': ['2.958'] * 4, 'A3': ['2.5648', '5.1295', '7.6943', '7.6943'],
          'A2': ['1.8655', '1.8655', '1.8656', '1.8676'], 'A1': ['7.3012', '14.5928', '21.8654', '21.9083'],
          'A0': ['2.5428', '2.5356', '2.5236', '2.5304'], 'omega1': ['207.7', '208.0', '208.4', '208.4'],
          'omega2': ['141.2', '140.8', '140.2', '140.3'], 'n1': ['33.06', '33.10', '33.16', '33.17'],
          'n2': ['22.47', '22.41', '22.31', '22.33'], 'nu1': ['-.2740', '-.5477', '-.8208', '-.8197'],
          'nu2': ['-.1595', '-.3193', '-.4798', '-.4809']},
    6e4: {'A4': ['2.958'] * 4, 'A3': ['2.5648', '5.1295', '7.6943', '7.6943'],
          'A2': ['1.8486', '1.8489', '1.8500', '1.8484'], 'A1': ['7.1652', '14.2352', '21.1318', '21.5430'],
          'A0': ['2.4616', '2.3897', '2.2697', '2.3370'], 'omega1': ['65.77', '66.51', '67.64', '66.97'],
          'omega2': ['43.86', '42.73', '40.95', '41.96'], 'n1': ['10.47', '10.59', '10.77', '10.66'],
          'n2': ['6.98', '6.80', '6.52', '6.68'], 'nu1': ['-.2765', '-.5503', '-.8207', '-.8048'],
          'nu2': ['-.1570', '-.3167', '-.4798', '-.4958']},
    6e3: {'A4': ['2.958'] * 4, 'A3': ['2.565', '5.130', '7.694', '7.694'],
          'A2': ['1.667', '1.683', '1.692', '1.887'], 'A1': ['5.755', '10.556', '13.448', '17.743'],
          'A0': ['1.649', '0.929', '-0.27', '0.404'], 'omega1': ['20.86', '22.49', None, '24.77'],
          'omega2': ['11.32', '7.88', None, '4.69'], 'n1': ['3.32', '3.58', None, '3.94'],
          'n2': ['1.80', '1.25', None, '.75'], 'nu1': ['-.2976', '-.5865', None, '-.8429'],
          'nu2': ['-.1358', '-.2806', None, '-.4577']},
}
# How closely the reference sled (docs/model.md, reconstructed by least squares from this very
# table) reproduces each case, relative, on top of half a unit of the last printed digit:
TOLERANCE = {6e5: 0.003, 6e4: 0.003, 6e3: 0.015}  # the soft block leans hardest on l1, l2, l3
OUTLIER = (6e4, 3)  # docs/model.md's named outlier: 10.79 vs 10.66 cps; its A2 breaks its row's pattern
OUTLIER_TOLERANCE = 0.016


def table_sled(k_total_lb_ft):
    """The paper's representative configuration: c_y_beta 1.0 and k_R = 2 k_F per slipper."""
    k_front = k_total_lb_ft / 3 * LB_PER_FT
    return resolve({'aero.c_y_beta': 1.0, 'aero.c_n_beta': -0.075, 'aero.c_n_r': -0.0914,
                    'slipper.front.stiffness': k_front, 'slipper.rear.stiffness': 2 * k_front})


def computed(k_total, column):
    """Every quantity the table prints, from the project's linear analysis."""
    speed, thrust = CONDITIONS[column]
    cfg = table_sled(k_total)
    values = {f'A{4 - i}': a / LB**2 / unit
              for i, (a, unit) in enumerate(zip(quartic(cfg, speed * FT, thrust * LB), UNITS[k_total]))}
    result = lateral_analysis(cfg, speed * FT, thrust * LB)
    if result.stable:
        for i, mode in enumerate(result.modes[:2], 1):
            values.update({f'omega{i}': 2 * math.pi * mode.frequency_hz, f'n{i}': mode.frequency_hz,
                           f'nu{i}': mode.damping_per_s})
    return values, result


CASES = [(k, column, name, printed[column]) for k, block in PRINTED.items() for name, printed in block.items()
         for column in range(4) if printed[column] is not None]


@pytest.mark.parametrize('k_total, column, name, printed', CASES,
                         ids=[f'{k:g}-{CONDITIONS[c][0]}-{CONDITIONS[c][1]}-{n}' for k, c, n, _ in CASES])
def test_every_number_of_the_1961_table(k_total, column, name, printed):
    value, _ = computed(k_total, column)
    half_digit = 0.5 * 10.0 ** -len(printed.split('.')[1]) if '.' in printed else 0.5
    relative = OUTLIER_TOLERANCE if (k_total, column) == OUTLIER else TOLERANCE[k_total]
    assert value[name] == pytest.approx(float(printed), abs=relative * abs(float(printed)) + half_digit)


def test_the_case_the_table_prints_unstable_is_unstable_because_a0_is_negative():
    _, result = computed(6e3, 2)
    assert not result.stable
    assert result.reason.startswith('A0')
    assert all(computed(k, c)[1].stable for k in PRINTED for c in range(4) if (k, c) != (6e3, 2))


def test_rigid_body_lower_frequency_is_15_9_cps():
    # Fig. 16 sled: beams of 2e5 (front) and 4e5 lb/ft (rear), i.e. 1e5 and 2e5 per slipper
    cfg = resolve({'slipper.front.stiffness': 1e5 * LB_PER_FT, 'slipper.rear.stiffness': 2e5 * LB_PER_FT})
    assert rigid_body_frequencies(cfg)[1] == pytest.approx(15.9, abs=0.05)


def test_thrust_destabilizes_and_braking_stabilizes():
    cfg = table_sled(6e3)
    speed = 1500 * FT
    assert not lateral_analysis(cfg, speed, 18074 * LB).stable
    assert lateral_analysis(cfg, speed, -18074 * LB).stable


def test_default_thrust_is_the_drag():
    cfg = table_sled(6e5)
    assert lateral_analysis(cfg, 100.0).thrust == coast_thrust(cfg, 100.0) == pytest.approx(0.5 * 1.0728 * 1e4 * 0.3615)
