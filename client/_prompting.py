"""Prompting on the device: Algorithm 1 (thesis §3.1.2) on every localize result.

:class:`DevicePrompter` feeds each :class:`~client._localizer.LocalizeResult` to an
:class:`oil.organic.prompting.Prompter` (Algorithm 1's stability/instability counters
and thresholds C_s^max, C_i^max, n*, the "bind here" / "bind a nearby unbound space"
suggestion from the result's uncertainty region — its unbound spaces, nearest first —,
"don't ask again" for 5 minutes or 4 hours, and the adaptive per-user rate that prompts
less those who ignore prompts and keeps prompting those whose binds help).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from client._localizer import LocalizeResult

if TYPE_CHECKING:
    from oil.organic.prompting import Prompt, Prompter


class DevicePrompter:
    """One user's prompting state on this device.

    Parameters
    ----------
    prompter : oil.organic.prompting.Prompter, optional
        Default: ``Prompter()`` (the thesis's Algorithm 1 defaults, adaptive rate on).
    clock : callable, default=time.time
        The time source (seconds) of Algorithm 1's timers.

    Examples
    --------
    >>> from client import LocalizeResult, UncertaintyRegion
    >>> from oil.organic.prompting import Algorithm1, Prompter
    >>> region = UncertaintyRegion("kitchen", (0.0, 0.0), 3, 5.0, ("pantry", "hall"), 1)
    >>> here = LocalizeResult("32", "9", "kitchen", 0.9, (0.0, 0.0), False, None, (), region,
    ...                       localization=None)
    >>> ticks = iter(range(10))
    >>> dp = DevicePrompter(prompter=Prompter(Algorithm1(c_s_max=2)), clock=lambda: next(ticks))
    >>> prompts = [dp.observe(here) for _ in range(4)]  # asks once it has stayed long enough
    >>> prompts[:3], prompts[3].kind, dp.last.suggestions
    ([None, None, None], 'bind_nearby', ('pantry', 'hall'))
    """

    def __init__(
        self, *, prompter: Prompter | None = None, clock: Callable[[], float] = time.time
    ) -> None:
        from oil.organic.prompting import Prompter

        self.prompter = prompter or Prompter()
        self.clock = clock
        self.last: Prompt | None = None

    def observe(self, result: LocalizeResult) -> Prompt | None:
        """Feed one location estimate; a :class:`Prompt` to show, or None.

        Results with no best space (nothing fingerprinted heard) are skipped: Algorithm 1
        needs an estimate ``l``. ``n(l)`` is the result region's ``n`` (0 without one).
        """
        if result.space is None:
            return None
        region = result.region
        n = region.n if region is not None else 0
        nearby = region.unbound if region is not None else ()
        prompt = self.prompter.observe(self.clock(), result.space, n, nearby)
        if prompt is not None:
            self.last = prompt
        return prompt

    def snooze(self, duration: str | float = "short") -> None:
        """ "Don't ask again": ``"short"`` (5 minutes), ``"long"`` (4 hours) or seconds."""
        self.prompter.snooze(self.clock(), duration)

    def feedback(self, *, responded: bool, helped: bool) -> None:
        """How the user answered the last prompt (drives the adaptive rate)."""
        self.prompter.feedback(self.clock(), responded, helped)
