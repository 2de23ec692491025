"""Instruction counts of the device's online update (numpy path), independent of the load.

    .venv/bin/python bench/callgrind_matching.py --dir DIR --prep      # once, natively
    valgrind --tool=callgrind --callgrind-out-file=/dev/null \\
        .venv/bin/python bench/callgrind_matching.py --dir DIR --updates 80
    (and --updates 0: the difference is the cost of the updates)

``--prep`` saves the 10k-state graph of bench_matching.py and the motions of three
simulated walks; a run loads them, precomputes the model, and feeds ``--updates`` motions
of walks 2 and 3 (a reset before each) to an ``OnlineTracker`` with numba made unimportable.
"""

from __future__ import annotations

import argparse
import pickle
import sys
from pathlib import Path

sys.modules["numba"] = None  # type: ignore[assignment]  # the device's path
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--dir", type=Path, required=True)
    ap.add_argument("--prep", action="store_true")
    ap.add_argument("--updates", type=int, default=80)
    args = ap.parse_args()
    if args.prep:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import bench_matching as bm

        from oil.eval.matching_sim import simulate_walks

        net, g, _ = bm.network("10k")
        args.dir.mkdir(parents=True, exist_ok=True)
        g.save(args.dir / "g10k.npz")
        walks = simulate_walks(net, 3, seed=3)
        (args.dir / "motions.pkl").write_bytes(pickle.dumps([w.motions for w in walks]))
        return
    from oil.matching.model import MatchModel
    from oil.matching.states import StateGraph
    from oil.matching.tracker import OnlineTracker

    g = StateGraph.load(args.dir / "g10k.npz")
    motions = pickle.loads((args.dir / "motions.pkl").read_bytes())
    model = MatchModel(g).precompute()
    tr = OnlineTracker(g, model=model)
    tr.update(motions[0][:8])  # warm-up
    n = 0
    for walk in (motions[1], motions[2]):
        tr.reset()
        for m in walk:
            if n >= args.updates:
                break
            tr.update(m)
            n += 1
        print("steps", tr.n_steps)


if __name__ == "__main__":
    main()
