import numpy as np
import pytest

from oil.organic.bind_filter import BindFilter, Binds
from oil.organic.bind_store import BindStore, neighbour_graph

RNG = np.random.default_rng(0)


def _near(center, n, noise=1.5):
    return center + RNG.normal(0, noise, (n, len(center)))


A = np.array([-45.0, -60.0, -75.0, -100.0, -100.0, -100.0])  # room A's signature
B = np.array([-100.0, -100.0, -80.0, -62.0, -50.0, -70.0])  # far room B


def _binds(vectors, prefix="b"):
    return Binds(tuple(f"{prefix}{i}" for i in range(len(vectors))), np.asarray(vectors))


def test_clustering_separates_planted_outlier():
    x = np.vstack([_near(A, 5), B[None]])
    labels = BindFilter(d_star=12).cluster(x)
    assert len(set(labels[:5])) == 1
    assert labels[5] != labels[0]


def test_algorithm2_rejects_planted_outlier_with_neighbours():
    f = BindFilter(d_star=12)
    x = np.vstack([_near(A, 2), B[None]])
    neighbours = {"A2": _binds(_near(A, 3), "n")}
    d = f.examine("A", _binds(x), neighbours)
    assert d.reason == "eq3.4"
    assert d.accepted.tolist() == [True, True, False]
    assert d.statuses()["b2"] == "rejected"


def test_eq34_picks_cluster_nearest_neighbours_even_if_minority():
    # one correct bind vs two wrong ones that agree with each other: majority vote would
    # fail, Eq. 3.4 picks the cluster near the neighbours' accepted binds.
    f = BindFilter(d_star=12)
    x = np.vstack([A[None], _near(B, 2, 0.5)])
    d = f.examine("A", _binds(x), {"N1": _binds(_near(A, 2)), "N2": _binds(_near(A, 1))})
    assert d.accepted.tolist() == [True, False, False]
    assert d.scores[d.chosen] == d.scores.min()


def test_no_information_accepts_all():
    f = BindFilter(d_star=12)
    x = np.vstack([A[None], B[None]])
    assert f.examine("A", _binds(x), {}).accepted.all()
    assert f.examine("A", _binds(A[None]), {"N": _binds(B[None])}).accepted.all()


def test_contrast_rejects_bind_matching_elsewhere():
    f = BindFilter(method="contrast", margin=3)
    local = {"A2": _binds(_near(A, 2), "n")}
    context = _binds(np.vstack([_near(B, 3), _near(A, 2)]), "c")
    x = np.vstack([_near(A, 1), B[None] + 1.0])
    d = f.examine("A", _binds(x), local, context)
    assert d.accepted.tolist() == [True, False]
    assert d.scores[1] > 3 >= d.scores[0]


def test_contrast_local_binds_drops_far_neighbours_once_enough_binds_are_local():
    # a bind from room C claimed in A: C is a neighbour of A (inside the radius) but farther
    # than N1; with every neighbour it matches C "locally" and is kept; with local_binds=4 the
    # own binds + N1 are local enough, C's binds count only as context, and it is rejected
    C = np.array([-100.0, -70.0, -55.0, -100.0, -65.0, -100.0])
    own = np.vstack([_near(A, 3), C[None] + 0.5])
    nbrs = {"N1": _binds(_near(A, 3), "n"), "C": _binds(_near(C, 3), "c")}  # nearest first
    context = Binds.concat([nbrs["N1"], nbrs["C"], _binds(_near(B, 3), "f")], len(A))
    plain = BindFilter(method="contrast").examine("A", _binds(own), nbrs, context)
    assert plain.accepted.all()
    adaptive = BindFilter(method="contrast", local_binds=4).examine("A", _binds(own), nbrs, context)
    assert adaptive.accepted.tolist() == [True, True, True, False]
    # a sparse space still reaches out to every neighbour it needs
    sparse = BindFilter(method="contrast", local_binds=4).examine(
        "A", _binds(C[None] + 0.5), nbrs, context
    )
    assert sparse.accepted.all()
    with pytest.raises(ValueError, match="local_binds"):
        BindFilter(method="contrast", local_binds=0).examine("A", _binds(own), nbrs, context)


