"""`sled srs`'s conventions, its defaults and bounds, in one place that imports nothing, so that
the command's options and the library's signatures can name them without loading numpy."""

Q = 10.0  # the oscillators' quality factor (damping 5 %)
FMIN_HZ = 5.0  # the lowest natural frequency [Hz]
FMAX_OF_RATE = 0.2  # the highest natural frequency, a fifth of the sample rate: ten samples a cycle
PER_OCTAVE = 12  # natural frequencies per octave (1/12 octave)
MAX_PER_OCTAVE = 96  # at most (test practice: 1/3 to 1/24 octave)
