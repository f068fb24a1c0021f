"""Measured recordings in, range formats out: CSV, HDF5, TDMS and IRIG 106 Chapter 10 to and from
bags (`sled import`, `sled export`; no ROS): a room per format (csv.py, hdf5.py, tdms.py,
chapter10.py) on series.py's Recording, formats.py choosing among them, maps.py which channel
is which station's axis, run_channels.py a run's own channels, bags.py the bags."""

FORMAT_NAMES = ('csv', 'hdf5', 'tdms', 'ch10')  # what `--format` takes (the suffixes: formats.FORMATS)
