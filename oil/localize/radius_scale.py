"""A device's own radius scale, learned online from its binds (beyond the thesis, issue 16).

The uncertainty radius (:mod:`oil.localize.uncertainty`) is a quantile regression on
per-scan signals, fitted over many phones: it ranks the scans of one phone well, but the
*level* of the error is a property of the phone (an unusual antenna, a different subset of
APs heard), so its coverage varies per phone (0.16-0.94 at 68 % on UJIIndoorLoc). A device
can learn that level itself: at a bind the truth is known — the position of the bound
space — so the localization made just before the bind has a known error ``e`` and radius
``r``. Each bind adds the residual ``s = log(1 + e) - log(1 + r_0.68)`` (the radius model's
own log scale), and the device's radii become

``radius' = expm1(log(1 + radius) + shift)``,
``shift = n / (n + prior_binds) * quantile_0.68(s_1..s_n)``

(a split-conformal shift at the 68 % level over the device's last ``window`` binds, shrunk
towards the population model, shift 0, while there are few). One shift serves both levels:
the error level is one property of the device, and a 95 % quantile of a handful of binds
would be noise. With ``per_level=True`` each level gets its own quantile of its own
residuals instead.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

#: The level whose residuals set the shared shift.
SCALE_LEVEL = 0.68


def _quantile(values: list[float], q: float) -> float:
    """The ``q`` quantile, linear between order statistics (numpy's default); pure Python
    so that the SDK's device state loads without numpy."""
    v = sorted(values)
    h = (len(v) - 1) * q
    lo = math.floor(h)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (h - lo) * (v[hi] - v[lo])


@dataclass
class DeviceRadiusScale:
    """Online per-device shift of the uncertainty radius, from the device's own binds.

    Parameters
    ----------
    prior_binds : float, default=5.0
        Shrinkage: with ``n`` binds the shift is ``n / (n + prior_binds)`` of the binds'
        quantile (0: trust the binds alone).
    window : int, default=100
        Only the last ``window`` binds count (a device's conditions drift).
    per_level : bool, default=False
        Each level's own residual quantile (True) instead of one shift from the 68 % level.
    residuals : dict of float to list of float
        Per level, ``log(1 + error) - log(1 + radius)`` of each bind, oldest first.

    Examples
    --------
    A device whose errors run at twice its radius, bind after bind:

    >>> sc = DeviceRadiusScale(prior_binds=0.0)
    >>> for _ in range(10):
    ...     sc.observe(error=9.0, radii={0.68: 4.0, 0.95: 9.0})
    >>> round(sc.shift(0.68), 3), round(sc.apply(4.0, 0.68), 1)
    (0.693, 9.0)
    >>> DeviceRadiusScale.from_dict(sc.to_dict()).n_binds
    10
    """

    prior_binds: float = 5.0
    window: int = 100
    per_level: bool = False
    residuals: dict[float, list[float]] = field(default_factory=dict)

    @property
    def n_binds(self) -> int:
        """Binds observed (within the window)."""
        return len(self.residuals.get(SCALE_LEVEL, []))

    def observe(self, error: float, radii: Mapping[float, float | None]) -> None:
        """Add one bind: the error (m) of the localization just before it and that
        localization's radius at each level (None or NaN: that level is skipped).

        Parameters
        ----------
        error : float
            Distance (m) from the localization to the bound space's position.
        radii : mapping of float to float or None
            The localization's population radius (m) per level (0.68 is needed for the
            shared shift).
        """
        if not math.isfinite(error) or error < 0:
            return
        for level, r in radii.items():
            if r is None or not math.isfinite(r):
                continue
            s = self.residuals.setdefault(float(level), [])
            s.append(math.log1p(error) - math.log1p(max(r, 0.0)))
            del s[: max(len(s) - self.window, 0)]

    def shift(self, level: float = SCALE_LEVEL) -> float:
        """The shift of ``log(1 + radius)`` at ``level`` (0 before any bind).

        Parameters
        ----------
        level : float, default=0.68
            The radius level.

        Returns
        -------
        float
            ``n / (n + prior_binds) * quantile(residuals)`` (see the module doc).
        """
        key = float(level) if self.per_level else SCALE_LEVEL
        s = self.residuals.get(key, [])
        if not s:
            return 0.0
        q = _quantile(s, key)
        return len(s) / (len(s) + self.prior_binds) * q

    def shifts(self, levels: tuple[float, ...] = (0.68, 0.95)) -> dict[float, float]:
        """:meth:`shift` at each of ``levels`` (what a result carries).

        Parameters
        ----------
        levels : tuple of float, default=(0.68, 0.95)
            The radius levels.

        Returns
        -------
        dict of float to float
            Level to shift.
        """
        return {lv: self.shift(lv) for lv in levels}

    def apply(self, radius: float | None, level: float = SCALE_LEVEL) -> float | None:
        """The device's radius for a population ``radius`` (m) at ``level``.

        Parameters
        ----------
        radius : float or None
            The radius model's radius (:meth:`Localization.radius`).
        level : float, default=0.68
            Its level.

        Returns
        -------
        float or None
            ``expm1(log1p(radius) + shift(level))``; None for None.
        """
        if radius is None:
            return None
        return max(math.expm1(math.log1p(max(radius, 0.0)) + self.shift(level)), 0.0)

    def to_dict(self) -> dict[str, object]:
        """JSON-able form (:meth:`from_dict` inverts it)."""
        return {
            "prior_binds": self.prior_binds,
            "window": self.window,
            "per_level": self.per_level,
            "residuals": {str(k): list(v) for k, v in self.residuals.items()},
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, object]) -> DeviceRadiusScale:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        doc : mapping
            A :meth:`to_dict` document.

        Returns
        -------
        DeviceRadiusScale
            The same scale.
        """
        res = doc.get("residuals", {})
        assert isinstance(res, Mapping)
        prior = doc.get("prior_binds", 5.0)
        window = doc.get("window", 100)
        assert isinstance(prior, (int, float)) and isinstance(window, int)
        return cls(
            prior_binds=float(prior),
            window=window,
            per_level=bool(doc.get("per_level", False)),
            residuals={float(k): [float(x) for x in v] for k, v in res.items()},
        )
