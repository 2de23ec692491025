"""Space-type codes → space categories (thesis Table 7.1), overridable per import."""

from __future__ import annotations

from collections.abc import Mapping

from oil.floorplan.model import SpaceCategory

C = SpaceCategory

#: Thesis Table 7.1. Codes are matched after normalisation (upper case, '_' and runs of
#: blanks → one blank), so "P_CIRC" and "P CIRC" are the same type.
TABLE_7_1: Mapping[str, SpaceCategory] = {
    # Inaccessible
    "ELEC": C.INACCESSIBLE,
    "CMP SV": C.INACCESSIBLE,
    "CMPUTR": C.INACCESSIBLE,
    "U/M": C.INACCESSIBLE,
    "JAN CL": C.INACCESSIBLE,
    "FOODSV": C.INACCESSIBLE,
    "SHAFT": C.INACCESSIBLE,
    # Room
    "RES LO": C.ROOM,
    "OFF": C.ROOM,
    "CONF": C.ROOM,
    "STUDY": C.ROOM,
    "SECY/R": C.ROOM,
    "CLASS": C.ROOM,
    "LECT H": C.ROOM,
    # Common
    "RS LAB": C.COMMON,
    "OFF SV": C.COMMON,
    "CLA SV": C.COMMON,
    "M LAV": C.COMMON,
    "F LAV": C.COMMON,
    "LOUNGE": C.COMMON,
    "LAB SP": C.COMMON,
    "LOBBY": C.COMMON,
    "FOOD": C.COMMON,
    "EXHIB": C.COMMON,
    "RECREA": C.COMMON,
    # Corridor
    "LAB SV": C.CORRIDOR,
    "P CIRC": C.CORRIDOR,
    "CORR": C.CORRIDOR,
    # Vertical
    "ELEV": C.VERTICAL,
    "STAIR": C.VERTICAL,
}


def normalize_type_code(code: str) -> str:
    """A type code as Table 7.1 keys are written: upper case, ``_`` and blank runs → one blank.

    Parameters
    ----------
    code : str
        A source's space-type code.

    Returns
    -------
    str

    Examples
    --------
    >>> normalize_type_code("p_circ"), normalize_type_code("  Jan   cl ")
    ('P CIRC', 'JAN CL')
    """
    return " ".join(code.replace("_", " ").upper().split())


def categorize(
    code: str, overrides: Mapping[str, SpaceCategory | str] | None = None
) -> SpaceCategory:
    """Category of a space-type code: per-import ``overrides`` first, then Table 7.1,
    else ``Other`` (Table 7.1's "other unclassified types").

    Parameters
    ----------
    code : str
        A space-type code, matched after :func:`normalize_type_code`.
    overrides : mapping of type code to category (or its value), optional
        Per-import corrections of Table 7.1.

    Returns
    -------
    SpaceCategory

    Examples
    --------
    >>> categorize("P_CIRC").value, categorize("off").value, categorize("KIOSK").value
    ('corridor', 'room', 'other')
    >>> categorize("KIOSK", {"kiosk": "common"}).value
    'common'
    """
    key = normalize_type_code(code)
    if overrides:
        norm = {normalize_type_code(k): SpaceCategory(v) for k, v in overrides.items()}
        if key in norm:
            return norm[key]
    return TABLE_7_1.get(key, SpaceCategory.OTHER)
