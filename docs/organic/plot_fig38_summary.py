"""Summary of the Fig. 3-8 sweeps on the simulator, from the JSONs in docs/organic/results/.

.venv/bin/python docs/organic/plot_fig38_summary.py \
    docs/organic/results docs/organic/fig3-8_sim_summary.png
"""

import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

R = sys.argv[1]  # results dir
out = sys.argv[2]


def load(n):
    return json.load(open(f"{R}/fig38_{n}.json"))["accuracy"]


def gain(rows, key):
    return [r["p_error"] for r in rows], [100 * (r[key] - r["accuracy_no_filter"]) for r in rows]


fig, axes = plt.subplots(1, 3, figsize=(14, 4), sharey=True)
for ax, model in zip(axes[:2], ("building", "floor"), strict=True):
    for loc, c in (("oil", "C0"), ("thesis", "C1")):
        base = load(f"sim8_{model}_{loc}")
        k24 = load(f"sim8_{model}_{loc}_k24")
        ax.plot(
            *gain(base, "accuracy_filter"),
            color=c,
            ls=":",
            marker=".",
            label=f"{loc} loc.: contrast",
        )
        ax.plot(
            *gain(k24, "accuracy_filter"),
            color=c,
            ls="-",
            marker="o",
            label=f"{loc} loc.: contrast, K=24",
        )
        ax.plot(*gain(base, "accuracy_oracle"), color=c, ls="--", label=f"{loc} loc.: oracle")
    ax.axhspan(5, 9, color="grey", alpha=0.15, lw=0)
    ax.set_title(f"8 binds/room, {model} error model")
    ax.set_xlabel("p_e")
    ax.grid(alpha=0.3)
axes[0].set_ylabel("space hit rate gain over no filter (points)")
axes[0].legend(fontsize=7)
ax = axes[2]
lab = {"default": "2.25 (default)", "4": "4", "8": "8"}
for bps, c in (("default", "C2"), ("4", "C3"), ("8", "C4")):
    k24 = load(f"sim{bps}_building_oil_k24")
    ax.plot(
        *gain(k24, "accuracy_filter"),
        color=c,
        marker="o",
        label=f"{lab[bps]} binds/room: contrast K=24",
    )
    ax.plot(*gain(k24, "accuracy_oracle"), color=c, ls="--", label=f"{lab[bps]} binds/room: oracle")
ax.axhspan(5, 9, color="grey", alpha=0.15, lw=0)
ax.set_title("OIL localizer, building model, density")
ax.set_xlabel("p_e")
ax.grid(alpha=0.3)
ax.legend(fontsize=7)
fig.suptitle("Fig. 3-8 on the simulator (seed 0, 1,000 held-out scans; grey band: 5-9 points)")
fig.tight_layout()
fig.savefig(out, dpi=90)
print("wrote", out)
