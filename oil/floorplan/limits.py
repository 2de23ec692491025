"""What a floor plan may hold so every layer can store, name and serve it.

One set of limits for importing a plan, for the server's path parameters and for binds:
a space that imports can always be bound by name, and a building or floor name is always
usable as one URL path segment.

* Names (building, floor, space): 1 to :data:`MAX_NAME_LENGTH` characters, not only
  white space, no control characters (C0, DEL, C1: a NUL cannot be stored in PostgreSQL
  text, the others break headers and logs). Building and floor names appear as URL path
  segments, so they also may not contain ``/`` or ``..``; space names travel only in
  bodies (the mall's spaces are named ``{floor}/{unit}``).
* Type codes: at most :data:`MAX_TYPE_CODE_LENGTH` characters, no control characters.
* Floor levels: integers in [-:data:`MAX_ABS_LEVEL`, :data:`MAX_ABS_LEVEL`]; elevations:
  finite metres within :data:`MAX_ABS_ELEVATION`.
"""

from __future__ import annotations

import math
import re
from typing import Literal

MAX_NAME_LENGTH = 200
MAX_TYPE_CODE_LENGTH = 64
MAX_ABS_LEVEL = 1000
MAX_ABS_ELEVATION = 10_000.0

#: Control characters: C0, DEL and C1.
CONTROL_CHARS = r"\x00-\x1f\x7f-\x9f"
_CONTROL = re.compile(f"[{CONTROL_CHARS}]")
#: A regular expression for names without control characters (pydantic, FastAPI).
NAME_PATTERN = f"^[^{CONTROL_CHARS}]+$"
#: Names that are also URL path segments (buildings, floors): no ``/`` either.
SEGMENT_PATTERN = f"^[^{CONTROL_CHARS}/]+$"

NameKind = Literal["building", "floor", "space"]


def name_problem(name: object, kind: NameKind) -> str | None:
    """Why ``name`` is not acceptable as the name of a ``kind``, or None.

    Parameters
    ----------
    name : object
        The candidate name.
    kind : {"building", "floor", "space"}
        Building and floor names are URL path segments too: no ``/`` or ``..``.

    Returns
    -------
    str or None
        The problem, worded for an import report; None if the name is fine.

    Examples
    --------
    >>> name_problem("32-G825", "space") is None
    True
    >>> name_problem("商场一楼", "floor") is None
    True
    >>> name_problem("F1/shop", "floor")
    "floor name 'F1/shop' contains '/'"
    >>> name_problem("   ", "building")
    'building name is empty or white space'
    """
    if not isinstance(name, str):
        return f"{kind} name must be a string, not {type(name).__name__}"
    if not name.strip():
        return f"{kind} name is empty or white space"
    if len(name) > MAX_NAME_LENGTH:
        return f"{kind} name has {len(name)} characters; at most {MAX_NAME_LENGTH} are allowed"
    bad = _CONTROL.search(name)
    if bad is not None:
        return f"{kind} name {name!r} contains the control character U+{ord(bad.group()):04X}"
    if kind != "space":
        for part in ("/", ".."):
            if part in name:
                return f"{kind} name {name!r} contains {part!r}"
    return None


def type_code_problem(code: object) -> str | None:
    """Why ``code`` is not acceptable as a space's type code, or None.

    Parameters
    ----------
    code : object

    Returns
    -------
    str or None
        The problem; None if the code is fine.

    Examples
    --------
    >>> type_code_problem("LAB SP") is None
    True
    >>> type_code_problem("x" * 65)
    'type code has 65 characters; at most 64 are allowed'
    """
    if not isinstance(code, str):
        return f"type code must be a string, not {type(code).__name__}"
    if len(code) > MAX_TYPE_CODE_LENGTH:
        return f"type code has {len(code)} characters; at most {MAX_TYPE_CODE_LENGTH} are allowed"
    bad = _CONTROL.search(code)
    if bad is not None:
        return f"type code {code!r} contains the control character U+{ord(bad.group()):04X}"
    return None


def level_problem(level: object) -> str | None:
    """Why ``level`` is not an acceptable floor level, or None.

    Parameters
    ----------
    level : object

    Returns
    -------
    str or None
        The problem; None for an integer within ±1000.

    Examples
    --------
    >>> level_problem(-2) is None
    True
    >>> level_problem(10**20)
    'level 100000000000000000000 is outside [-1000, 1000]'
    """
    if isinstance(level, bool) or not isinstance(level, int):
        return f"level must be an integer, not {level!r}"
    if not -MAX_ABS_LEVEL <= level <= MAX_ABS_LEVEL:
        return f"level {level} is outside [-{MAX_ABS_LEVEL}, {MAX_ABS_LEVEL}]"
    return None


def elevation_problem(elevation: object) -> str | None:
    """Why ``elevation`` is not an acceptable floor elevation (metres), or None.

    Parameters
    ----------
    elevation : object

    Returns
    -------
    str or None
        The problem; None for a finite number of metres within the limit.

    Examples
    --------
    >>> elevation_problem(3.5) is None
    True
    >>> elevation_problem(float("nan"))
    'elevation must be a finite number of metres, not nan'
    """
    if isinstance(elevation, bool) or not isinstance(elevation, int | float):
        return f"elevation must be a number of metres, not {elevation!r}"
    if not math.isfinite(elevation):
        return f"elevation must be a finite number of metres, not {elevation!r}"
    if abs(elevation) > MAX_ABS_ELEVATION:
        return f"elevation {elevation:g} m is outside ±{MAX_ABS_ELEVATION:g} m"
    return None
