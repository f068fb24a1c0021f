"""What a sled's parameters can physically be, written from the papers and from what a sled on a
test track can be, NOT from sled_ros.model.parameters.SPECS: the boundary tests hold the code's
ranges against this table.

name: (low, low_inclusive, high, high_inclusive, why)
"""

INF = float('inf')
STRICT, CLOSED = False, True

LIMITS = {
    # slippers: a gap of none up to a few centimetres; a stiffness, never none (the sled would leave the rail)
    'slipper.play_inner': (0.0, CLOSED, 0.05, CLOSED, 'a gap: none, up to 5 cm'),
    'slipper.play_outer': (0.0, CLOSED, 0.05, CLOSED, 'a gap: none, up to 5 cm'),
    'slipper.front.stiffness': (0.0, STRICT, 1e10, CLOSED, 'some stiffness; no beam is stiffer than 1e10 N/m'),
    'slipper.rear.stiffness': (0.0, STRICT, 1e10, CLOSED, 'as the front'),
    # the rigid body: positive mass and inertia, lengths of a vehicle on a track
    'lateral.mass': (0.0, STRICT, 1e6, CLOSED, 'a body has mass; 1000 t is beyond any sled'),
    'lateral.inertia_z': (0.0, STRICT, 1e7, CLOSED, 'a body has inertia'),
    'lateral.l_front': (0.0, STRICT, 50.0, CLOSED, 'the front beam ahead of the c.g.'),
    'lateral.l_rear': (0.0, STRICT, 50.0, CLOSED, 'the rear beam behind it'),
    'lateral.l_coupling': (0.0, CLOSED, 50.0, CLOSED, 'the pusher may push at the c.g.'),
    'lateral.gauge': (0.0, STRICT, 10.0, CLOSED, 'two rails apart; Holloman 7 ft'),
    # air: from vacuum (or a helium tunnel) to well above sea level's density
    'aero.rho': (0.0, CLOSED, 10.0, CLOSED, 'vacuum to dense gas'),
    'aero.c_y_beta': (-20.0, CLOSED, 20.0, CLOSED, 'derivatives of order one (paper: 0.5, 1.0)'),
    'aero.c_n_beta': (-20.0, CLOSED, 20.0, CLOSED, 'paper: -0.5 to -0.075'),
    'aero.c_n_r': (-20.0, CLOSED, 20.0, CLOSED, 'paper: -0.0914'),
    'aero.drag_area': (0.0, CLOSED, 100.0, CLOSED, 'no drag (vacuum) to a barn door'),
    # the monorail sled: masses and stiffnesses positive, the damper's damping may be none
    'vertical.mass_body': (0.0, STRICT, 1e6, CLOSED, 'a body has mass'),
    'vertical.inertia_y': (0.0, STRICT, 1e7, CLOSED, 'a body has inertia'),
    'vertical.mass_slipper': (0.0, STRICT, 1e5, CLOSED, 'a slipper has mass'),
    'vertical.damper.stiffness': (0.0, STRICT, 1e10, CLOSED, 'an elastomer pad is springy'),
    'vertical.damper.damping': (0.0, CLOSED, 1e8, CLOSED, 'undamped to heavily damped'),
    'vertical.contact.stiffness': (0.0, STRICT, 1e10, CLOSED, 'a slipper rests on the rail'),
    'vertical.a1': (-10.0, CLOSED, 10.0, CLOSED, 'positions along a 20-m sled'),
    'vertical.a2': (-10.0, CLOSED, 10.0, CLOSED, 'positions along a 20-m sled'),
    'vertical.e1': (-10.0, CLOSED, 10.0, CLOSED, 'positions along a 20-m sled'),
    'vertical.e2': (-10.0, CLOSED, 10.0, CLOSED, 'positions along a 20-m sled'),
    # the run: the fastest sled run was 2885 m/s (Holloman, 2003); rockets give up to 200 g
    'profile.u0': (0.0, CLOSED, 3000.0, CLOSED, 'from standstill'),
    'profile.u_max': (0.0, STRICT, 3000.0, CLOSED, 'the sled moves'),
    'profile.accel': (0.0, STRICT, 2000.0, CLOSED, 'up to about 200 g'),
    'profile.brake': (0.0, STRICT, 2000.0, CLOSED, 'up to about 200 g'),
    'profile.hold_s': (0.0, CLOSED, 3600.0, CLOSED, 'an hour on the track at most'),
    # the start: within the play's order of magnitude, and in the paper's small-angle regime
    'initial.y': (-0.05, CLOSED, 0.05, CLOSED, 'as far as the largest play'),
    'initial.psi': (-0.0174, CLOSED, 0.0174, CLOSED, 'the paper assumes |psi| < 0.0174 rad'),
    'initial.z': (-0.05, CLOSED, 0.05, CLOSED, 'as far as the largest play'),
    'initial.theta': (-0.0174, CLOSED, 0.0174, CLOSED, 'the small-angle regime'),
    'wind.force': (-1e6, CLOSED, 1e6, CLOSED, 'a meganewton side force would tear any sled away'),
    'wind.gust.amplitude': (-1e6, CLOSED, 1e6, CLOSED, 'as the steady wind'),
    'wind.gust.start': (0.0, CLOSED, 1e5, CLOSED, 'after the start'),
    'wind.gust.duration': (0.0, CLOSED, 1e4, CLOSED, 'none (no gust) or a while'),
    'wind.x_cp': (-50.0, CLOSED, 50.0, CLOSED, 'on or near the sled'),
    # rails: Holloman's tolerance is 0.13 to 0.25 mm; a centimetre is a wrecked track
    'rail.amplitude': (0.0, CLOSED, 0.01, CLOSED, 'straight to a wrecked track'),
    'rail.right_ratio': (0.0, CLOSED, 100.0, CLOSED, 'the other rail from straight to 100 times rougher'),
    'rail.vertical_amplitude': (0.0, CLOSED, 0.01, CLOSED, 'as the lateral'),
    'rail.seed': (0, CLOSED, 2**31 - 1, CLOSED, 'a 32-bit signed seed, as ROS integers go'),
    'rail.psd_cutoff': (0.0, STRICT, 1000.0, CLOSED, 'a corner wavenumber'),
    'rail.wavelength_min': (0.0, STRICT, 1e4, CLOSED, 'a wavelength'),
    'rail.wavelength_max': (0.0, STRICT, 1e5, CLOSED, 'a wavelength'),
    'rail.spacing': (0.0, STRICT, 10.0, CLOSED, 'a sampling interval'),
    # the integrator: a step, at most a sample interval of 100 Hz
    'integration.step': (0.0, STRICT, 0.01, CLOSED, 'a step'),
    'integration.vertical_step': (0.0, STRICT, 0.01, CLOSED, 'a step'),
    'integration.rtol': (0.0, CLOSED, 0.01, CLOSED, 'a tolerance: none (fixed steps) to a percent'),
    'limits.small_angle': (0.0, STRICT, 1.0, CLOSED, 'an angle'),
    'limits.max_angle': (0.0, STRICT, 1.5, CLOSED, 'short of a quarter turn'),
    'limits.max_displacement': (0.0, STRICT, 10.0, CLOSED, 'off the track'),
    # accelerometers: a noise density, a corner, a full scale (none with 0)
    'instruments.noise_density': (0.0, CLOSED, 100.0, CLOSED, 'none to a very poor sensor'),
    'instruments.bandwidth_hz': (0.0, CLOSED, 1e5, CLOSED, 'none, or a corner'),
    'instruments.bias': (0.0, CLOSED, 1e3, CLOSED, 'none to a hundred g: a broken sensor'),
    'instruments.bias_walk': (0.0, CLOSED, 100.0, CLOSED, 'none to a very poor sensor'),
    'instruments.range': (0.0, CLOSED, 1e7, CLOSED, 'none, or a full scale'),
    'instruments.seed': (0, CLOSED, 2**31 - 1, CLOSED, 'a 32-bit signed seed'),
    # gyros: a noise density, a bias, its walk (none with 0)
    'instruments.gyro_noise_density': (0.0, CLOSED, 100.0, CLOSED, 'none to a very poor sensor'),
    'instruments.gyro_bias': (0.0, CLOSED, 100.0, CLOSED, 'none to turns a second: a broken sensor'),
    'instruments.gyro_bias_walk': (0.0, CLOSED, 100.0, CLOSED, 'none to a very poor sensor'),
    # an ensemble's perturbation: a seed, a fraction of the dead zone, a tolerance, a switch
    'ensemble.seed': (0, CLOSED, 2**31 - 1, CLOSED, 'a 32-bit signed seed'),
    'ensemble.offset': (0.0, CLOSED, 1.0, CLOSED, 'none to the whole dead zone'),
    'ensemble.play_tolerance': (0.0, CLOSED, 0.2, CLOSED, 'exact to a fifth: a play stays positive to 5 sigma'),
    'ensemble.rails': (0, CLOSED, 1, CLOSED, 'off or on'),
    # telemetry faults: a seed, fractions, times within a day's run, sizes a sensor can read
    'faults.seed': (0, CLOSED, 2**31 - 1, CLOSED, 'a 32-bit signed seed'),
    'faults.dropout.rate': (0.0, CLOSED, 0.99, CLOSED, 'none to all but one sample in a hundred'),
    'faults.dropout.mean_burst': (1.0, CLOSED, 1e6, CLOSED, 'a sample alone to a long outage'),
    'faults.dead.start_s': (0.0, CLOSED, 1e5, CLOSED, 'within a day of run'),
    'faults.dead.end_s': (0.0, CLOSED, 1e5, CLOSED, 'within a day of run (0: never)'),
    'faults.stuck.start_s': (0.0, CLOSED, 1e5, CLOSED, 'within a day of run'),
    'faults.stuck.end_s': (0.0, CLOSED, 1e5, CLOSED, 'within a day of run (0: never)'),
    'faults.saturation.level': (0.0, CLOSED, 1e7, CLOSED, 'as instruments.range'),
    'faults.spikes.rate': (0.0, CLOSED, 1e4, CLOSED, 'none to ten a millisecond'),
    'faults.spikes.size': (0.0, CLOSED, 1e7, CLOSED, 'as instruments.range'),
    'faults.noise_burst.density': (0.0, CLOSED, 1e4, CLOSED, 'none to far above any sensor'),
    'faults.noise_burst.start_s': (0.0, CLOSED, 1e5, CLOSED, 'within a day of run'),
    'faults.noise_burst.end_s': (0.0, CLOSED, 1e5, CLOSED, 'within a day of run'),
    'faults.stamp_jump.offset_s': (-1e5, CLOSED, 1e5, CLOSED, 'a day either way'),
    'faults.stamp_jump.at_s': (0.0, CLOSED, 1e5, CLOSED, 'within a day of run'),
    'faults.latency.mean_s': (0.0, CLOSED, 10.0, CLOSED, 'none to a link ten seconds behind'),
    'faults.latency.jitter_s': (0.0, CLOSED, 10.0, CLOSED, 'none to ten seconds'),
    'instruments.nose.x': (-50.0, CLOSED, 50.0, CLOSED, 'on a sled'),
    'instruments.payload.z': (-50.0, CLOSED, 50.0, CLOSED, 'on a sled'),
}


def step(bound: float, integer: bool) -> float:
    """The smallest move past a bound that a user could mean: one for integers, a part in 1e9 else."""
    return 1 if integer else max(abs(bound), 1.0) * 1e-9


def boundary_values(name: str):
    """(label, value, allowed) just inside and just outside each bound."""
    low, low_in, high, high_in, _ = LIMITS[name]
    integer = isinstance(low, int) and isinstance(high, int)
    out = []
    for label, bound, inclusive, sign in (('low', low, low_in, -1), ('high', high, high_in, +1)):
        d = step(bound, integer)
        if inclusive:
            out += [(f'{label} bound', bound, True), (f'just past {label}', bound + sign * d, False)]
        else:
            out += [(f'{label} bound', bound, False), (f'just inside {label}', bound - sign * d, True)]
    return out
