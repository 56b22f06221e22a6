#!/usr/bin/python3
"""Plots of a `dynfly bench` folder: success rate per planner, timing distributions, and top
views of the flown trajectories. Reads results.json, trials.csv, trajectories.csv; writes
success_rate.png, timings.png and trajectories_<scene>.png next to them."""
import csv
import json
import os
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(folder):
    with open(os.path.join(folder, "results.json")) as f:
        results = json.load(f)["results"]
    scenes = sorted({r["scene"] for r in results}, key=[r["scene"] for r in results].index)
    planners = sorted({r["planner"] for r in results}, key=[r["planner"] for r in results].index)

    # Success rate per planner, grouped by scene.
    fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(scenes) * len(planners) / 2, 3.6))
    width = 0.8 / len(planners)
    for i, p in enumerate(planners):
        rates = [next((r["success_rate"] for r in results if r["scene"] == s and r["planner"] == p), 0) for s in scenes]
        bars = ax.bar([k + i * width for k in range(len(scenes))], rates, width, label=p)
        for b, v in zip(bars, rates):
            ax.text(b.get_x() + b.get_width() / 2, v + 0.02, f"{v:.2f}", ha="center", fontsize=8)
    ax.set_xticks([k + width * (len(planners) - 1) / 2 for k in range(len(scenes))])
    ax.set_xticklabels(scenes)
    # Room above the bars for the legend, so it never covers a bar's value.
    ax.set_ylim(0, 1.32)
    ax.set_yticks([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
    ax.set_ylabel("success rate")
    ax.legend(fontsize=8, loc="upper center", ncol=len(planners), frameon=False)
    ax.set_title("success rate per planner")
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "success_rate.png"), dpi=120)
    plt.close(fig)

    # Timing distributions per trial (means of each trial), box plots per (scene, planner).
    rows = list(csv.DictReader(open(os.path.join(folder, "trials.csv"))))
    keys = [("t_per_ms", "perception per frame (ms)"), ("t_replan_ms", "replanning (ms)"), ("latency_median_ms", "end-to-end latency median (ms)")]
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.8))
    labels = [f"{s}\n{p}" for s in scenes for p in planners]
    for ax, (key, title) in zip(axes, keys):
        data = [[float(r[key]) for r in rows if r["scene"] == s and r["planner"] == p] for s in scenes for p in planners]
        ax.boxplot(data, labels=labels)
        ax.set_title(title)
        ax.tick_params(axis="x", labelsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "timings.png"), dpi=120)
    plt.close(fig)

    # Top views of the trajectories, one figure per scene, one panel per planner.
    outcome = {(r["scene"], r["planner"], r["seed"]): r["outcome"] for r in rows}
    traj = defaultdict(lambda: ([], []))
    for r in csv.DictReader(open(os.path.join(folder, "trajectories.csv"))):
        k = (r["scene"], r["planner"], r["seed"])
        traj[k][0].append(float(r["x"]))
        traj[k][1].append(float(r["y"]))
    for s in scenes:
        fig, axes = plt.subplots(len(planners), 1, figsize=(10, 2.2 * len(planners)), squeeze=False)
        for ax, p in zip(axes[:, 0], planners):
            for (ks, kp, seed), (xs, ys) in traj.items():
                if ks != s or kp != p:
                    continue
                ok = outcome.get((ks, kp, seed)) == "success"
                ax.plot(xs, ys, color="tab:green" if ok else "tab:red", lw=0.8, alpha=0.7)
                if not ok and xs:
                    ax.plot(xs[-1], ys[-1], "x", color="tab:red", ms=6)
            ax.set_title(f"{s}: {p} (green: reached the goal, red x: where a failed trial ended)", fontsize=9)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
        fig.tight_layout()
        fig.savefig(os.path.join(folder, f"trajectories_{s}.png"), dpi=120)
        plt.close(fig)
    print(f"wrote {folder}/success_rate.png, timings.png, trajectories_<scene>.png")


if __name__ == "__main__":
    main(sys.argv[1])
