"""When to ask a user for a bind (thesis §3.1.2, Algorithm 1), what to suggest, and an
adaptive per-user prompt rate (beyond the thesis, after its own suggestion in §3.3.2).

:class:`Algorithm1` is the thesis's stability/instability counter machine verbatim. The
thesis gives no numeric values for C_s^max, C_i^max and n*; the defaults here (3, 3, 0)
are ours and documented in docs/organic.md.

:class:`Prompter` is what a client runs per user: Algorithm 1, the suggestion ("bind here"
or "bind a nearby unbound space": the unbound spaces of the current Voronoi cell, nearest
first), the "don't ask again" windows (5 minutes / 4 hours, §3.1.2) and an adaptive rate:
after a prompt is ignored the next one is held back for ``backoff * 2**(ignored-1)``
seconds (at most ``max_backoff``); a bind that helped (a new space covered, or an accepted
bind) resets the back-off, so contributors whose binds help keep being asked.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field

SNOOZE_SHORT_S = 5 * 60.0  # §3.1.2: "5 minutes"
SNOOZE_LONG_S = 4 * 3600.0  # §3.1.2: "4 hours"
BIND_HERE = "bind_here"
BIND_NEARBY = "bind_nearby"


class Algorithm1:
    """Algorithm 1: decide from a stream of location estimates whether to prompt.

    Parameters
    ----------
    c_s_max : int, default=3
        Stability threshold C_s^max (prompt for coverage only when the estimate is stable).
    c_i_max : int, default=3
        Instability threshold C_i^max (prompt for accuracy when estimates keep changing).
    n_star : int, default=0
        Spatial-uncertainty threshold n*: prompt when n(l) > n*.

    Examples
    --------
    A stable estimate in a space whose Voronoi cell holds 3 unbound spaces prompts once
    the estimate has been stable long enough:

    >>> alg = Algorithm1(c_s_max=2)
    >>> [alg.step("kitchen", 3) for _ in range(4)], alg.reason
    ([False, False, False, True], 'uncertainty')
    """

    def __init__(self, c_s_max: int = 3, c_i_max: int = 3, n_star: int = 0) -> None:
        self.c_s_max = c_s_max
        self.c_i_max = c_i_max
        self.n_star = n_star
        self.reset()

    def reset(self) -> None:
        """Line 4: C_s <- 0, C_i <- 0, l_p <- Nil."""
        self.c_s = 0
        self.c_i = 0
        self.l_p: Hashable | None = None
        self.reason: str | None = None

    def step(self, estimate: Hashable, n_uncertain: int | Callable[[], int]) -> bool:
        """Lines 6-21 for one location estimate ``l`` with ``n(l) = n_uncertain``.

        ``n_uncertain`` may be a callable, evaluated only when the estimate is stable.
        Sets ``reason`` to ``"uncertainty"`` or ``"instability"`` when prompting.
        """
        self.reason = None
        if self.l_p is None:  # lines 6-7
            self.l_p = estimate
            return False
        if self.l_p == estimate:  # lines 9-10
            self.c_s += 1
            self.c_i = max(self.c_i - 1, 0)
        else:  # lines 11-12
            self.c_i += 1
            self.c_s = max(self.c_s - 1, 0)
        stable = self.c_s > self.c_s_max
        if stable and callable(n_uncertain):
            n_uncertain = n_uncertain()
        if stable and int(n_uncertain) > self.n_star:  # type: ignore[arg-type]  # lines 14-15
            self.c_s = self.c_i = 0
            self.reason = "uncertainty"
            return True
        if self.c_i > self.c_i_max:  # lines 16-17
            self.c_s = self.c_i = 0
            self.reason = "instability"
            return True
        self.l_p = estimate  # line 19
        return False


@dataclass(frozen=True)
class Prompt:
    """A prompt to show.

    Parameters
    ----------
    kind : {"bind_here", "bind_nearby"}
    reason : {"uncertainty", "instability"}
        The branch of Algorithm 1 that fired.
    estimate : hashable
        The location estimate it fired on.
    suggestions : tuple
        Space names: the current one for ``bind_here``, nearest unbound first otherwise.

    Examples
    --------
    >>> p = Prompt("bind_nearby", "uncertainty", "kitchen", ("pantry", "hall"))
    >>> p.kind, p.suggestions[0]
    ('bind_nearby', 'pantry')
    """

    kind: str
    reason: str
    estimate: Hashable
    suggestions: tuple[Hashable, ...] = ()


@dataclass
class AdaptiveRate:
    """Per-user back-off: ignored prompts hold the next one back, helpful binds reset it.

    ``enabled=False`` gives the thesis's behaviour (no back-off).

    Parameters
    ----------
    enabled : bool, default True
    backoff : float, default 60.0
        Seconds held back after the first ignored prompt; doubled after each further one.
    max_backoff : float, default 4 hours
    ignored, helpful, prompts : int
        Counters (ignored in a row, helpful in all, all).
    not_before : float
        No prompt before this time (seconds).

    Examples
    --------
    >>> rate = AdaptiveRate()
    >>> rate.record(0.0, responded=False, helped=False)
    >>> rate.record(100.0, responded=False, helped=False)  # held back 60 s, then 120 s
    >>> rate.not_before, rate.allows(200.0), rate.allows(220.0)
    (220.0, False, True)
    >>> rate.record(300.0, responded=True, helped=True)
    >>> rate.not_before, round(rate.response_rate, 3)
    (-inf, 0.333)
    """

    enabled: bool = True
    backoff: float = 60.0
    max_backoff: float = 4 * 3600.0
    ignored: int = 0
    helpful: int = 0
    prompts: int = 0
    not_before: float = float("-inf")

    def allows(self, now: float) -> bool:
        """Whether a prompt may be shown at ``now``."""
        return (not self.enabled) or now >= self.not_before

    def record(self, now: float, responded: bool, helped: bool) -> None:
        """Count a prompt's outcome: a helpful bind resets the back-off, an ignored prompt
        doubles it."""
        self.prompts += 1
        if helped:
            self.helpful += 1
            self.ignored = 0
            self.not_before = float("-inf")
        elif not responded:
            self.ignored += 1
            wait = min(self.backoff * 2 ** (self.ignored - 1), self.max_backoff)
            self.not_before = now + wait

    @property
    def response_rate(self) -> float:
        """Helpful binds per prompt (1.0 before any prompt)."""
        return self.helpful / self.prompts if self.prompts else 1.0


@dataclass
class Prompter:
    """One user's prompting state: Algorithm 1 + suggestions + snooze + adaptive rate.

    Parameters
    ----------
    algorithm : Algorithm1
    rate : AdaptiveRate
    snoozed_until : float
        No prompt before this time (seconds).
    max_suggestions : int, default 5

    Examples
    --------
    >>> p = Prompter(Algorithm1(c_s_max=2))
    >>> prompts = [p.observe(t, "kitchen", 3, ("pantry", "hall")) for t in range(4)]
    >>> prompts[:3], prompts[3].kind, prompts[3].suggestions
    ([None, None, None], 'bind_nearby', ('pantry', 'hall'))
    >>> p.feedback(3.0, responded=False, helped=False)  # ignored: the next waits 60 s
    >>> p.rate.allows(10.0), p.rate.allows(70.0)
    (False, True)
    """

    algorithm: Algorithm1 = field(default_factory=Algorithm1)
    rate: AdaptiveRate = field(default_factory=AdaptiveRate)
    snoozed_until: float = float("-inf")
    max_suggestions: int = 5

    def snooze(self, now: float, duration: str | float = "short") -> None:
        """ "Don't ask again" for 5 minutes (``"short"``), 4 hours (``"long"``) or seconds."""
        if duration == "short":
            seconds = SNOOZE_SHORT_S
        elif duration == "long":
            seconds = SNOOZE_LONG_S
        elif isinstance(duration, (int, float)):
            seconds = float(duration)
        else:
            raise ValueError("duration must be 'short', 'long' or seconds")
        self.snoozed_until = max(self.snoozed_until, now + seconds)

    def observe(
        self,
        now: float,
        estimate: Hashable,
        n_uncertain: int | Callable[[], int],
        unbound_nearby: Sequence[Hashable] = (),
    ) -> Prompt | None:
        """Feed one location estimate; returns a :class:`Prompt` or None.

        ``unbound_nearby`` are the unbound spaces of the estimate's Voronoi cell, nearest
        first (:meth:`oil.organic.voronoi.VoronoiFloor.unbound_in_cell`).
        """
        fire = self.algorithm.step(estimate, n_uncertain)
        if not fire or now < self.snoozed_until or not self.rate.allows(now):
            return None
        if self.algorithm.reason == "uncertainty" and len(unbound_nearby):
            sugg = tuple(unbound_nearby[: self.max_suggestions])
            return Prompt(BIND_NEARBY, "uncertainty", estimate, sugg)
        return Prompt(BIND_HERE, self.algorithm.reason or "instability", estimate, (estimate,))

    def feedback(self, now: float, responded: bool, helped: bool) -> None:
        """Tell the adaptive rate how the user answered the last prompt."""
        self.rate.record(now, responded, helped)
