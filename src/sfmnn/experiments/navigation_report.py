"""What `sfmnn navigate` writes: the Markdown table, the bar chart (predictors side by side, with their
95 % Wilson intervals) and an episode's film (through `sfmnn animate`'s drawing)."""

from __future__ import annotations

import numpy as np

from sfmnn.experiments.animation import Film, animate
from sfmnn.experiments.plots import pyplot


def _num(value, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _rate(summary: dict, key: str) -> str:
    lo, hi = summary[f"{key}_ci"]
    return f"{_num(summary[key])} [{lo:.2f}, {hi:.2f}]"


def markdown_table(scenario: str, results: dict) -> str:
    """One row per predictor: rates with their 95 % Wilson intervals, the means, the cycle's ms."""
    lines = [f"{scenario}: " + ", ".join(f"{name} {s['episodes']} episodes" for name, s in results.items()), "",
             "| predictor | success [95% CI] | collision [95% CI] | timeout | time to goal (s) | path (m) | min distance (m) | "
             "personal space (s) | jerk (m/s^3) | cycle median / p99 (ms) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in results.items():
        lines.append(f"| {name} | {_rate(s, 'success')} | {_rate(s, 'collision')} | {_num(s['timeout'])} | {_num(s['time_to_goal'])} | "
                     f"{_num(s['path_length'])} | {_num(s['min_distance'])} | {_num(s['personal_space_s'])} | {_num(s['jerk'], 1)} | "
                     f"{_num(s['cycle_ms_median'], 1)} / {_num(s['cycle_ms_p99'], 1)} |")
    return "\n".join(lines)


def bar_chart(scenario: str, results: dict, path) -> None:
    """Success and collision rates per predictor side by side, 95 % Wilson intervals as error bars, and
    the time to goal over successful episodes; a PNG at path."""
    plt = pyplot()
    names = list(results)
    x = np.arange(len(names))
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(max(6.0, 1.3 * len(names) + 3), 3.6))
    for offset, key, colour in ((-0.2, "success", "tab:green"), (0.2, "collision", "tab:red")):
        value = np.array([results[n][key] or 0.0 for n in names])
        ci = np.array([results[n][f"{key}_ci"] for n in names])
        ax.bar(x + offset, value, 0.4, yerr=np.abs(ci.T - value), capsize=3, color=colour, label=key)
    ax.set_xticks(x, names, rotation=30, ha="right")
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("rate (95% Wilson interval)")
    ax.legend(fontsize=8)
    ax.set_title(scenario, fontsize=9)
    ttg = [results[n]["time_to_goal"] or 0.0 for n in names]
    bx.bar(x, ttg, 0.6, color="tab:blue")
    bx.set_xticks(x, names, rotation=30, ha="right")
    bx.set_ylabel("time to goal, successful (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def animate_run(run, title: str, path) -> None:
    """An episode (sfmnn.navigate.episodes.EpisodeRun) as a GIF: the people, their bodies, the robot."""
    walls = np.asarray(run.episode.walls, float).reshape(-1, 2, 2)
    film = Film(run.people, 0.1, walls, radius=run.radii, title=title, t0=0.0, robot=run.robot,
                robot_radius=run.episode.robot_radius)
    animate(film, path)


__all__ = ["animate_run", "bar_chart", "markdown_table"]