def test_contrast_support_fraction_stops_wrong_binds_vouching_for_each_other():
    # a busy space: 40 correct binds of room A and two wrong ones from room B (claimed in A
    # by mistake) that match each other closely; B's binds are in the context. With the
    # nearest match alone each wrong bind's best local match is the other one, and both
    # are kept; with k = 1 + floor(0.025 * 42) = 2 supporting binds they are rejected
    own = np.vstack([_near(A, 40), B[None] + 0.3, B[None] - 0.3])
    context = _binds(np.vstack([_near(B, 6), _near(A, 3)]), "c")
    nearest = BindFilter(method="contrast", support_fraction=0).examine(
        "A", _binds(own), {}, context
    )
    assert nearest.accepted.all()
    supported = BindFilter(method="contrast").examine("A", _binds(own), {}, context)
    assert supported.accepted.tolist() == [True] * 40 + [False, False]
    # a sparse space (fewer than 40 binds) is decided by the nearest match, as before
    sparse = np.vstack([_near(A, 5), B[None] + 0.3])
    d = BindFilter(method="contrast").examine("A", _binds(sparse), {}, context)
    assert d.accepted.tolist() == [True] * 5 + [False]
    with pytest.raises(ValueError, match="support_fraction"):
        BindFilter(method="contrast", support_fraction=1.0).examine("A", _binds(own), {})


A2 = A + np.array([7.0, -6.0, 5.0, 0.0, 0.0, 0.0])  # the adjacent room, 6 dB apart (Eq. 3.2)


def test_neighbour_support_rejects_a_cluster_of_wrong_binds_from_the_adjacent_room():
    # a busy room A: 40 correct binds and 4 from the adjacent room A2 that match each other
    # closely (more than the support k = 2); A2 is a neighbour with 20 accepted binds and in
    # the context. The pooled contrast keeps the 4; against A2 alone their support is a
    # few tenths of a dB, inside A it is ~6 dB: rejected, and no bind of A is
    own = np.vstack([_near(A, 40, 1.0), A2[None] + RNG.normal(0, 0.3, (4, 6))])
    nbrs = {"A2": _binds(_near(A2, 20, 1.0), "n")}
    context = _binds(np.vstack([_near(A2, 20, 1.0), _near(B, 6)]), "c")
    pooled = BindFilter(method="contrast").examine("A", _binds(own), nbrs, context)
    assert pooled.accepted.all()
    ratio = BindFilter(method="contrast", neighbour_support=0.2)
    d = ratio.examine("A", _binds(own), nbrs, context)
    assert d.accepted.tolist() == [True] * 40 + [False] * 4
    assert (d.scores[40:] > 3.0).all() and (d.scores[:40] <= 3.0).all()
    # below neighbour_min_binds (here 5 binds in the space) the ratio is not used
    few = np.vstack([_near(A, 5, 1.0), A2[None] + 0.1, A2[None] - 0.1])
    d_few = ratio.examine("A", _binds(few), nbrs, context)
    assert d_few.accepted.all()
    # ... nor against a neighbour with fewer accepted binds than that
    thin = {"A2": _binds(_near(A2, 9, 1.0), "n")}
    assert ratio.examine("A", _binds(own), thin, context).accepted.all()
    with pytest.raises(ValueError, match="neighbour_support"):
        BindFilter(method="contrast", neighbour_support=1.0).examine("A", _binds(own), nbrs)
    with pytest.raises(ValueError, match="neighbour_min_binds"):
        BindFilter(method="contrast", neighbour_support=0.2, neighbour_min_binds=0).examine(
            "A", _binds(own), nbrs
        )


