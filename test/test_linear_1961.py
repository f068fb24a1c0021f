"""The linearized lateral analysis against the 1961 paper's table (MODEL.md part A)."""

import pytest

from sled_ros.analysis.linear import coast_thrust, lateral_analysis, quartic, rigid_body_frequencies
from sled_ros.model.parameters import FT, LB, LB_PER_FT, resolve

# (k_F + k_R) [lb/ft], U [ft/s], T* [lb], printed (n1, n2) [cps]; None: printed unstable
TABLE = [
    (6e5, 500, 9973, (33.06, 22.47)), (6e5, 1000, 13011, (33.10, 22.41)),
    (6e5, 1500, 18074, (33.16, 22.31)), (6e5, 1500, 9114, (33.17, 22.33)),
    (6e4, 500, 9973, (10.47, 6.98)), (6e4, 1000, 13011, (10.59, 6.80)),
    (6e4, 1500, 18074, (10.77, 6.52)), (6e4, 1500, 9114, (10.66, 6.68)),
    (6e3, 500, 9973, (3.32, 1.80)), (6e3, 1000, 13011, (3.58, 1.25)),
    (6e3, 1500, 18074, None), (6e3, 1500, 9114, (3.94, 0.75)),
]
# the first block's damping exponents nu1, nu2 [1/s]
NU_FIRST_BLOCK = [(-0.2740, -0.1595), (-0.5477, -0.3193), (-0.8208, -0.4798), (-0.8197, -0.4809)]


def table_sled(k_total_lb_ft):
    """The paper's representative configuration: c_y_beta 1.0 and k_R = 2 k_F per slipper."""
    k_front = k_total_lb_ft / 3 * LB_PER_FT
    return resolve({'aero.c_y_beta': 1.0, 'aero.c_n_beta': -0.075, 'aero.c_n_r': -0.0914,
                    'slipper.front.stiffness': k_front, 'slipper.rear.stiffness': 2 * k_front})


@pytest.mark.parametrize('k_total, speed, thrust, printed', TABLE)
def test_frequencies_match_the_1961_table(k_total, speed, thrust, printed):
    result = lateral_analysis(table_sled(k_total), speed * FT, thrust * LB)
    if printed is None:
        assert not result.stable
        assert result.reason.startswith('A0')  # the paper: A0 < 0
        return
    assert result.stable
    n1, n2 = (m.frequency_hz for m in result.modes[:2])
    assert n1 == pytest.approx(printed[0], abs=0.15)
    assert n2 == pytest.approx(printed[1], abs=0.15)


@pytest.mark.parametrize('case, nu', list(zip(TABLE[:4], NU_FIRST_BLOCK)))
def test_damping_exponents_of_the_first_block_within_3_percent(case, nu):
    k_total, speed, thrust, _ = case
    modes = lateral_analysis(table_sled(k_total), speed * FT, thrust * LB).modes
    assert modes[0].damping_per_s == pytest.approx(nu[0], rel=0.03)
    assert modes[1].damping_per_s == pytest.approx(nu[1], rel=0.03)


def test_quartic_leading_coefficients_match_the_table():
    # A4 = m Iz = 2.958e4 lb^2 s^4 and A3 = 2.5648e4 lb^2 s^3 at U = 500 ft/s
    a4, a3, *_ = quartic(table_sled(6e5), 500 * FT, 9973 * LB)
    assert a4 / LB**2 == pytest.approx(2.958e4, rel=2e-3)
    assert a3 / LB**2 == pytest.approx(2.5648e4, rel=2e-3)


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
