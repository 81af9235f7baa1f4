"""Reading a TOML file (a scenario, a campaign) that may be hostile: a reason for every refusal, never a
traceback or a hang.

Every parser error becomes a :class:`TomlFileError` with the reason, which the caller turns into its own
error naming the file (:class:`cosim.config.ScenarioError`, exit status 2): a file too large, not UTF-8
(UTF-16 and UTF-32 are named), a line too long, nesting too deep, tomllib's recursion limit, Python's
integer-digits limit.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["TomlFileError", "read_toml", "nested_too_deep", "MAX_FILE_BYTES", "MAX_LINE_CHARS", "MAX_NESTING"]

MAX_FILE_BYTES = 4 * 1024 * 1024  # a scenario or campaign is a few kB
MAX_LINE_CHARS = 16_384  # tomllib's dotted keys cost O(parts^2): a 100 kB one took over a minute
MAX_NESTING = 8  # the deepest a valid file goes is 4 (sensor.gaps_h = [[0, 1]], a [[grid]] of lists)
_UTF16_32_BOMS = (b"\xff\xfe\x00\x00", b"\x00\x00\xfe\xff", b"\xff\xfe", b"\xfe\xff")


class TomlFileError(ValueError):
    """A TOML file that cannot be read as one: the reason (the caller names the file)."""


def read_toml(path: Path) -> tuple[dict[str, Any], str]:
    """Read and parse a TOML file defensively: its size, encoding, line lengths and nesting depth are checked,
    and every parser error (including recursion and Python's integer-digits limit) is a :class:`TomlFileError`.

    Returns the parsed document and its text.
    """
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise TomlFileError(f"cannot read the file: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise TomlFileError(f"larger than {MAX_FILE_BYTES // 2**20} MiB: not read (a scenario is a few kB)")
    if raw.startswith(_UTF16_32_BOMS):
        raise TomlFileError("encoded as UTF-16 or UTF-32 (it starts with a byte-order mark): save it as UTF-8")
    raw = raw.removeprefix(b"\xef\xbb\xbf")  # a UTF-8 byte-order mark (some editors write one) means nothing
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TomlFileError(f"not a text file (byte {exc.start} is not UTF-8): it must be TOML in UTF-8") from None
    for number, line in enumerate(text.splitlines(), 1):
        if len(line) > MAX_LINE_CHARS:
            raise TomlFileError(f"line {number} is {len(line)} characters long (at most {MAX_LINE_CHARS})")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TomlFileError(f"not valid TOML: {exc}") from None
    except RecursionError:
        raise TomlFileError(f"not valid here: arrays or tables nested too deeply (at most {MAX_NESTING})") from None
    except (ValueError, MemoryError) as exc:  # e.g. an integer of more than 4300 digits
        raise TomlFileError(f"not valid here: {str(exc).split(';')[0]}") from None
    where = nested_too_deep(data)
    if where is not None:
        raise TomlFileError(f"{where}: nested more than {MAX_NESTING} deep (arrays or tables)")
    return data, text


def nested_too_deep(value: Any, limit: int = MAX_NESTING) -> str | None:
    """The key path at which ``value`` (parsed TOML) nests deeper than ``limit`` arrays or tables, or None."""
    stack: list[tuple[Any, str, int]] = [(value, "", 0)]
    while stack:
        item, where, depth = stack.pop()
        if depth > limit:
            return where or "the document"
        if isinstance(item, dict):
            stack.extend((v, f"{where}.{k}" if where else str(k), depth + 1) for k, v in item.items())
        elif isinstance(item, list):
            stack.extend((v, f"{where}[{i}]", depth + 1) for i, v in enumerate(item))
    return None
