"""CSV recordings, as loggers write them: the delimiter and decimal mark (detected, or the map's),
a preamble (key,value lines, a block up to a marker, `#` comments), a header of channel names
with units (`name [unit]`, or a units row), time in seconds, ISO-8601 or epoch stamps; and the
table `sled export` writes. No ROS; numpy and the csv module.

    recording = read(path, names=None, time=None, layout=CsvLayout(delimiter=';', decimal=','))
    write(path, {name: Series(...)})
"""

from __future__ import annotations

import csv
import io
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from ..model.units import ConfigError
from .series import TIME_NAMES, Recording, Series, absolute_times, check_time

DELIMITERS = (',', ';', '\t')
MAX_COLUMNS = 4096  # a CSV header of more is not a recording's (and would take minutes to refuse)
HEAD_LINES = 200  # where the header is looked for: the first lines that are not its data
ISO = re.compile(r'^\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}(:\d{2}(\.\d+)?)?(Z|[+-]\d{2}:?\d{2})?$')


@dataclass(frozen=True)
class CsvLayout:
    """How a CSV file is laid out, where it is not the default (`,` and `.`, the header the last
    line of names before the data, time in seconds): the map's `csv:` section and its
    `time_format` and `timezone`."""
    delimiter: str | None = None  # None: detected
    decimal: str | None = None  # '.' or ','; None: detected
    preamble: int | None = None  # lines before the header (None: found)
    preamble_until: str | None = None  # or: the header is the line after the first that starts with this
    time_format: str = 'seconds'  # series.TIME_FORMATS
    timezone: str | None = None  # of ISO-8601 stamps without a zone of their own


def _unit_of_header(text: str) -> tuple[str, str | None]:
    """'nose.ax [m/s^2]' -> ('nose.ax', 'm/s^2')."""
    text = text.strip()
    if text.endswith(']') and ' [' in text:
        name, unit = text[:-1].rsplit(' [', 1)
        return name.strip(), unit
    return text, None


def _is_value(cell: str, decimal: str) -> bool:
    cell = cell.strip()
    if ISO.match(cell):
        return True
    try:
        float(cell.replace(decimal, '.') if decimal == ',' else cell)
        return True
    except ValueError:
        return False


def _split(line: str, delimiter: str) -> list[str]:
    return next(csv.reader([line], delimiter=delimiter))


def _detect(path: Path, lines: list[str], layout: CsvLayout) -> tuple[str, str]:
    """(delimiter, decimal mark): the map's, else the delimiter that splits the last lines read
    into the same number of cells (at least two), most of them, and a decimal comma where that
    delimiter is not a comma and the cells hold numbers written with one."""
    body = [line for line in lines if line.strip() and not line.lstrip().startswith('#')][-20:]
    delimiter = layout.delimiter
    if delimiter is None:
        def rows_of_values(d):  # the lines d splits into cells that are all values (a decimal comma where d is not ,)
            marks = ('.',) if d == ',' else ('.', ',')
            rows = [_split(line, d) for line in body]
            return [r for r in rows if len(r) > 1 and all(any(_is_value(c, m) for m in marks) for c in r if c.strip())]
        data = {d: rows_of_values(d) for d in DELIMITERS}
        steady = [d for d in DELIMITERS if data[d] and len({len(r) for r in data[d]}) == 1]
        if steady:
            delimiter = max(steady, key=lambda d: (len(data[d]), len(data[d][0])))
        elif not any(data.values()) and body:  # a header without data: the delimiter that splits it most
            delimiter = max(DELIMITERS, key=lambda d: len(_split(body[0], d)))
        else:
            raise ConfigError(f'{path}: cannot tell its delimiter (, ; or tab: give the map\'s csv: delimiter)')
    decimal = layout.decimal
    if decimal is None:
        commas = delimiter != ',' and any(re.fullmatch(r'[+-]?\d+,\d+([eE][+-]?\d+)?', cell.strip())
                                          for line in body for cell in _split(line, delimiter))
        decimal = ',' if commas else '.'
    return delimiter, decimal


