r"""Measured wind records: a (time, speed) text file, as a spreadsheet or a logger writes it.

:func:`from_csv` reads one sample per line and converts the speeds to nodal forces like
:func:`smartbeam_rs.loads.wind` (eq. 13). What it accepts, and what it refuses because a
reading would be a guess:

* **Encoding**: UTF-8 with or without a byte-order mark, UTF-16 and UTF-32 with one, and
  otherwise a single-byte code page (cp1252, then latin-1) — only the header can hold
  non-ASCII text. NUL bytes without a byte-order mark are refused.
* **Lines**: LF, CRLF or CR ends; blank lines and ``#`` comments are skipped.
* **Columns**: one separator for the whole file — ``;``, tab, ``,`` or runs of whitespace,
  chosen from the data lines in that order of precedence (the first of them a line
  contains), or given as ``delimiter``. Quoted fields are read as spreadsheets write them.
  Lines that would need different separators are refused, as are data lines with different
  numbers of columns (a comma-separated file whose decimal commas are not quoted).
* **Decimal comma**: unless the separator is ``,``, a field with one comma and no point is
  a decimal (``10,5`` is 10.5, as spreadsheets in many locales write it); a field with both
  (``1.234,5``) is refused.
* **Header**: at most one, the first line that is not a comment; any later line that is
  not a sample is refused with its line number.
"""

from __future__ import annotations

import codecs
import csv
from pathlib import Path

import numpy as np

from .._validate import fits_in_memory, integer
from ..errors import InputError
from .gusts import AIR_DENSITY, DRAG_COEFFICIENT, wind_load
from .load import Load

_SPEED_UNITS = {"m/s": 1.0, "km/h": 1.0 / 3.6, "knots": 1852.0 / 3600.0}
#: Byte-order marks and their codecs (UTF-32 first: its little-endian mark starts with UTF-16's).
_BYTE_ORDER_MARKS = (
    (codecs.BOM_UTF32_LE, "utf-32"),
    (codecs.BOM_UTF32_BE, "utf-32"),
    (codecs.BOM_UTF8, "utf-8-sig"),
    (codecs.BOM_UTF16_LE, "utf-16"),
    (codecs.BOM_UTF16_BE, "utf-16"),
)
#: Memory per byte of the file while it is parsed (the text, the lines, the fields and rows).
_PARSE_BYTES_PER_BYTE = 40


def from_csv(
    fe,
    path,
    time_column: int = 0,
    speed_column: int = 1,
    speed_unit: str = "m/s",
    delimiter: str | None = None,
    distribution="linear",
    drag_coefficient: float = DRAG_COEFFICIENT,
    air_density: float = AIR_DENSITY,
) -> Load:
    r"""A measured wind record, converted to nodal forces like :func:`~smartbeam_rs.loads.wind`.

    The file has one sample per line, time in seconds and wind speed in ``speed_unit``;
    the module notes list the encodings, separators, decimal commas and the header it
    reads. Times are shifted so the record starts at 0.

    Parameters
    ----------
    fe : FEModel
    path : str or Path
    time_column, speed_column : int
        Zero-based columns of the time (s) and speed.
    speed_unit : {"m/s", "km/h", "knots"}
    delimiter : str, optional
        Column separator (one character, ``" "`` for whitespace); default: found from the
        data lines.
    distribution, drag_coefficient, air_density
        As in :func:`~smartbeam_rs.loads.wind`.

    Returns
    -------
    Load
        With ``.speed`` the record in m/s.

    Raises
    ------
    InputError
        A missing, unreadable or binary file; a second line that is not a sample, mixed
        separators, data lines with different numbers of columns, a column index beyond a
        line, NaN, non-increasing time, an unknown unit — with the line number.

    Examples
    --------
    A spreadsheet's export in a decimal-comma locale:

    >>> import pathlib, tempfile, smartbeam_rs as sb
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "wind.csv"
    >>> _ = path.write_bytes("\ufeffZeit;Wind\r\n0;10,5\r\n1;11,5\r\n".encode())
    >>> sb.loads.from_csv(sb.Beam.paper().assemble(), path).speed
    array([10.5, 11.5])
    """
    if speed_unit not in _SPEED_UNITS:
        raise InputError(f"speed_unit: must be one of {tuple(_SPEED_UNITS)}, got {speed_unit!r}")
    columns = {
        "time_column": integer("time_column", time_column, minimum=0),
        "speed_column": integer("speed_column", speed_column, minimum=0),
    }
    if delimiter is not None and (not isinstance(delimiter, str) or len(delimiter) != 1):
        raise InputError(f"delimiter: must be one character (' ' for whitespace), got {delimiter!r}")
    try:
        file = Path(path)
    except TypeError:
        raise InputError(f"path: expected a file path, got {type(path).__name__}") from None
    lines = _content_lines(file)
    if not lines:
        raise InputError(f"path: {file.name} holds no samples")
    separator = delimiter if delimiter is not None else _separator(lines, file.name)
    rows: list[list[float]] = []
    widths: dict[int, int] = {}  # fields per line → the first line with that many
    for position, (number, line) in enumerate(lines):
        fields = _fields(line, separator)
        try:
            row = [_number(fields[index], separator) for index in columns.values()]
        except (ValueError, IndexError) as exc:
            if position == 0 and _is_header(fields, separator):
                continue
            _refuse_line(exc, columns, fields, number, line, file.name, separator, position == 1 and not rows)
        if not np.isfinite(row).all():
            raise InputError(f"path: line {number} of {file.name} holds a NaN or infinite value: {line!r}")
        widths.setdefault(len(fields), number)
        if len(widths) > 1:
            (first, first_line), (other, other_line) = widths.items()
            raise InputError(
                f"path: line {other_line} of {file.name} has {other} columns but line {first_line} has "
                f"{first} (a decimal comma in a comma-separated file? quote such fields or separate "
                "the columns with ';')"
            )
        rows.append(row)
    if len(rows) < 2:
        raise InputError(f"path: {file.name} holds fewer than two samples")
    data = np.array(rows)
    t = data[:, 0] - data[0, 0]
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise InputError(f"path: time must increase, but sample {i + 1} of {file.name} does not")
    speed = data[:, 1] * _SPEED_UNITS[speed_unit]
    return wind_load(
        fe, t, speed, distribution, drag_coefficient, air_density, f"wind record {file.name}", "path"
    )


