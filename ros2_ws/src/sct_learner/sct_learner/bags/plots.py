"""Learning curves across runs in the style of the paper's Fig. 5 (matplotlib, Agg backend).

For every group of runs (e.g. one condition, several seeds) and every episode number n, a
run's rate is the fraction of success / spill / collision among its episodes n-w+1 .. n
(a trailing window of w episodes, shorter at the start).  The curve is the mean of that rate
across the group's runs that reached episode n, the band one standard deviation.  A fourth
panel shows the return the same way.  This module never imports rclpy.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..plots import rolling_rate
from ..episode_log import EpisodeRecord

METRICS = ('success', 'spill', 'collision', 'return')


def metric_series(records: Sequence[EpisodeRecord], metric: str) -> np.ndarray:
    """Per-episode values of a metric: 0/1 indicators, or the return."""
    if metric == 'success':
        return np.array([r.outcome == 'success' for r in records], dtype=float)
    if metric == 'spill':
        return np.array([r.spill for r in records], dtype=float)
    if metric == 'collision':
        return np.array([r.collision for r in records], dtype=float)
    if metric == 'return':
        return np.array([r.ret for r in records], dtype=float)
    raise ValueError(f'unknown metric {metric!r}; expected one of {METRICS}')


# Mean over the last `window` values at each index: the learner's windowed rate.
trailing_mean = rolling_rate


def group_curve(runs: Sequence[Sequence[EpisodeRecord]], metric: str,
                window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(episode numbers from 1, mean, std) of a metric's trailing rate across runs."""
    curves = [trailing_mean(metric_series(run, metric), window) for run in runs if run]
    if not curves:
        return np.array([]), np.array([]), np.array([])
    longest = max(len(c) for c in curves)
    stack = np.full((len(curves), longest), np.nan)
    for i, c in enumerate(curves):
        stack[i, :len(c)] = c
    count = np.sum(~np.isnan(stack), axis=0)
    mean = np.nansum(stack, axis=0) / count
    var = np.nansum((stack - mean) ** 2, axis=0) / count
    return np.arange(1, longest + 1), mean, np.sqrt(var)


def plot_learning_curves(groups: Mapping[str, Sequence[Sequence[EpisodeRecord]]], path,
                         window: int = 20, title: str | None = None) -> Path:
    """Draw success, spill and collision rate and return vs episodes; write a PNG to `path`."""
    # A bare Figure renders with the Agg canvas and leaves pyplot's global state alone.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.2 * len(METRICS), 3.4), layout='constrained')
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(METRICS))
    labels = {'success': 'success rate', 'spill': 'spill rate', 'collision': 'collision rate',
              'return': 'return'}
    for ax, metric in zip(axes, METRICS):
        for name, runs in groups.items():
            x, mean, std = group_curve(runs, metric, window)
            if x.size == 0:
                continue
            n = sum(1 for r in runs if r)
            line, = ax.plot(x, mean, label=f'{name} (n={n})')
            ax.fill_between(x, mean - std, mean + std, color=line.get_color(), alpha=0.2,
                            linewidth=0)
        ax.set_xlabel('episode')
        ax.set_ylabel(labels[metric] if metric == 'return' else f'{labels[metric]} '
                      f'(last {window})')
        if metric != 'return':
            ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize='small')
    if title:
        fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path
