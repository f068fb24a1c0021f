#!/usr/bin/env python3
"""A measured-looking recording, imported, analysed and identified (docs/identification.md, A measured run).

    .venv/bin/python -P docs/examples/measured_run.py [FOLDER]

Makes what a data logger on the sled would have written: a run of this emulator at 10 kHz
(4 s at 300 m/s with a side wind, the sled's plays and front stiffness 10 % off the nominal
file's), its two stations' accelerometers AC-coupled (a 1-Hz high-pass: piezoelectric), in g,
the nose's sensor mounted with its y axis to the right, written to TDMS by npTDMS with its own
channel names. Then, as a test engineer would: `sled import` with a map (the nose's y flipped,
gravity added, resampled to 1 kHz), `sled srs`, and `sled identify` against the nominal file,
once from the AC-coupled logger and once from the same run DC-coupled, so that what the
coupling costs shows. FOLDER (default: a temporary one) keeps the files.
"""

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[2]
G = 9.80665
RATE_HZ = 10_000.0
RUN = {'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 4.0, 'wind.force': 1500.0}
OFF = 1.10  # the true sled's plays and front stiffness against the nominal file's


def sled(*args) -> str:
    done = subprocess.run([sys.executable, '-P', '-m', 'sled_ros.cli', *map(str, args)], capture_output=True,
                          text=True)
    if done.returncode not in (0, 1):
        raise SystemExit(f'sled {args[0]}: status {done.returncode}: {done.stderr.strip()}')
    return (done.stdout + done.stderr).strip()


def logger_file(folder: Path, coupling: str) -> Path:
    """The stations of the true run as the logger writes them: g, the nose's y reversed, and
    with `coupling` 'ac' a 1-Hz second-order high-pass on every axis."""
    from nptdms import ChannelObject, TdmsWriter
    from scipy.signal import butter, sosfilt

    from sled_ros.analysis.recorded import read_station
    sos = butter(2, 1.0, btype='highpass', fs=RATE_HZ, output='sos')
    channels = []
    for station in ('nose', 'payload'):
        _, accel = read_station(folder / 'true_run', station)
        accel = accel / G
        if station == 'nose':
            accel[:, 1] = -accel[:, 1]  # mounted with its y axis to the right
        if coupling == 'ac':
            accel = sosfilt(sos, accel, axis=0)
        for i, axis in enumerate('XYZ'):
            channels.append(ChannelObject('Accel', f'{station.title()} {axis}', accel[:, i], properties={
                'unit_string': 'g', 'wf_increment': 1.0 / RATE_HZ, 'wf_start_offset': 0.0}))
    path = folder / f'logger_{coupling}.tdms'
    with TdmsWriter(path) as writer:
        writer.write_segment(channels)
    return path


def map_file(folder: Path, coupling: str) -> Path:
    stations = {}
    for station in ('nose', 'payload'):
        axes = {axis: {'channel': f'Accel/{station.title()} {axis.upper()}', 'unit': 'g'} for axis in 'xyz'}
        if station == 'nose':
            axes['y']['sign'] = -1
        stations[station] = {'gravity': 'added' if coupling == 'ac' else 'included', **axes}
    path = folder / f'map_{coupling}.yaml'
    path.write_text(yaml.safe_dump({'stations': stations}, sort_keys=False))
    return path


def main(folder: Path) -> None:
    from sled_ros import api
    from sled_ros.model.parameters import resolve
    from sled_ros.model.parameter_files import to_parameter_yaml
    nominal = folder / 'nominal.yaml'
    nominal.write_text(to_parameter_yaml(resolve(RUN)))
    cfg = api.configuration(nominal)
    true = folder / 'true.yaml'
    true.write_text(to_parameter_yaml(resolve({**RUN, **{k: cfg[k] * OFF for k in (
        'slipper.play_inner', 'slipper.play_outer', 'slipper.front.stiffness')}})))
    api.run(true, folder / 'true_run', rate_hz=RATE_HZ, model='lateral')
    print(f'the true sled: plays and front stiffness x {OFF:g} of {nominal.name}\'s; its run at {RATE_HZ:g} Hz')
    for coupling in ('ac', 'dc'):
        source, bag = logger_file(folder, coupling), folder / f'measured_{coupling}'
        print(f'\n$ sled import {source.name} --out {bag.name} --map {map_file(folder, coupling).name} '
              f'--config {nominal.name} --resample 1000')
        print(sled('import', source, '--out', bag, '--map', folder / f'map_{coupling}.yaml', '--config', nominal,
                   '--resample', 1000))
        if coupling == 'ac':
            print(f'\n$ sled srs {bag.name} --station payload')
            print('\n'.join(sled('srs', bag, '--station', 'payload').splitlines()[:6]) + '\n  ...')
        print(f'\n$ sled identify {bag.name} --config {nominal.name} --rail-from-seed')
        print(sled('identify', bag, '--config', nominal, '--rail-from-seed'))
    print('\ntrue values: ' + ', '.join(f'{k} {cfg[k] * OFF:.5g}' for k in (
        'slipper.play_inner', 'slipper.play_outer', 'slipper.front.stiffness')) +
          f', slipper.rear.stiffness {cfg["slipper.rear.stiffness"]:.5g}')


if __name__ == '__main__':
    if len(sys.argv) > 1:
        Path(sys.argv[1]).mkdir(parents=True, exist_ok=True)
        main(Path(sys.argv[1]))
    else:
        with tempfile.TemporaryDirectory() as tmp:
            main(Path(tmp))