def test_neighbour_outlier_keeps_a_typical_bind_that_a_neighbour_matches_better():
    # a room at simulator density (12 binds, spread over ~10 dB by devices and position;
    # the gate lowered to 10 here)
    # next to a room whose 12 accepted binds lie close to one of them, bind 0. The issue-16
    # ratio alone rejects bind 0 (its support in the neighbour is better by more than the
    # margin); but the room supports bind 0 as well as its typical bind, so it is no
    # outlier of its space and neighbour_outlier (3 dB, the default) keeps it
    rng = np.random.default_rng(3)
    own = A + rng.normal(0, 4.0, (12, 6))
    nbrs = {"A2": _binds(own[0] + rng.normal(0, 0.3, (12, 6)), "n")}
    kw = {"method": "contrast", "neighbour_support": 0.2, "neighbour_min_binds": 10}
    d_old = BindFilter(**kw, neighbour_outlier=None).examine("A", _binds(own), nbrs)
    assert not d_old.accepted[0] and d_old.scores[0] > 3.0
    new = BindFilter(**kw)
    assert new.neighbour_outlier == 3.0
    assert new.examine("A", _binds(own), nbrs).accepted.all()
    # at the default gate (20 binds) neither rule looks at a room of 12
    assert (
        BindFilter(method="contrast", neighbour_support=0.2, neighbour_outlier=None)
        .examine("A", _binds(own), nbrs)
        .accepted.all()
    )
    with pytest.raises(ValueError, match="neighbour_outlier"):
        BindFilter(method="contrast", neighbour_support=0.2, neighbour_outlier=-1.0).examine(
            "A", _binds(own), nbrs
        )


def test_invalid_method():
    with pytest.raises(ValueError, match="method"):
        BindFilter(method="nope").examine("A", _binds(A[None]), {})


def test_neighbour_graph_radius_floor_and_links():
    g = neighbour_graph(
        {"a": (0, 0), "b": (5, 0), "c": (50, 0), "d": (1, 0)},
        {"a": 1, "b": 1, "c": 1, "d": 2},
        radius=10,
        links=[("a", "c")],
    )
    assert g["a"] == ("b", "c")
    assert g["d"] == ()


def test_store_bounded_reexamination():
    # a hub space with many neighbours: one bind re-examines at most max_reexamine of them
    names = [f"s{i}" for i in range(30)]
    neighbours = {s: tuple(n for n in names if n != s) for s in names}
    f = BindFilter(d_star=12, max_reexamine=4)
    store = BindStore(f, neighbours, n_aps=len(A))
    for i, s in enumerate(names):
        store.add(s, f"x{i}", _near(A, 1)[0])
    before = store.examined
    decisions = store.add("s0", "bad", B)  # changes s0's accepted set → re-examine
    assert store.status("bad") == "rejected"
    assert len(decisions) <= 1 + 4
    assert store.examined - before == len(decisions)


def test_store_always_reexamines_without_cascade():
    names = [f"s{i}" for i in range(10)]
    neighbours = {s: tuple(n for n in names if n != s) for s in names}
    store = BindStore(BindFilter(max_reexamine=3), neighbours, len(A), reexamine="always")
    for i, s in enumerate(names):
        out = store.add(s, i, _near(A, 1)[0])
        assert len(out) <= 4


def test_store_reclassify_counts_changes():
    neighbours = {"A": ("N",), "N": ("A",)}
    store = BindStore(BindFilter(d_star=12), neighbours, len(A))
    store.add("A", 1, B)  # alone: accepted (no information)
    store.add("A", 2, A)
    store.add("N", 3, A + 1)  # N's bind re-examines A at once: bind 1 rejected already
    assert store.status(1) == "rejected" and store.status(3) == "accepted"
    assert store.reclassify() == 0
    # without re-examination A keeps its stale decision until reclassify() fixes it
    lazy = BindStore(BindFilter(d_star=12, max_reexamine=0), neighbours, len(A))
    lazy.add("A", 1, B)
    lazy.add("A", 2, A)
    lazy.add("N", 3, A + 1)
    assert lazy.status(1) == "accepted"
    assert lazy.reclassify() == 1
    assert lazy.status(1) == "rejected" and lazy.status(2) == "accepted"
    assert lazy.reclassify() == 0


def test_documented_defaults():
    # the thesis's d* and radius (§3.2.2), and the contrast method's documented margin and
    # support fraction: literal values, so a changed default fails here
    f = BindFilter()
    assert (f.d_star, f.radius, f.method) == (12.0, 20.0, "thesis")
    assert (f.margin, f.max_reexamine, f.local_binds, f.support_fraction) == (3.0, 8, None, 0.025)
    assert (f.neighbour_support, f.neighbour_min_binds, f.neighbour_outlier) == (None, 20, 3.0)


