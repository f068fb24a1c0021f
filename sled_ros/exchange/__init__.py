"""Measured recordings in, range formats out: CSV, HDF5, TDMS and IRIG 106 Chapter 10 to and from
bags (`sled import`, `sled export`; no ROS): formats.py the files, maps.py which channel is
which station's axis, bags.py the bags."""

FORMAT_NAMES = ('csv', 'hdf5', 'tdms', 'ch10')  # what `--format` takes (the suffixes: formats.FORMATS)
