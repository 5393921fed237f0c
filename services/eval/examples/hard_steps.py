"""Pictures of the hardest steps of a `set_dump` (with M rows): for the steps of largest need
(one per trial, from rank FROM of the steps sorted by need, 0 = the hardest), the map cells
(blue), V_t covered by the served sets (gold) and not (red), the served 95 % ellipses
(purple) and the robot (black).

    python3 hard_steps.py sets.csv out.png [FROM]      (numpy, matplotlib)
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from set_cover import TAU, load, scales  # noqa: E402  (set_cover imports set_family)


def main():
    steps = load(sys.argv[1])
    start = float(sys.argv[3]) if len(sys.argv) > 3 else 0.0
    need = np.array([np.quantile(scales(c, p), 0.95) for _, c, p, _, _ in steps])
    order = np.argsort(-need)[int(len(need) * start):]
    picked, trials = [], set()
    for i in order:
        if steps[i][0][0] not in trials:
            trials.add(steps[i][0][0])
            picked.append(i)
        if len(picked) == 8:
            break
    fig, axs = plt.subplots(2, 4, figsize=(20, 10))
    for ax, i in zip(axs.flat, picked):
        (trial, step), c, p, m, _ = steps[i]
        covered = scales(c, p) <= 1
        ax.scatter(m[:, 0], m[:, 1], s=4, c="tab:blue", marker="s")
        ax.scatter(p[covered, 0], p[covered, 1], s=3, c="gold")
        ax.scatter(p[~covered, 0], p[~covered, 1], s=3, c="red")
        for row in c:
            w, v = np.linalg.eigh(np.array([[row[4], row[5]], [row[5], row[6]]]))
            angle = np.degrees(np.arctan2(v[1, 1], v[0, 1]))
            size = (2 * np.sqrt(TAU * w[1]), 2 * np.sqrt(TAU * w[0]))
            ax.add_patch(Ellipse(row[2:4], *size, angle=angle, fill=False, color="purple"))
        ax.plot(c[0, 0], c[0, 1], "ko")
        ax.set_xlim(-5, 5)
        ax.set_ylim(-5, 5)
        ax.set_aspect("equal")
        ax.set_title(f"trial {trial} step {step}: need {need[i]:.2f}")
    plt.tight_layout()
    plt.savefig(sys.argv[2], dpi=60)


if __name__ == "__main__":
    main()