@pytest.mark.parametrize(
    "shift, accepted",
    [(0.0, True), (2.0, True), (3.0, True), (3.5, False), (6.0, False), (8.5, False)],
)
def test_contrast_default_margin_is_3_db(shift, accepted):
    # one bind b; its only local match is b + shift on every AP (Eq. 3.2 distance = shift)
    # and the context holds b itself (distance 0): score = shift - 0, rejected above 3 dB
    b = A[None]
    d = BindFilter(method="contrast").examine(
        "A", _binds(b), {"N": _binds(b + shift, "n")}, _binds(b, "c")
    )
    assert d.scores.tolist() == pytest.approx([shift])
    assert d.accepted.tolist() == [accepted]


def test_store_contrast_context_is_the_group_minus_the_space():
    # building G1: A and its neighbour N share A's signature, B (far, not a neighbour) has
    # B's; building G2: C and its neighbour M. A bind from B claimed in A is rejected: its
    # best match is in the context (B's binds, same building). The same vector claimed in C
    # is kept: G1's binds are not C's context, and locally it matches nothing better.
    groups = {"A": "G1", "N": "G1", "B": "G1", "C": "G2", "M": "G2"}
    nbrs = {"A": ("N",), "N": ("A",), "B": (), "C": ("M",), "M": ("C",)}
    store = BindStore(BindFilter(method="contrast"), nbrs, len(A), groups=groups)
    store.add("B", "b0", B, user="u1", device="d1")
    store.add("B", "b1", B + 0.5)
    store.add("N", "n0", A)
    store.add("M", "m0", A)
    out = store.add("A", "a0", A + 1.0)
    assert [d.space for d in out] == ["A", "N"]  # a new accepted bind re-examines N
    out = store.add("A", "bad", B + 0.3)
    assert store.status("bad") == "rejected" and store.status("a0") == "accepted"
    assert out[0].scores[1] > 3.0 >= out[0].scores[0]
    out = store.add("C", "c0", B + 0.3)
    assert store.status("c0") == "accepted" and out[0].scores.tolist() == [0.0]
    assert store.accepted_spaces() == {"A", "B", "C", "M", "N"}
    assert store.binds_of("A").ids == ("a0", "bad")
    assert store.binds_of("A", accepted_only=True).ids == ("a0",)
    assert store.binds_of("B").users == ("u1", None) and store.binds_of("B").devices == ("d1", None)
    ctx = store._context("A")
    np.testing.assert_array_equal(np.sort(ctx.ids), [0, 1, 2])  # b0, b1, n0: not M, not A's
    assert BindStore(BindFilter(), nbrs, len(A))._context("A") is None  # thesis: no context
    with pytest.raises(ValueError, match="duplicate bind id 'bad'"):
        store.add("A", "bad", A)


def test_store_grows_past_its_first_block():
    store = BindStore(BindFilter(d_star=12), {"A": ()}, len(A))
    vecs = _near(A, 70, 0.5)
    for i, v in enumerate(vecs):
        store.add("A", i, v, user=i % 3)
    assert len(store) == 70 and store.accepted.all()
    np.testing.assert_array_equal(store.vectors, vecs)
    assert store.binds_of("A").users[:4] == (0, 1, 2, 0)


@pytest.mark.parametrize("n_aps", [0, 1, 7])
def test_empty_binds_keep_the_ap_count(n_aps):
    empty = Binds.empty(n_aps)
    assert len(empty) == 0
    assert empty.vectors.shape == (0, n_aps)
    assert Binds((), np.zeros((0, n_aps))).vectors.shape == (0, n_aps)
    assert Binds.concat([empty, Binds.empty(n_aps)], n_aps).vectors.shape == (0, n_aps)
    # an empty subset of real binds keeps their columns too
    three = Binds(("a", "b", "c"), np.full((3, n_aps), -70.0))
    assert three.subset(np.zeros(3, dtype=bool)).vectors.shape == (0, n_aps)
