"""Length units of floor-plan sources. OIL stores metres."""

from __future__ import annotations

from oil.floorplan.errors import FloorPlanError

#: Metres per unit for the names accepted by ``units=`` parameters.
UNITS: dict[str, float] = {
    "m": 1.0,
    "metre": 1.0,
    "metres": 1.0,
    "meter": 1.0,
    "meters": 1.0,
    "ft": 0.3048,
    "foot": 0.3048,
    "feet": 0.3048,
    "cm": 0.01,
    "mm": 0.001,
    "in": 0.0254,
    "inch": 0.0254,
}


def metres_per_unit(units: str | float) -> float:
    """Scale factor of ``units`` ("m", "ft", ... or a positive float metres-per-unit).

    Parameters
    ----------
    units : str or float
        A name of :data:`UNITS` (any case), or a number of metres per unit.

    Returns
    -------
    float
        Metres per unit.

    Raises
    ------
    FloorPlanError
        ``invalid-units``: an unknown name, or a number that is not positive and finite.

    Examples
    --------
    >>> metres_per_unit("ft"), metres_per_unit("M"), metres_per_unit(0.5)
    (0.3048, 1.0, 0.5)
    >>> metres_per_unit("furlong")
    Traceback (most recent call last):
    ...
    oil.floorplan.errors.FloorPlanError: unknown units 'furlong'; ...
    """
    if isinstance(units, bool):
        raise FloorPlanError(
            "units must be a name or a number", code="invalid-units", field="units"
        )
    if isinstance(units, (int, float)):
        scale = float(units)
    else:
        key = str(units).strip().lower()
        if key in UNITS:
            return UNITS[key]
        try:
            scale = float(key)
        except ValueError:
            raise FloorPlanError(
                f"unknown units {units!r}; use one of {sorted(set(UNITS))} or a number of "
                "metres per unit",
                code="invalid-units",
                field="units",
            ) from None
    if not (scale > 0 and scale < float("inf")):
        raise FloorPlanError(
            f"units must be a positive finite number, got {units!r}",
            code="invalid-units",
            field="units",
        )
    return scale
