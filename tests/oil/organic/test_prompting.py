import pytest

from oil.organic.prompting import (
    BIND_HERE,
    BIND_NEARBY,
    SNOOZE_LONG_S,
    SNOOZE_SHORT_S,
    AdaptiveRate,
    Algorithm1,
    Prompter,
)


def test_algorithm1_stability_prompt():
    a = Algorithm1(c_s_max=2, c_i_max=2, n_star=1)
    assert a.step("x", 5) is False and a.l_p == "x"  # first estimate
    assert a.step("x", 5) is False and a.c_s == 1
    assert a.step("x", 5) is False and a.c_s == 2
    assert a.step("x", 5) is True and a.reason == "uncertainty"
    assert (a.c_s, a.c_i) == (0, 0)


def test_algorithm1_no_prompt_when_uncertainty_low():
    a = Algorithm1(c_s_max=1, c_i_max=5, n_star=3)
    a.step("x", 3)
    for _ in range(5):
        assert a.step("x", 3) is False  # n(l) = 3 is not > n*


def test_algorithm1_instability_prompt_and_counters():
    a = Algorithm1(c_s_max=5, c_i_max=2, n_star=0)
    a.step("a", 0)
    assert a.step("b", 0) is False and (a.c_s, a.c_i) == (0, 1)
    assert a.step("a", 0) is False and a.c_i == 2
    assert a.step("a", 0) is False and (a.c_s, a.c_i) == (1, 1)  # same: C_i decreases
    a.step("b", 0)
    assert a.step("a", 0) is True and a.reason == "instability"


def test_prompter_suggestions_and_snooze_windows():
    p = Prompter(Algorithm1(c_s_max=0, c_i_max=9, n_star=0))
    assert p.observe(0.0, "b", 2, ["u1", "u2"]) is None
    pr = p.observe(1.0, "b", 2, ["u1", "u2"])
    assert pr.kind == BIND_NEARBY and pr.suggestions == ("u1", "u2")
    p.snooze(2.0, "short")
    assert p.observe(3.0, "b", 2, ["u1"]) is None
    assert p.observe(2.0 + SNOOZE_SHORT_S - 1, "b", 2, ["u1"]) is None
    assert p.observe(2.0 + SNOOZE_SHORT_S, "b", 2, ["u1"]) is not None
    p.snooze(10_000.0, "long")
    assert p.observe(10_000.0 + SNOOZE_LONG_S - 1, "b", 2, ["u1"]) is None
    assert p.observe(10_000.0 + SNOOZE_LONG_S + 1, "b", 2, ["u1"]) is not None
    with pytest.raises(ValueError):
        p.snooze(0.0, "forever")


def test_prompter_bind_here_on_instability():
    p = Prompter(Algorithm1(c_s_max=9, c_i_max=0, n_star=0))
    p.observe(0, "a", 0)
    pr = p.observe(1, "b", 0)
    assert pr.kind == BIND_HERE and pr.suggestions == ("b",)


def test_adaptive_rate_backs_off_ignorers_and_resets_helpers():
    r = AdaptiveRate(backoff=10.0)
    r.record(0.0, responded=False, helped=False)
    assert not r.allows(5.0) and r.allows(10.0)
    r.record(10.0, responded=False, helped=False)
    assert not r.allows(29.0) and r.allows(30.0)
    r.record(30.0, responded=True, helped=True)
    assert r.allows(30.0) and r.ignored == 0
    off = AdaptiveRate(enabled=False)
    off.record(0.0, False, False)
    assert off.allows(0.0)


def test_algorithm1_defaults_reset_and_counter_floors():
    a = Algorithm1()
    assert (a.c_s_max, a.c_i_max, a.n_star) == (3, 3, 0)
    assert (a.c_s, a.c_i, a.l_p, a.reason) == (0, 0, None, None)
    a.step("x", 0)
    a.step("x", 0)  # same: C_s 1, C_i stays at its floor 0
    assert (a.c_s, a.c_i, a.reason) == (1, 0, None)
    a.step("y", 0)  # changed: C_i 1, C_s back to 0
    a.step("z", 0)  # changed again: C_s stays at its floor 0
    assert (a.c_s, a.c_i, a.reason) == (0, 2, None)
    a.reset()
    assert (a.c_s, a.c_i, a.l_p, a.reason) == (0, 0, None, None)


def test_algorithm1_counts_down_by_one_and_calls_n_lazily():
    a = Algorithm1(c_s_max=9, c_i_max=9, n_star=0)
    a.step("x", 0)
    for _ in range(3):
        a.step("x", 0)
    a.step("y", 0)
    assert (a.c_s, a.c_i) == (2, 1)  # one change takes C_s down by one
    calls = []
    b = Algorithm1(c_s_max=1, c_i_max=9, n_star=0)
    b.step("x", lambda: calls.append(1) or 5)  # first estimate: n(l) not needed
    b.step("x", lambda: calls.append(1) or 5)  # C_s = 1: not yet stable
    assert calls == []
    assert b.step("x", lambda: calls.append(1) or 5) is True and calls == [1]
    assert (b.c_s, b.c_i, b.reason) == (0, 0, "uncertainty")
    assert b.step("x", 5) is False and b.reason is None  # reason cleared at each step


def test_prompter_prompt_fields_and_suggestion_limit():
    p = Prompter(Algorithm1(c_s_max=0, c_i_max=9, n_star=0), max_suggestions=2)
    p.observe(0.0, "b", 2, ["u1", "u2", "u3"])
    pr = p.observe(1.0, "b", 2, ["u1", "u2", "u3"])
    assert (pr.kind, pr.reason, pr.estimate, pr.suggestions) == (
        BIND_NEARBY,
        "uncertainty",
        "b",
        ("u1", "u2"),
    )
    # uncertain but nothing unbound nearby: bind here
    pr = p.observe(2.0, "b", 2, [])
    assert (pr.kind, pr.reason, pr.estimate, pr.suggestions) == (
        BIND_HERE,
        "uncertainty",
        "b",
        ("b",),
    )
    q = Prompter(Algorithm1(c_s_max=9, c_i_max=0, n_star=0))
    q.observe(0, "a", 0, ["u"])
    pr = q.observe(1, "b", 0, ["u"])  # instability, even with unbound spaces nearby
    assert (pr.kind, pr.reason, pr.estimate, pr.suggestions) == (
        BIND_HERE,
        "instability",
        "b",
        ("b",),
    )


def test_prompter_snooze_in_seconds_and_feedback_counts():
    p = Prompter(Algorithm1(c_s_max=0, c_i_max=9, n_star=0))
    p.snooze(100.0, 30)
    assert p.snoozed_until == 130.0
    p.snooze(100.0, 10)  # a shorter snooze does not shorten the current one
    assert p.snoozed_until == 130.0
    with pytest.raises(ValueError, match="duration must be 'short', 'long' or seconds"):
        p.snooze(0.0, "forever")
    p.feedback(200.0, responded=True, helped=True)
    p.feedback(201.0, responded=True, helped=True)
    p.feedback(202.0, responded=True, helped=False)  # answered, not helpful: no back-off
    r = p.rate
    assert (r.prompts, r.helpful, r.ignored) == (3, 2, 0)
    assert r.response_rate == pytest.approx(2 / 3) and r.not_before == float("-inf")
    p.feedback(203.0, responded=False, helped=False)
    assert (r.ignored, r.not_before) == (1, 203.0 + 60.0)
    p.feedback(300.0, responded=True, helped=True)  # a helpful bind resets the back-off
    assert (r.ignored, r.not_before, r.prompts) == (0, float("-inf"), 5)
