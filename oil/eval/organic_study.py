"""The chapter-3 study behind ``oil eval organic``: its data and options as configuration
objects, and the result document assembled from :mod:`oil.eval.organic`.

Data come from the office-building simulator (:class:`SimBinds`) or a UJIIndoorLoc-format
file (:class:`UjiBinds`); :class:`OrganicEvalConfig` holds the filters compared (Fig. 3-7),
the p_e sweep (Fig. 3-8) and the prompting runs (Fig. 3-6).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from oil.eval.organic import (
    ERROR_MODELS,
    HELD_OUT,
    OrganicBinds,
    accuracy_sweep,
    filter_comparison,
    load_uji_binds,
)
from oil.organic.bind_filter import BindFilter

#: ``progress(description, total)`` opens a progress report; the value it yields is called
#: with the number of steps done since the last call.
Progress = Callable[[str, int], AbstractContextManager[Callable[[int], object]]]


@contextmanager
def _silent(description: str, total: int) -> Iterator[Callable[[int], object]]:
    yield lambda n: None


@dataclass(frozen=True, slots=True)
class SimBinds:
    """Correct binds on a simulated office building (:mod:`oil.sim`).

    Parameters
    ----------
    seed : int, default=0
        Seed of the building, the access points and the binds.
    floors, rooms_per_side : int, default=4, 10
        Size of the generated building.
    max_binds : int or None, default=None
        Number of binds (default: two per space of the building).
    binds_per_space : int or None, default=None
        Binds per room on average instead (thesis-like density); not with ``max_binds``.
    devices : tuple of str or None, default=None
        Device models that bind (default: the six thesis models).
    held_out : {"binds", "fresh"}, default="binds"
        Fig. 3-8 test scans from the training binds, or from extra binds no fingerprint holds.

    Examples
    --------
    >>> SimBinds(floors=1, rooms_per_side=3, binds_per_space=2).held_out
    'binds'
    >>> SimBinds(max_binds=10, binds_per_space=2)
    Traceback (most recent call last):
    ...
    ValueError: give binds_per_space or max_binds, not both
    """

    seed: int = 0
    floors: int = 4
    rooms_per_side: int = 10
    max_binds: int | None = None
    binds_per_space: int | None = None
    devices: tuple[str, ...] | None = None
    held_out: str = "binds"

    def __post_init__(self) -> None:
        from oil.sim.devices import THESIS_DEVICES

        if self.binds_per_space is not None and self.max_binds is not None:
            raise ValueError("give binds_per_space or max_binds, not both")
        if self.held_out not in ("binds", "fresh"):
            raise ValueError(f"held_out must be 'binds' or 'fresh', not {self.held_out!r}")
        if self.devices is not None:
            bad = [x for x in self.devices if x not in THESIS_DEVICES]
            if bad or not self.devices:
                raise ValueError(
                    f"unknown device(s) {bad}; choose from {', '.join(THESIS_DEVICES)}"
                )

    def load(self) -> OrganicBinds:
        """The binds (:func:`oil.sim.organic.simulated_organic_binds`)."""
        from oil.sim.building import generate_office_building
        from oil.sim.devices import THESIS_DEVICES
        from oil.sim.organic import simulated_organic_binds
        from oil.sim.rf import RFModel, place_access_points

        devices = THESIS_DEVICES
        if self.devices is not None:
            devices = {x: THESIS_DEVICES[x] for x in self.devices}
        b = generate_office_building(
            self.seed, floors=self.floors, rooms_per_side=self.rooms_per_side
        )
        rf = RFModel(b, place_access_points(b, seed=self.seed), seed=self.seed)
        n_spaces = sum(len(f.spaces) for f in b.floors)
        return simulated_organic_binds(
            b,
            rf,
            devices,
            n_binds=self.max_binds or 2 * n_spaces,
            seed=self.seed,
            binds_per_space=self.binds_per_space,
            held_out=self.held_out,
        )


@dataclass(frozen=True, slots=True)
class UjiBinds:
    """The organic stream of a UJIIndoorLoc-format file (:func:`oil.eval.organic.organic_binds`).

    Parameters
    ----------
    path : Path
        UJIIndoorLoc-format CSV(.gz).
    max_binds : int or None, default=None
        A random subset of the binds.
    seed : int, default=0
        Seed of the subset and the held-out binds.
    held_out : {"binds", "whole"}, default="binds"
        Fig. 3-8 test scans: every bind's odd-ranked scans, or whole binds kept out.
    held_out_fraction : float, default=0.15
        With ``held_out="whole"``: the share of binds held out, in (0, 1).

    Examples
    --------
    >>> UjiBinds(Path("trainingData.csv.gz"), held_out="whole").held_out_fraction
    0.15
    >>> UjiBinds(Path("x.csv"), held_out_fraction=1.0)
    Traceback (most recent call last):
    ...
    ValueError: held_out_fraction must be in (0, 1)
    """

    path: Path
    max_binds: int | None = None
    seed: int = 0
    held_out: str = "binds"
    held_out_fraction: float = 0.15

    def __post_init__(self) -> None:
        if self.held_out not in HELD_OUT:
            raise ValueError(f"held_out must be one of {HELD_OUT}, not {self.held_out!r}")
        if not 0 < self.held_out_fraction < 1:
            raise ValueError("held_out_fraction must be in (0, 1)")

    def load(self) -> OrganicBinds:
        """The binds (:func:`oil.eval.organic.load_uji_binds`)."""
        return load_uji_binds(
            self.path,
            max_binds=self.max_binds,
            seed=self.seed,
            held_out=self.held_out,
            held_out_fraction=self.held_out_fraction,
        )


@dataclass(frozen=True, slots=True)
class OrganicEvalConfig:
    """Options of the chapter-3 study.

    Parameters
    ----------
    p_error : float, default=0.1
        Share of erroneous binds in the Fig. 3-7 stream.
    error_model : {"building", "floor"}, default="building"
        Where an erroneous bind's space is drawn from.
    seed : int, default=0
        Seed of the streams and the prompting runs.
    method : {"thesis", "contrast"}, default="contrast"
        Filter of the headline precision/recall and of Fig. 3-8.
    d_stars : tuple of float, default=(12.0, 15.0)
        Thesis-method cut-offs compared in Fig. 3-7 (§3.2.2).
    margin, radius : float, default=3.0, 20.0
        Contrast margin (dB) and neighbour radius (m).
    local_binds : int or None, default=None
        Contrast method: nearest neighbours only until this many binds are local.
    support_fraction : float, default=0.025
        Contrast method: a bind's match is its k-th nearest bind, k = 1 + floor(f * n).
    neighbour_support : float or None, default=0.2
        Contrast method: the per-neighbour support ratio's quantile
        (``BindFilter(neighbour_support=q)``, in spaces of >= 20 binds); None: off.
    neighbour_outlier : float or None, default=3.0
        ... only for binds their space supports this many dB worse than its median bind
        (``BindFilter(neighbour_outlier=t)``); None: every bind.
    p_errors : tuple of float, default=(0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
        The Fig. 3-8 sweep (empty: skipped).
    n_test : int, default=1000
        Held-out scans per sweep point.
    localizer : {"thesis", "oil"}, default="thesis"
        Fig. 3-8 localizer (:func:`oil.eval.uji.make_localizer`).
    relabel : bool, default=False
        Fig. 3-8 also with rejected binds moved to their best-matching space.
    prompting_runs, grid : int, default=300, 100
        Fig. 3-6 runs per policy (0: skipped) and grid size.

    Examples
    --------
    >>> cfg = OrganicEvalConfig(d_stars=(12.0,), local_binds=24)
    >>> cfg.headline_filter
    'contrast_m3_k24'
    >>> sorted(cfg.filters())
    ['contrast_m3_k24', 'thesis_d12']
    """

    p_error: float = 0.1
    error_model: str = "building"
    seed: int = 0
    method: str = "contrast"
    d_stars: tuple[float, ...] = (12.0, 15.0)
    margin: float = 3.0
    radius: float = 20.0
    local_binds: int | None = None
    support_fraction: float = 0.025
    neighbour_support: float | None = 0.2
    neighbour_outlier: float | None = 3.0
    p_errors: tuple[float, ...] = (0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
    n_test: int = 1000
    localizer: str = "thesis"
    relabel: bool = False
    prompting_runs: int = 300
    grid: int = 100

    def __post_init__(self) -> None:
        if self.radius < 0 or self.margin < 0 or any(d <= 0 for d in self.d_stars):
            raise ValueError("radius, margin must be >= 0 and every d_star > 0")
        if any(not 0 <= v <= 1 for v in self.p_errors):
            raise ValueError("p_e values must be in [0, 1]")
        if self.error_model not in ERROR_MODELS:
            raise ValueError(f"error_model must be one of {ERROR_MODELS}")

    @property
    def contrast_name(self) -> str:
        return f"contrast_m{self.margin:g}" + (f"_k{self.local_binds}" if self.local_binds else "")

    @property
    def headline_filter(self) -> str:
        """Name of the filter behind the headline precision and recall."""
        d = self.d_stars[0] if self.d_stars else 12.0
        return f"thesis_d{d:g}" if self.method == "thesis" else self.contrast_name

    def chosen_filter(self) -> BindFilter:
        """The filter of the headline and of Fig. 3-8."""
        return BindFilter(
            d_star=self.d_stars[0] if self.d_stars else 12.0,
            radius=self.radius,
            method=self.method,
            margin=self.margin,
            local_binds=self.local_binds,
            support_fraction=self.support_fraction,
            neighbour_support=self.neighbour_support,
            neighbour_outlier=self.neighbour_outlier,
        )

    def filters(self) -> dict[str, BindFilter]:
        """The filters of Fig. 3-7: one thesis filter per d*, then the contrast filter."""
        out = {f"thesis_d{d:g}": BindFilter(d_star=d, radius=self.radius) for d in self.d_stars}
        out[self.contrast_name] = BindFilter(
            method="contrast",
            radius=self.radius,
            margin=self.margin,
            local_binds=self.local_binds,
            support_fraction=self.support_fraction,
            neighbour_support=self.neighbour_support,
            neighbour_outlier=self.neighbour_outlier,
        )
        return out


def _data_fields(data: SimBinds | UjiBinds) -> dict[str, Any]:
    """What the result document records of its data (the command's former option names)."""
    if isinstance(data, SimBinds):
        return {
            "data": "sim",
            "data_name": "sim",
            "binds_per_space_option": data.binds_per_space,
            "sim_devices": ",".join(data.devices) if data.devices is not None else None,
            "sim_held_out": data.held_out,
            "uji_held_out": None,
            "uji_held_out_fraction": None,
        }
    return {
        "data": str(data.path),
        "data_name": "uji",
        "binds_per_space_option": None,
        "sim_devices": None,
        "sim_held_out": None,
        "uji_held_out": data.held_out,
        "uji_held_out_fraction": data.held_out_fraction if data.held_out == "whole" else None,
    }


def _headline(
    cfg: OrganicEvalConfig, data: SimBinds | UjiBinds, ob: OrganicBinds, comp: dict[str, Any]
) -> dict[str, Any]:
    """The document's head: the data, the settings, the headline filter's precision and
    recall, and every filter's results (``comp``, of :func:`filter_comparison`)."""
    head = cfg.headline_filter
    return {
        **_data_fields(data),
        "n_binds": ob.n_binds,
        "n_spaces": len(ob.space_names),
        "p_error": cfg.p_error,
        "error_model": cfg.error_model,
        "seed": cfg.seed,
        "method": cfg.method,
        "headline_filter": head,
        "localizer": cfg.localizer,
        "n_test_scans": len(ob.test_rssi),
        "local_binds": cfg.local_binds,
        "support_fraction": cfg.support_fraction,
        "neighbour_support": cfg.neighbour_support,
        "neighbour_outlier": cfg.neighbour_outlier,
        "mean_binds_per_bound_space": ob.n_binds / max(len(set(ob.space.tolist())), 1),
        "precision": comp[head]["precision"],
        "recall": comp[head]["recall"],
        "filters": comp,
    }


def evaluate_organic(
    cfg: OrganicEvalConfig,
    data: SimBinds | UjiBinds,
    *,
    binds: OrganicBinds | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Figures 3-6, 3-7 and 3-8 of ``data`` under ``cfg``: the result document.

    Parameters
    ----------
    cfg : OrganicEvalConfig
    data : SimBinds or UjiBinds
    binds : OrganicBinds, optional
        ``data.load()``, when already loaded.
    progress : callable, optional
        ``progress(label, total)``: a context manager giving a per-step callback.

    Returns
    -------
    dict
        The headline ``precision``/``recall`` (filter ``headline_filter``), every filter's
        curve under ``filters``, the sweep under ``accuracy``, the prompting curves under
        ``prompting``.

    Examples
    --------
    >>> from oil.eval.organic import organic_binds
    >>> from oil.eval.uji import UJIData
    >>> cfg = OrganicEvalConfig(p_errors=(), prompting_runs=0)
    >>> doc = evaluate_organic(cfg, UjiBinds(Path("toy.csv")),
    ...                        binds=organic_binds(UJIData.example_pairs()))
    >>> doc["n_binds"], doc["headline_filter"], sorted(doc["filters"])
    (4, 'contrast_m3', ['contrast_m3', 'thesis_d12', 'thesis_d15'])
    """
    from oil.sim.organic import prompting_curves

    bar = progress or _silent
    ob = binds if binds is not None else data.load()
    filters = cfg.filters()
    with bar("Fig. 3-7 filters", len(filters)) as step:
        comp = filter_comparison(ob, cfg.p_error, cfg.error_model, filters, cfg.seed, progress=step)
    result = _headline(cfg, data, ob, comp)
    if cfg.p_errors:
        with bar("Fig. 3-8 p_e sweep", len(cfg.p_errors)) as step:
            acc = accuracy_sweep(
                ob,
                list(cfg.p_errors),
                cfg.error_model,
                cfg.chosen_filter(),
                cfg.seed,
                cfg.n_test,
                cfg.localizer,
                progress=step,
                relabel=cfg.relabel,
            )
        result["accuracy"] = acc
        for key in ("accuracy_no_filter", "accuracy_filter", "accuracy_oracle"):
            result[key] = {f"{r['p_error']:g}": r[key] for r in acc}
    if cfg.prompting_runs > 0:
        with bar("Fig. 3-6 prompting", 4 * cfg.prompting_runs) as step:
            pr = prompting_curves(cfg.prompting_runs, cfg.grid, seed=cfg.seed, progress=step)
        result["prompting"] = pr
        result["prompts_to_80pct_coverage"] = pr["prompts_to_80pct_coverage"]
    return result
