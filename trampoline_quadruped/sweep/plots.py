"""
Plots of a sweep table: a line plot for one swept key, heatmaps for two.

One swept key: each metric against the value, the mean over seeds with the seed spread
(min to max) as a band and each seed as a dot. Two keys: one heatmap per metric of the mean
over seeds, each cell annotated ``mean`` and ``+- std`` over seeds. Error rows are left
out (a point with no finished seed is blank). Non-numeric values (a model name) are placed
at even spacing.
"""
from pathlib import Path
from typing import Any, Dict, List, Mapping, Sequence

import numpy as np

#: metrics plotted by default
PLOT_METRICS = ('stance_s', 'flight_s', 'hop_height_m', 'two_leg_landings', 'pitch_rms_rad',
                'tipped')


def _num(v: Any) -> float:
    if v is None or v == '':
        return float('nan')
    try:
        return float(v)
    except (TypeError, ValueError):
        return float('nan')


def _axis(values: Sequence[Any]):
    """Positions and tick labels of the swept values (numeric if all are numbers)."""
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    if numeric:
        return [float(v) for v in values], None
    return list(range(len(values))), [str(v) for v in values]


def _by_point(rows: Sequence[Mapping[str, Any]], metric: str) -> Dict[int, List[float]]:
    out: Dict[int, List[float]] = {}
    for r in rows:
        if r.get('error'):
            continue
        v = _num(r.get(metric))
        if np.isfinite(v):
            out.setdefault(int(r['point']), []).append(v)
    return out


def plot_sweep(rows: Sequence[Mapping[str, Any]], keys: Sequence[Any], columns: Sequence[str],
               grid: Sequence[Mapping[str, Any]], out_dir: Path,
               metrics: Sequence[str] = PLOT_METRICS) -> List[Path]:
    """
    Draw the sweep's plots into ``out_dir``; return the files written ([] for 0 or > 2 keys).

    :param rows: the table rows (``point``, ``seed``, metrics, ``error``).
    :param keys: the :class:`~.grid.SweptKey` list; ``columns`` their column names.
    :param grid: the points (``grid[i][key.key]`` = value).
    """
    if len(keys) not in (1, 2):
        return []
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    written = []
    if len(keys) == 1:
        k = keys[0]
        xs, labels = _axis(k.values)
        fig, axes = plt.subplots(len(metrics), 1, figsize=(6.5, 2.0 * len(metrics)),
                                 sharex=True, squeeze=False)
        for ax, m in zip(axes[:, 0], metrics):
            per = _by_point(rows, m)
            mean = np.array([np.mean(per[i]) if i in per else np.nan for i in range(len(xs))])
            lo = np.array([np.min(per[i]) if i in per else np.nan for i in range(len(xs))])
            hi = np.array([np.max(per[i]) if i in per else np.nan for i in range(len(xs))])
            ax.fill_between(xs, lo, hi, alpha=0.25, label='seed spread (min..max)')
            ax.plot(xs, mean, 'o-', label='mean over seeds')
            for i, vals in per.items():
                ax.plot([xs[i]] * len(vals), vals, '.', color='k', ms=3)
            ax.set_ylabel(m)
            ax.grid(True, alpha=0.3)
        axes[0, 0].legend(fontsize=7)
        axes[-1, 0].set_xlabel(k.key)
        if labels:
            axes[-1, 0].set_xticks(xs)
            axes[-1, 0].set_xticklabels(labels)
        fig.tight_layout()
        path = out_dir / f'sweep_{columns[0]}.png'
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
        return written
    ka, kb = keys
    na, nb = len(ka.values), len(kb.values)
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.6 * len(metrics), 3.4), squeeze=False)
    for ax, m in zip(axes[0], metrics):
        per = _by_point(rows, m)
        mean = np.full((na, nb), np.nan)
        std = np.full((na, nb), np.nan)
        for i in range(na * nb):
            if i in per:
                mean[i // nb, i % nb] = np.mean(per[i])
                std[i // nb, i % nb] = np.std(per[i])
        im = ax.imshow(mean, origin='lower', aspect='auto', cmap='viridis')
        fig.colorbar(im, ax=ax, fraction=0.046)
        for a in range(na):
            for b in range(nb):
                if np.isfinite(mean[a, b]):
                    ax.text(b, a, f'{mean[a, b]:.3g}\n+-{std[a, b]:.2g}', ha='center',
                            va='center', fontsize=6, color='w')
        ax.set_xticks(range(nb))
        ax.set_xticklabels([str(v) for v in kb.values], fontsize=7, rotation=45)
        ax.set_yticks(range(na))
        ax.set_yticklabels([str(v) for v in ka.values], fontsize=7)
        ax.set_xlabel(kb.key, fontsize=8)
        ax.set_ylabel(ka.key, fontsize=8)
        ax.set_title(f'{m} (mean +- std over seeds)', fontsize=8)
    fig.tight_layout()
    path = out_dir / f'sweep_{columns[0]}_{columns[1]}.png'
    fig.savefig(path, dpi=100)
    plt.close(fig)
    written.append(path)
    return written
