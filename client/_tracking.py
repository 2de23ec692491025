"""``DeviceTracker``: the route-network HMM (thesis ch. 8) online on the device.

Built by :meth:`client.OilDevice.track` from the cached route network; the state graph is
built once per network version and kept in the device's cache directory, so a restart
loads it instead of rebuilding it. Motions (unit motions, or a sensor log through a fitted
motion labeller) advance the decoder; WiFi scans are localized on the device and enter as
an extra emission factor on the states of the spaces they point at, so that radio and
motion cover each other's weak spots. Nothing here touches the network.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from client._localizer import LocalizeResult, ScanInput
    from oil.matching.model import MatchConfig
    from oil.matching.states import StateGraph, StateParams
    from oil.matching.tracker import Estimate, OnlineTracker, Trajectory
    from oil.matching.wifi import CellWiFiModel
    from oil.motion.labeller import MotionLabeller
    from oil.motion.segmentation import UnitMotion
    from oil.motion.sensor_log import SensorLog
    from oil.routes.network import RouteNetwork


class DeviceTracker:
    """Online trajectory matching of one walk in one building, fused with WiFi.

    Parameters
    ----------
    building : str
        The building walked in (its route network is ``network``).
    network : RouteNetwork
        The building's route network (the device's cached copy).
    localize : callable
        Scan -> :class:`~client.LocalizeResult`, the device's localizer.
    cache_dir : str or Path, optional
        Where the state graph is kept between runs (built once per network version).
    config : MatchConfig, optional
        The matcher's parameters (default ``MatchConfig()``: the thesis's model with the
        bends scored; ``MatchConfig.thesis()``: the thesis's own).
    floor : str, optional
        A known start floor (thesis §8.4.5); default: unknown.
    state_params : StateParams, optional
        The state model (default ``StateParams()``: express edges also through bends;
        ``StateParams.thesis()`` with ``MatchConfig.thesis()``: the thesis's model).
    wifi_weight : float, default=1.0
        Exponent on the WiFi factor (0 switches WiFi fusion off).
    wifi_floor : float, default=0.01
        Probability given to spaces outside the localizer's top candidates, so that one
        wrong scan cannot rule the true state out.
    cells : mapping of str to CellWiFiModel, optional
        Per floor, the WiFi emission over its cells (:meth:`client.OilDevice.cell_wifi_model`):
        a scan's factor on a state of such a floor is then the emission at the cell
        nearest the state's end (finer than its space), on other floors ``log
        wifi_floor``; without it (default) the room localizer's factor.

    Examples
    --------
    >>> from client import LocalizeResult
    >>> from oil.motion.segmentation import UnitMotion
    >>> from oil.routes.build import build_route_network
    >>> from oil.sim.building import generate_office_building
    >>> net = build_route_network(generate_office_building(seed=1, floors=2, rooms_per_side=1,
    ...                                                    stairwells=1))
    >>> wifi = LocalizeResult("B1", "F2", "B2-02", 0.9, None, False, None,
    ...                       (("B1", "B2-02", 0.9),), None, localization=None)
    >>> tr = DeviceTracker("B1", net, localize=lambda scan: wifi)  # a stand-in localizer
    >>> tr.add_scan({"aa:bb:cc:dd:ee:01": -50}).space
    'B2-02'
    >>> e = tr.add_motions(UnitMotion("DoorOpen", 0.0, 1.5, ""))  # the scan's factor attaches
    >>> e.floor, e.space
    ('F2', 'B2-02')
    """

    def __init__(
        self,
        building: str,
        network: RouteNetwork,
        *,
        localize: Callable[[ScanInput], LocalizeResult],
        cache_dir: str | Path | None = None,
        config: MatchConfig | None = None,
        floor: str | None = None,
        state_params: StateParams | None = None,
        wifi_weight: float = 1.0,
        wifi_floor: float = 0.01,
        cells: Mapping[str, CellWiFiModel] | None = None,
    ) -> None:
        import numpy as np

        from oil.matching.states import cached_state_graph
        from oil.matching.tracker import OnlineTracker

        if wifi_weight < 0:
            raise ValueError(f"wifi_weight must be >= 0, got {wifi_weight}")
        if not 0 < wifi_floor < 1:
            raise ValueError(f"wifi_floor must be in (0, 1), got {wifi_floor}")
        self.building = building
        self.wifi_weight = wifi_weight
        self.wifi_floor = wifi_floor
        self._localize = localize
        self.graph: StateGraph = cached_state_graph(network, cache_dir, state_params)
        self.tracker: OnlineTracker = OnlineTracker(self.graph, config)
        if floor is not None:
            floors = sorted(set(self.graph.floor.astype(str).tolist()))
            if floor not in floors:
                raise ValueError(f"no floor {floor!r} in {building!r}; its floors: {floors}")
            self.tracker.reset(self.tracker.model.prior(floor=floor))
        self._spaces, self._space_of_state = np.unique(
            self.graph.space.astype(str), return_inverse=True
        )
        self._pending: np.ndarray | None = None
        self._cells = self._cell_index(cells or {})
        self._end: float | None = None  #: when the last motion added ended (s)
        self._t0: float | None = None  #: the first sensor log's start: the time base

    @property
    def n_states(self) -> int:
        return int(self.graph.n_states)

    def add_motions(self, motions: UnitMotion | Sequence[UnitMotion]) -> Estimate:
        """Advance the decode by unit motions; a WiFi factor held since the last scan
        attaches to the last of them. Returns the causal (filtered) estimate."""
        items = [motions] if not isinstance(motions, Sequence) else list(motions)
        if not items:
            return self.tracker.current
        self._end = _checked(items, self._end)
        extra, self._pending = self._pending, None
        return self.tracker.update(items, extra_log_emis=extra)

    def add_sensor_log(self, log: SensorLog, labeller: MotionLabeller) -> Estimate:
        """Label ``log`` with a fitted motion labeller, segment it into unit motions
        (§8.2.6) and advance the decode by them. Times count from the first log's start,
        so a later log continues the walk (one that overlaps the last is refused)."""
        from oil.motion.segmentation import segment

        table = labeller.features(log)
        labels = labeller.predict_table(table)
        t0 = log.t0 if self._t0 is None else self._t0
        estimate = self.add_motions(segment(labels, table.frame_t - t0))
        self._t0 = t0
        return estimate

    def _cell_index(
        self, cells: Mapping[str, CellWiFiModel]
    ) -> list[tuple[CellWiFiModel, np.ndarray, np.ndarray]]:
        """Per floor with cells: its model, its states and each state's nearest cell."""
        import numpy as np
        from scipy.spatial import cKDTree

        xy = self.graph.node_xy[self.graph.dst_node]
        out = []
        for fl, model in cells.items():
            states = np.flatnonzero(self.graph.floor.astype(str) == fl)
            if len(states) and model.n_cells:
                near = cKDTree(model.fingerprints.xy).query(xy[states])[1]
                out.append((model, states, np.asarray(near)))
        return out

    def cell_log_factor(self, scan: ScanInput) -> np.ndarray | None:
        """log p(scan | state) up to a constant from the floors' cell fingerprints (see
        ``cells``), to the power ``wifi_weight``; None without cells or weight."""
        import numpy as np

        from client._localizer import scan_mapping

        if self.wifi_weight == 0 or not self._cells:
            return None
        m = scan_mapping(scan)
        reading = (list(m), np.array(list(m.values()), float))
        factor = np.full(self.n_states, np.log(self.wifi_floor))
        for model, states, near in self._cells:
            ll = model.log_emission(model.batch([reading]))[0]
            factor[states] = np.maximum(ll[near], np.log(self.wifi_floor))
        out: np.ndarray = self.wifi_weight * factor
        return out

    def add_scan(self, scan: ScanInput) -> LocalizeResult:
        """Localize ``scan`` on the device and hold its factor for the next motions (from
        the cell fingerprints when the tracker has them, else from the localizer)."""
        res = self._localize(scan)
        factor = self.cell_log_factor(scan) if self._cells else self.wifi_log_factor(res)
        if factor is not None:
            self._pending = factor if self._pending is None else self._pending + factor
        return res

    def wifi_log_factor(self, result: LocalizeResult) -> np.ndarray | None:
        """log p(scan | state) up to a constant, from a localize result's candidates:
        each state takes its space's posterior (at least ``wifi_floor``), to the power
        ``wifi_weight``. None when the scan says nothing about this building."""
        import numpy as np

        if self.wifi_weight == 0 or result.unknown:
            return None
        probs = np.full(len(self._spaces), self.wifi_floor)
        idx = {s: i for i, s in enumerate(self._spaces.tolist())}
        hit = False
        for b, space, p in result.top_k:
            i = idx.get(space)
            if b == self.building and i is not None:
                probs[i] = max(probs[i], float(p))
                hit = True
        if not hit:
            return None
        factor: np.ndarray = self.wifi_weight * np.log(probs)[self._space_of_state]
        return factor

    def finish(self) -> Estimate:
        """Commit motions held back for possible merging (the walk has ended)."""
        return self.tracker.flush()

    @property
    def current(self) -> Estimate:
        """The forward filter's estimate now (time, state, x, y, floor, space, p)."""
        return self.tracker.current

    def trajectory(self, hz: float = 3.0) -> Trajectory:
        """The smoothed trajectory so far: rows (time, x, y, floor, space, probability)
        at ``hz``, and ``to_geojson()``."""
        return self.tracker.trajectory(hz)


#: Slack on "starts before the last one ended" (float noise of segment boundaries).
_ORDER_SLACK_S = 1e-6


def _checked(motions: Sequence[UnitMotion], end: float | None) -> float | None:
    """Check unit motions before the decoder takes them: finite times, each ending no
    earlier than it starts and starting no earlier than the last one ended (in time order,
    without overlap: the decoder has no way back), a finite turn or none. A ``ValueError``
    naming the motion; nothing is taken from a refused batch. The new last end."""
    import math

    for i, m in enumerate(motions):
        start, stop = float(m.start_s), float(m.end_s)
        what = f"motion {i} ({m.label!r}, {start} to {stop} s)"
        if not (math.isfinite(start) and math.isfinite(stop)):
            raise ValueError(f"{what}: start_s and end_s must be finite")
        if stop < start:
            raise ValueError(f"{what}: ends before it starts")
        if end is not None and start < end - _ORDER_SLACK_S:
            raise ValueError(
                f"{what}: starts before the previous motion ended ({end} s); motions go in "
                "time order, without overlap"
            )
        yaw = getattr(m, "yaw_change_deg", None)
        if yaw is not None and not math.isfinite(float(yaw)):
            raise ValueError(f"{what}: yaw_change_deg must be finite or None, got {yaw}")
        end = stop
    return end