def read(path: Path, names=None, time: str | None = None, layout: CsvLayout = CsvLayout()) -> Recording:
    with path.open(encoding='utf-8-sig', errors='replace', newline='') as handle:  # (a BOM is not the header's)
        lines = []
        for line in handle:
            lines.append(line)
            if len(lines) >= HEAD_LINES:
                break
    if not lines:
        raise ConfigError(f'{path}: empty')
    delimiter, decimal = _detect(path, lines, layout)
    header_at, units_at, data_at = _header(path, lines, delimiter, decimal, layout)
    header = _split(lines[header_at], delimiter)
    if len(header) > MAX_COLUMNS:
        raise ConfigError(f'{path}: a header of {len(header)} columns: more than a recording has ({MAX_COLUMNS} at most)')
    columns = [_unit_of_header(cell) for cell in header]
    if units_at is not None:
        units = _split(lines[units_at], delimiter)
        columns = [(name, unit or (units[i].strip() if i < len(units) and units[i].strip() else None))
                   for i, (name, unit) in enumerate(columns)]
    seen: dict[str, int] = {}
    for i, (name, _) in enumerate(columns):
        if name in seen:
            raise ConfigError(f'{path}: column {name!r} is given twice (columns {seen[name] + 1} and {i + 1})')
        seen[name] = i
    names_only = [name for name, _ in columns]
    time_name = time or next((n for n in TIME_NAMES if n in names_only), None)
    if time_name is None or time_name not in names_only:
        raise ConfigError(f'{path}: no time column {time!r} (it has {", ".join(names_only[:12])})' if time else
                          f'{path}: no time column (t or time; name it with the map\'s `time:`; it has '
                          f'{", ".join(names_only[:12])})')
    k = names_only.index(time_name)
    table, present, times, cut = _table(path, data_at, len(columns), names_only, delimiter, decimal,
                                        k if layout.time_format == 'iso8601' else None)
    if not present[:, k].all():
        raise ConfigError(f'{path}: the time column {time_name!r} has an empty cell (row '
                          f'{int(np.argmin(present[:, k])) + 1} of the data)')
    start_ns = None
    if layout.time_format == 'seconds':
        t = table[:, k]
        start_ns = _exported_start(lines)
    else:
        t, start_ns = absolute_times(path, f'time column {time_name!r}', times if times is not None else table[:, k],
                                     layout.time_format, layout.timezone)
    check_time(path, f'time column {time_name!r}', t)
    out = {}
    for c, (name, unit) in enumerate(columns):
        if c != k and (names is None or name in names):
            keep = present[:, c]  # an empty cell: no sample there (a gap), not a NaN
            out[name] = Series(t[keep], table[keep, c], unit)
    if cut and len(t):
        cut = f'cut short: its last line ends without a line break (left out); its samples end at {t[-1]:.6f} s'
    return Recording(out, start_ns, cut_short=cut or None)


def _exported_start(lines: list[str]) -> int | None:
    """The absolute time of t = 0 that `write` puts in its comment line, where there is one."""
    for line in lines:
        match = re.search(r'#.*t = 0 at (\S+Z)', line)
        if match:
            return int(np.datetime64(match.group(1).rstrip('Z'), 'ns').astype(np.int64))
    return None


def _header(path: Path, lines: list[str], delimiter: str, decimal: str, layout: CsvLayout):
    """(the header's line, the units row's or None, the first data line) among `lines`: the
    map's preamble, else the last line of names before the first line of values that has as
    many cells (a `key,value` preamble and `#` comments before it are passed over)."""
    def is_data(i):
        cells = _split(lines[i], delimiter)
        return len(cells) > 1 and all(_is_value(c, decimal) for c in cells if c.strip())

    content = [i for i, line in enumerate(lines) if line.strip() and not line.lstrip().startswith('#')]
    if layout.preamble_until is not None:
        marker = next((i for i in content if lines[i].strip().startswith(layout.preamble_until)), None)
        if marker is None:
            raise ConfigError(f'{path}: no line starting with {layout.preamble_until!r} (the map\'s preamble_until) '
                              f'in its first {len(lines)} lines')
        content = [i for i in content if i > marker]
    elif layout.preamble is not None:
        content = [i for i in content if i >= layout.preamble]
    if layout.preamble is not None or layout.preamble_until is not None:
        if not content or is_data(content[0]):
            raise ConfigError(f'{path}: no header row of channel names after the preamble')
        header = content[0]
    else:
        first_data = next((i for i in content if is_data(i)), None)
        if first_data is None:
            first_data = len(lines)  # a header without data (refused later, as no samples)
        width = len(_split(lines[first_data], delimiter)) if first_data < len(lines) else None
        names = [i for i in content if i < first_data and not is_data(i)
                 and (width is None or len(_split(lines[i], delimiter)) == width)]
        if not names:
            raise ConfigError(f'{path}: no header row of channel names')
        header = names[-2] if len(names) > 1 and _units_row(lines[names[-1]], delimiter) else names[-1]
    after = [i for i in content if i > header]
    units = after[0] if after and not is_data(after[0]) and _units_row(lines[after[0]], delimiter) else None
    data = next((i for i in after if i != units), len(lines))
    return header, units, data


