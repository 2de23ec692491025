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
