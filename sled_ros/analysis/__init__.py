"""Analysis of the models and of recorded signals (numpy/scipy, no ROS): linear stability,
modes, spectra, run summaries."""
