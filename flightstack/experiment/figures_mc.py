"""Box plots of the Monte-Carlo metric distributions, one panel per metric, one box per controller."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

PANELS = (
    ("channels", "x", "rmse", "RMSE x [m]"),
    ("channels", "y", "rmse", "RMSE y [m]"),
    ("channels", "z", "rmse", "RMSE z [m]"),
    ("channels", "y", "max_abs", "max |e_y| [m]"),
    ("channels", "z", "settling_s", "settling z [s]"),
    ("inputs", "thrust", "tv_per_s", "TV thrust [N/s]"),
    ("inputs", "tau_x", "tv_per_s", "TV τx [N·m/s]"),
    ("inputs", "thrust", "hf_share", "HF share thrust"),
)


def write_boxplots(path: Path, names, panel_values: Callable[[str, str, str, str], tuple[list, int]],
                   metrics: dict) -> Path:
    """`panel_values(controller, group, channel, key)` → (the values of the runs that did not diverge, the
    number that diverged)."""
    fig = Figure(figsize=(14, 7), dpi=110)
    FigureCanvasAgg(fig)
    names = list(names)
    for i, (group, ch, key, label) in enumerate(PANELS):
        ax = fig.add_subplot(2, 4, i + 1)
        data, labels = [], []
        for name in names:
            vals, n_div = panel_values(name, group, ch, key)
            data.append(vals if vals else [float("nan")])
            labels.append(name + (f"\n({n_div} div.)" if n_div else ""))
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(names) + 1), labels, fontsize=8)
        ax.set_title(label, fontsize=10)
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"Monte-Carlo on {metrics['base_scenario']} [{metrics['config']}]: {metrics['runs']} runs, "
                 f"mass/inertia ±20 %, disturbance amplitude ×[0.5, 1.5], random phase", fontsize=11)
    fig.tight_layout()
    fig.savefig(path)
    return path