def _content_lines(file: Path) -> list[tuple[int, str]]:
    """``(line number, text)`` of the lines that are neither blank nor comments."""
    try:
        size = file.stat().st_size
        fits_in_memory("path", size, _PARSE_BYTES_PER_BYTE, f"reading {file.name}", "split the record")
        raw = file.read_bytes()
    except OSError as exc:
        raise InputError(f"path: cannot read {file} ({exc.strerror})") from None
    lines = []
    for number, line in enumerate(_decode(raw, file.name).splitlines(), start=1):
        content = line.split("#", 1)[0].strip()
        if content:
            lines.append((number, content))
    return lines


def _decode(raw: bytes, name: str) -> str:
    for mark, codec in _BYTE_ORDER_MARKS:
        if raw.startswith(mark):
            try:
                return raw.decode(codec).lstrip("\ufeff")
            except UnicodeDecodeError as exc:
                raise InputError(
                    f"path: {name} starts with a {codec.upper()} byte-order mark but is not "
                    f"{codec.upper()} text (byte {exc.start})"
                ) from None
    if b"\0" in raw:
        raise InputError(
            f"path: {name} holds NUL bytes: not a text file, or UTF-16/32 without a byte-order mark "
            "(save it as UTF-8)"
        )
    for codec in ("utf-8", "cp1252"):
        try:
            return raw.decode(codec)
        except UnicodeDecodeError:
            continue
    return raw.decode("latin-1")  # every byte is a character


def _line_separator(line: str) -> str:
    """The separator a line uses: the first of ``;``, tab, ``,`` it contains, except that a
    line of whitespace-separated words none of which starts or ends with a comma
    (``0 10,5``) uses whitespace (with decimal commas)."""
    if ";" in line:
        return ";"
    if "\t" in line:
        return "\t"
    words = line.split()
    if "," in line and (len(words) == 1 or any(w.startswith(",") or w.endswith(",") for w in words)):
        return ","
    return " "


def _separator(lines: list[tuple[int, str]], name: str) -> str:
    """The separator of the data lines (all but the first, which may be the header)."""
    data = lines[1:] or lines
    found: dict[str, int] = {}
    for number, line in data:
        found.setdefault(_line_separator(line), number)
    if len(found) > 1:
        (a, line_a), (b, line_b) = list(found.items())[:2]
        raise InputError(
            f"path: mixed column separators in {name}: line {line_a} uses {a!r}, line {line_b} "
            f"uses {b!r}; pass delimiter= to choose"
        )
    separator = next(iter(found))
    number, first = lines[0]
    if len(lines) > 1 and _line_separator(first) != separator:
        try:  # a header may use anything; a sample must use the data's separator
            [_number(field, _line_separator(first)) for field in _fields(first, _line_separator(first))]
        except ValueError:
            return separator
        raise InputError(
            f"path: mixed column separators in {name}: line {number} uses "
            f"{_line_separator(first)!r}, line {data[0][0]} uses {separator!r}; pass delimiter= to choose"
        )
    return separator


def _fields(line: str, separator: str) -> list[str]:
    if separator == " ":
        return line.split()
    return [field.strip() for field in next(csv.reader([line], delimiter=separator, skipinitialspace=True))]


def _number(field: str, separator: str) -> float:
    """A field as a float; a decimal comma is read unless the separator is a comma.

    Raises ``ValueError`` with the reason (a field the message can quote)."""
    if "," in field:
        if separator == ",":
            raise ValueError(f"{field!r}: a comma inside a field of a comma-separated file is ambiguous")
        if "." in field or field.count(",") > 1:
            raise ValueError(f"{field!r}: decimal and thousands separators are ambiguous")
        field = field.replace(",", ".")
    try:
        if "_" in field:  # float() would read '1_0' as 10
            raise ValueError
        return float(field)
    except ValueError:
        raise ValueError(f"{field!r} is not a number") from None


def _is_header(fields: list[str], separator: str) -> bool:
    """Whether a first line is a header: none of its fields is a number, and it has text."""
    return any(fields) and not any(_parses(field, separator) for field in fields)


def _parses(field: str, separator: str) -> bool:
    try:
        _number(field, separator)
    except ValueError:
        return False
    return True


def _refuse_line(exc, columns, fields, number, line, name, separator, after_header):
    if isinstance(exc, IndexError):
        column, index = max(columns.items(), key=lambda item: item[1])
        raise InputError(
            f"{column}: column {index} is beyond the {len(fields)} column(s) of line {number} of {name}"
        ) from None
    if after_header and _is_header(fields, separator):
        why = "only one header line is allowed"
    else:
        why = str(exc)
    raise InputError(
        f"path: line {number} of {name} is not a (time, speed) sample: {line!r} ({why})"
    ) from None
