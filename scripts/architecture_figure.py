"""Draw docs/figures/architecture.png: the folders of railvib_ros and the flow of data.

Run: ``python scripts/architecture_figure.py`` (matplotlib, the ``plot`` extra).
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "docs" / "figures" / "architecture.png"

# (x, y, width, height, title, lines, colour); units: figure-axis coordinates 0..16 x 0..9
BOXES = {
    "config": (0.2, 6.9, 2.6, 1.6, "config/", ["scenario YAML,", "schema, checks,", "digest"],
               "#eeeeee"),
    "track": (3.4, 6.9, 2.8, 1.6, "track/", ["vehicle, FE track,", "unevenness, defects:",
                                              "sleeper forces"], "#d6e6f5"),
    "ground": (3.4, 4.9, 2.8, 1.5, "ground/", ["layered half-space,", "mobility tables"],
               "#d9efd9"),
    "chain": (6.8, 6.0, 2.9, 2.5, "chain/", ["coupling: forces *", "impulse responses;",
                                              "hybrid (predict),", "line_array, das"], "#fbe5c8"),
    "analysis": (10.3, 6.9, 2.7, 1.6, "analysis/", ["octave bands, metrics,", "assessment"],
                 "#f3d9e9"),
    "io": (13.5, 6.9, 2.3, 1.6, "io/", ["CSV, NPZ, miniSEED,", "MCAP, DASDAE"], "#eeeeee"),
    "site": (6.8, 3.6, 2.9, 1.7, "site/", ["traffic, the world's", "ground motion,",
                                            "station recorders"], "#fbe5c8"),
    "instruments": (10.3, 3.6, 3.0, 1.7, "instruments/", ["transducer, digitiser,", "clock, faults;",
                                                           "monitoring/device"],
                    "#e3ddf3"),
    "score": (13.7, 3.6, 2.2, 1.7, "scoring", ["monitoring/score:", "detections vs", "ground truth"],
              "#eeeeee"),
    "world": (0.2, 0.4, 3.6, 1.9, "world (nodes/)", ["vehicle_track: trains,", "forces, pass_by, events",
                                                     "ground_propagation:", "geophones/velocity, das"],
              "#d6e6f5"),
    "devices": (4.6, 0.4, 3.5, 1.9, "devices (nodes/)", ["instruments_<STATION>,", "one process each:",
                                                          "sensors/raw, info, faults,", "monitor/*"],
                "#e3ddf3"),
    "monitor": (8.9, 0.4, 3.0, 1.9, "monitor (nodes/)", ["analyser: STA/LTA,", "bands, metrics,",
                                                          "assessment, /diagnostics"], "#f3d9e9"),
    "out": (12.7, 0.4, 3.1, 1.9, "back-ends (nodes/, io/)", ["railvib_record (MCAP,", "miniSEED), SeedLink,",
                                                              "MQTT, Foxglove: any topic"], "#eeeeee"),
}
ARROWS = [("config", "track"), ("track", "chain"), ("ground", "chain"), ("chain", "analysis"),
          ("analysis", "io"), ("chain", "site"), ("site", "instruments"),
          ("instruments", "score"), ("world", "devices"), ("devices", "monitor"),
          ("monitor", "out")]


def _anchor(box, other):
    x, y, w, h = BOXES[box][:4]
    ox, oy, ow, oh = BOXES[other][:4]
    cx, cy, ocx, ocy = x + w / 2, y + h / 2, ox + ow / 2, oy + oh / 2
    if abs(ocx - cx) >= abs(ocy - cy) * 1.2:
        return (x + w if ocx > cx else x, cy)
    return (cx, y if ocy < cy else y + h)


def main():
    """Write the figure."""
    fig, ax = plt.subplots(figsize=(16, 9), dpi=80)
    ax.set_xlim(0, 16)
    ax.set_ylim(0, 9.2)
    ax.axis("off")
    ax.text(0.2, 8.85, "Offline chain (railvib_predict, railvib_site, railvib_campaign): "
            "plain numpy/scipy, no ROS", fontsize=14, weight="bold")
    ax.text(0.2, 2.75, "Live installation (railvib_launch, railvib_hosts): world → devices → "
            "monitor, each a ROS 2 process running the same objects", fontsize=14,
            weight="bold")
    ax.plot([0.2, 15.8], [3.15, 3.15], color="#999999", lw=1, ls="--")
    for name, (x, y, w, h, title, lines, colour) in BOXES.items():
        ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.05", fc=colour,
                                    ec="#444444", lw=1.2))
        ax.text(x + 0.12, y + h - 0.3, title, fontsize=12.5, weight="bold", va="center")
        for i, line in enumerate(lines):
            ax.text(x + 0.12, y + h - 0.72 - 0.36 * i, line, fontsize=11, va="center")
    for a, b in ARROWS:
        ax.add_patch(FancyArrowPatch(_anchor(a, b), _anchor(b, a), arrowstyle="-|>",
                                     mutation_scale=18, lw=1.6, color="#333333"))
    ax.text(0.2, 3.4, "nodes/ are thin adapters: site/, instruments/, monitoring/ and chain/ "
            "compute, the nodes route messages (their topics: docs/reference.md)",
            fontsize=11, style="italic")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, bbox_inches="tight")
    print(OUT)


if __name__ == "__main__":
    main()