def _units_row(line: str, delimiter: str) -> bool:
    """A row of units under the header: short cells of unit characters, not names."""
    cells = [c.strip() for c in _split(line, delimiter)]
    return any(cells) and all(re.fullmatch(r'[A-Za-z%°µ/^*0-9.\-² ()]{0,12}', c) for c in cells) and \
        any(re.search(r'[/^%°²]|^(s|g|V|mV|m|N|rad|Hz)$', c) for c in cells)


def _table(path: Path, data_at: int, width: int, names: list[str], delimiter: str, decimal: str, iso_column):
    """(values, present, the ISO time column's text or None, whether the file is cut) of the data
    lines: numpy's C reader where every cell holds a number, else cell by cell (empty cells,
    quotes, ragged rows). A last line without its line break is a file cut short in it (a
    logger ends every line): that line is left out."""
    with path.open('rb') as handle:
        handle.seek(-1, 2)
        cut = handle.read(1) not in (b'\n', b'\r')
    if iso_column is None and decimal == '.' and not cut:  # numpy's C reader over the file itself
        table = _loaded(path, delimiter, skip=data_at)
        if table is not None and table.shape[1:] == (width,) and len(table):
            return table, np.ones(table.shape, dtype=bool), None, cut
    text = path.read_text(encoding='utf-8-sig', errors='replace')
    body = text.splitlines()[data_at:]
    if cut and body:
        body = body[:-1]
    body = [line for line in body if line.strip() and not line.lstrip().startswith('#')]
    if iso_column is None:
        block = '\n'.join(body)
        table = _loaded(io.StringIO(block.replace(',', '.') if decimal == ',' else block), delimiter)
        if table is not None and table.shape[1:] == (width,) and len(table):
            return table, np.ones(table.shape, dtype=bool), None, cut
    return (*_cell_table(path, body, width, names, delimiter, decimal, iso_column), cut)


def _loaded(source, delimiter: str, skip: int = 0):
    """numpy.loadtxt's table of `source`, or None where a cell is not a number (or is empty)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')  # (a header without data: said by the caller, in its words)
            return np.loadtxt(source, delimiter=delimiter, comments='#', skiprows=skip, dtype=float, ndmin=2,
                              encoding='utf-8-sig')
    except ValueError:
        return None


def _cell_table(path: Path, body: list[str], width: int, names: list[str], delimiter: str, decimal: str, iso_column):
    table = np.full((len(body), width), np.nan)
    present = np.zeros((len(body), width), dtype=bool)
    times = np.full(len(body), '', dtype=object) if iso_column is not None else None
    for r, row in enumerate(csv.reader(body, delimiter=delimiter)):
        for c, cell in enumerate(row[:width]):
            cell = cell.strip()
            if not cell:
                continue
            present[r, c] = True
            if c == iso_column:
                times[r] = cell
                continue
            try:
                table[r, c] = float(cell.replace(',', '.') if decimal == ',' else cell)
            except ValueError:
                raise ConfigError(f'{path}: row {r + 1} of the data, column {names[c]!r}: {cell[:40]!r} is '
                                  'not a number') from None
    return table, present, None if times is None else times.astype(str)


def write(path: Path, channels: Mapping[str, Series], start_time: str | None = None) -> None:
    """One table: a `t [s]` column over every channel's times, each channel `name [unit]`, a cell
    left empty where a channel has no sample; values as Python writes floats (repr: exact). The
    recording's absolute start, where known, in the comment line."""
    stamps = np.unique(np.concatenate([s.t for s in channels.values()])) if channels else np.zeros(0)
    columns = []
    for series in channels.values():
        column = np.full(len(stamps), None, dtype=object)
        column[np.searchsorted(stamps, series.t)] = [repr(float(v)) for v in series.values]
        columns.append(column)
    with path.open('w', newline='') as handle:
        handle.write('# sled_ros export: specific force in body axes (REP-103, REP-145); an empty cell: no sample'
                     + (f'; t = 0 at {start_time}' if start_time else '') + '\n')
        out = csv.writer(handle)
        out.writerow(['t [s]', *(f'{name} [{s.unit}]' if s.unit else name for name, s in channels.items())])
        for i, t in enumerate(stamps.tolist()):
            out.writerow([repr(t), *('' if col[i] is None else col[i] for col in columns)])

