"""The vertical/pitch modal analysis against the monorail paper (docs/model.md part B)."""

import numpy as np
import pytest

from helpers import MONORAIL
from sled_ros.analysis.modal import vertical_modes
from sled_ros.model import load_config
from sled_ros.model.dynamics import vertical_matrices


@pytest.fixture
def modes():
    return vertical_modes(load_config(MONORAIL))


def test_four_natural_frequencies_within_one_percent(modes):
    printed = [13.48, 20.68, 136.1, 137.9]
    assert [m.frequency_hz for m in modes] == pytest.approx(printed, rel=0.01)


def test_mode_shape_pattern(modes):
    pitch, bounce, slipper_a, slipper_b = (np.array(m.shape) for m in modes)
    # 1: pitch of the body, the slippers in antiphase and small (paper u1 = [0, 0.99, -0.11, 0.11])
    assert abs(pitch[1]) > 0.95
    assert pitch[2] * pitch[3] < 0
    assert max(abs(pitch[[0, 2, 3]])) < 0.2
    # the reconstruction's own shape (docs/model.md), kept so that a change of it shows
    assert pitch == pytest.approx([-0.03, 1.0, -0.13, 0.11], abs=0.02)
    # 2: bounce, body and both slippers in phase (paper u2 = [-0.73, 0, -0.48, -0.48])
    assert abs(bounce[0]) > 0.65
    assert bounce[0] * bounce[2] > 0
    assert bounce[2] * bounce[3] > 0
    # 3, 4: slipper modes, the body nearly still; one antiphase (136 Hz), one in phase (138 Hz)
    for shape in (slipper_a, slipper_b):
        assert abs(shape[0]) < 0.1
        assert min(abs(shape[2]), abs(shape[3])) > 0.6
    assert slipper_a[2] * slipper_a[3] < 0 < slipper_b[2] * slipper_b[3]


def same_sign(shape, like):
    shape = np.asarray(shape)
    return shape if np.dot(shape, like) >= 0 else -shape


def test_the_pitch_mode_is_the_papers_printed_shape(modes):
    """u1 as the paper prints it, to half its last digit (0.005) plus what reconstructing k_t
    and I_yy from the frequencies, not the shapes, allows (0.03)."""
    printed = np.array([0.0, 0.99, -0.11, 0.11])
    assert same_sign(modes[0].shape, printed) == pytest.approx(printed, abs=0.035)


def test_the_bounce_mode_is_the_papers_but_for_the_pitch_the_reconstruction_couples_in(modes):
    """u2 = [-0.73, 0, -0.48, -0.48] in the paper; the reconstruction's unequal lever arms
    couple about 0.25 of pitch into it (docs/model.md), so body and slippers are compared as a
    direction of their own, to the same 0.035 plus the slippers' asymmetry the arms give."""
    printed = np.array([-0.73, -0.48, -0.48])
    shape = same_sign(np.array(modes[1].shape)[[0, 2, 3]], printed)
    assert shape / np.linalg.norm(shape) == pytest.approx(printed / np.linalg.norm(printed), abs=0.04)


def test_shapes_are_unit_vectors_orthogonal_in_the_mass_metric(modes):
    cfg = load_config(MONORAIL)
    mass, _, _ = vertical_matrices(cfg)
    shapes = np.array([m.shape for m in modes]).T
    assert np.linalg.norm(shapes, axis=0) == pytest.approx(1.0)
    gram = shapes.T @ mass @ shapes
    assert np.abs(gram - np.diag(np.diag(gram))).max() < 1e-9 * np.abs(gram).max()


def test_damped_eigenvalues_are_lightly_damped_and_stable(modes):
    for m in modes:
        assert m.eigenvalue.real < 0
        assert 0 < m.damping_ratio < 0.05
        assert m.damped_frequency_hz == pytest.approx(m.frequency_hz, rel=0.01)


def test_stiffness_without_contact_springs_is_singular():
    # docs/model.md: the paper's K (no k_t on the slipper diagonal) has a free rigid translation
    cfg = dict(load_config(MONORAIL))
    _, _, with_kt = vertical_matrices(cfg)
    without = with_kt.copy()
    without[2, 2] -= cfg['vertical.contact.stiffness']
    without[3, 3] -= cfg['vertical.contact.stiffness']
    assert abs(np.linalg.det(without)) < 1e-6 * abs(np.linalg.det(with_kt))
