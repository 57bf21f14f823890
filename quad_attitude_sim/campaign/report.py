"""
A campaign's report from its results file: summary, sensitivities, worst cases, figures.

:func:`summarise` reads ``results.parquet`` one column at a time and returns the
campaign's figures as a dict (written to ``summary.json`` by :func:`write`): the pass
rate and its two-sided 95 % Clopper-Pearson interval, the failure rate's one-sided upper
bounds (97.5 %, the interval's end, and 95 %), the failures per criterion, the worst
runs (least margin), and per sampled parameter the failure rate per decile, whether it
alone separates the failures, and the standardised logistic-regression coefficient with
its standard error. The regression's design matrix is held whole: n rows of 1 + p
float64 (184 MB for the shipped campaign's 22 parameters at 1e6 runs).
:func:`write` adds ``summary.txt`` and the figures: ``campaign_histograms.png`` (each
figure's histogram, failures stacked), ``campaign_failures.png`` (failures against the
parameters they are most sensitive to) and ``campaign_deciles.png``.
"""

import json
import math
import os

import numpy as np

from . import stats
from .runs import FIGURES, has_threshold
from ..control import metrics

__all__ = ['summarise', 'write']

# Points per class drawn in the scatter figure.
_SCATTER = 20000
UNITS = {'rise_time': 's', 'overshoot': '%', 'settling_time': 's', 'peak_error': 'rad',
         'final_error': 'rad', 'saturation_time': 's'}


def _column(file, name):
    return file.read([name]).column(0).to_numpy(zero_copy_only=False)


def _parameters(config):
    """Return the sampled parameters that vary, in sampling order."""
    return [name for name, dist in config.sampled.items() if dist.varies]


def _ranking(config, figures):
    """Return each run's rank key, least first: its margin (peak_error with no threshold)."""
    margin = np.asarray(figures['margin'], dtype=float)
    if has_threshold(config):
        return margin
    peak = np.asarray(figures['peak_error'], dtype=float)
    return np.where(np.isfinite(margin), -np.where(np.isnan(peak), np.inf, peak), margin)


def summarise(config, path, confidence=0.95):
    """
    Return the campaign's statistics (a JSON-ready dict) from its results file.

    confidence: the two-sided pass-rate interval's (``confidence``); the failure rate's
    bounds are one-sided: ``failure_rate_upper_bound`` at (1 + confidence) / 2 (the
    interval's end, ``failure_rate_upper_bound_confidence``) and every bound of
    ``failure_rate_upper_bounds`` (one-sided at confidence and at (1 + confidence) / 2,
    keyed by their confidence).
    """
    import pyarrow.parquet as pq
    file = pq.ParquetFile(path)
    n = file.metadata.num_rows
    passed = _column(file, 'passed').astype(bool)
    failed = ~passed
    failures = int(failed.sum())
    figures = {name: _column(file, name) for name in FIGURES}
    index = _column(file, 'index')
    low, high = stats.clopper_pearson(n - failures, n, confidence)
    one_sided = (1.0 + confidence) / 2.0
    bounds = {f'{c:g}': stats.upper_bound(failures, n, c) for c in (confidence, one_sided)}
    criteria = {'diverged': int(np.count_nonzero(figures['diverged']))}
    if 'controller_failed' in file.schema_arrow.names:
        criteria['controller_failed'] = int(np.count_nonzero(
            _column(file, 'controller_failed')))
    for key, threshold in config.thresholds.items():
        if key == 'clamped':
            if not threshold:
                criteria['clamped'] = int(np.count_nonzero(figures['clamped']))
            continue
        with np.errstate(invalid='ignore'):
            criteria[key] = int(np.count_nonzero(~(figures[key] <= threshold)))
    positions = stats.worst(_ranking(config, figures))
    worst = [{'index': int(index[k]), **{name: _plain(figures[name][k]) for name in FIGURES}}
             for k in positions.tolist()]
    if 'failure' in file.schema_arrow.names:
        # A node campaign's failure reason (null for a run whose node answered).
        reasons = file.read(['failure']).column(0).take(positions).to_pylist()
        for w, reason in zip(worst, reasons):
            w['failure'] = reason
    del figures
    names = _parameters(config)
    # The regression's design matrix, whole: (1 + parameters) float64 columns of n rows.
    design = np.empty((n, 1 + len(names)), order='F')
    design[:, 0] = 1.0
    sensitivity = {}
    for j, name in enumerate(names):
        values = _column(file, name)
        edges, rates, runs = stats.deciles(values, failed)
        separates = stats.separation(values, failed)
        sensitivity[name] = {'decile_edges': edges.tolist(),
                             'failure_rate': [_plain(r) for r in rates],
                             'runs': runs.tolist(),
                             'separates': None if separates is None else dict(zip(
                                 ('failures', 'passes_to', 'failures_from'), separates))}
        np.subtract(values, values.mean(), out=design[:, 1 + j])
        design[:, 1 + j] /= float(values.std()) or 1.0
    separating = [name for name in names if sensitivity[name]['separates']]
    fit = (stats.logistic(design, failed, names, separating) if names else
           {'status': 'no parameter', 'coefficients': {}, 'standard_errors': {}})
    del design
    for name in names:
        sensitivity[name]['logistic_coefficient'] = _plain(fit['coefficients'][name])
        sensitivity[name]['logistic_standard_error'] = _plain(fit['standard_errors'][name])
    return {
        'runs': n, 'passed': n - failures, 'failed': failures,
        'pass_rate': (n - failures) / n,
        'pass_rate_interval': [low, high], 'confidence': confidence,
        'interval': 'two-sided exact binomial (Clopper-Pearson)',
        'failure_rate_upper_bound': bounds[f'{one_sided:g}'],
        'failure_rate_upper_bound_confidence': one_sided,
        'failure_rate_upper_bounds': bounds,
        'failures_by_criterion': criteria, 'thresholds': config.thresholds,
        'worst': worst, 'logistic': fit['status'], 'sensitivity': sensitivity,
        'figures': {name: _figure_summary(_column(file, name)) for name in metrics.FIELDS},
        'controller': {'kind': config.kind, 'target': config.target,
                       'saturation_reported': bool(
                           np.isfinite(_column(file, 'saturation_time')).any() or n == 0)},
    }


def _plain(value):
    value = value.item() if hasattr(value, 'item') else value
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ('inf' if value > 0 else '-inf')
    return value


def _figure_summary(values):
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return {'reached': 0}
    return {'reached': int(finite.size), 'mean': float(finite.mean()),
            'p50': float(np.quantile(finite, 0.5)), 'p99': float(np.quantile(finite, 0.99)),
            'max': float(finite.max())}


def _lines(summary, config, timing=None):
    low, high = summary['pass_rate_interval']
    bounds = ', '.join(f'<= {v:.3g} at one-sided {100 * float(c):g} %'
                       for c, v in sorted(summary['failure_rate_upper_bounds'].items(),
                                          reverse=True))
    lines = [f'{summary["runs"]} runs of {config.duration:g} s ({config.steps} steps of '
             f'{config.vehicle.step_size:g} s): {summary["passed"]} passed, '
             f'{summary["failed"]} failed',
             f'pass rate {summary["pass_rate"]:.6f}, two-sided {100 * summary["confidence"]:g}'
             f' % Clopper-Pearson interval [{low:.6g}, {high:.6g}]; failure rate {bounds}',
             'failures by criterion: ' + ', '.join(
                 f'{k} {v}' for k, v in summary['failures_by_criterion'].items())]
    controller = summary.get('controller', {})
    if controller.get('kind', 'reference') != 'reference':
        lines.append(f'controller: {controller["kind"]} {controller["target"]}' + (
            '' if controller['saturation_reported'] else
            '; saturation_time is null: the controller does not report its saturation'))
    if timing:
        lines.append(f'{timing["runs_run"]} runs in {timing["seconds"]:.1f} s: '
                     f'{timing["runs_per_second"]:.0f} runs/s, '
                     f'{timing["body_steps_per_second"]:.3g} body-steps/s')
    lines.append('worst runs (index: margin = least (threshold - figure) / threshold, -inf = '
                 'diverged, clamped or not reached):')
    for w in summary['worst'][:5]:
        lines.append(f'  {w["index"]}: {_margin(w["margin"])} ' + ', '.join(
            f'{k} {w[k]:.4g}' if isinstance(w[k], float) else
            f'{k} {"not reached" if w[k] is None else w[k]}' for k in metrics.FIELDS)
            + (f', failure {w["failure"]}' if w.get('failure') else ''))
    lines.append('sensitivity of failure (standardised logistic coefficient +- its standard '
                 'error; failure rate in the lowest and highest decile):')
    if summary['logistic'] in ('no failure', 'all failed'):
        lines.append(f'  no logistic regression: {summary["logistic"]}')
    elif summary['logistic'] == 'separated':
        lines.append('  the logistic regression has no maximum-likelihood fit: the parameters '
                     'together separate the failures from the passes')
    for name, s in _ranked(summary)[:10]:
        rates = s['failure_rate']
        lines.append(f'  {name}: {_coefficient(s)}; {_rate(rates[0])} .. {_rate(rates[-1])}')
    return lines


def _ranked(summary):
    """Return the sensitivities, a parameter that separates the failures first."""
    return sorted(summary['sensitivity'].items(),
                  key=lambda kv: -math.inf if kv[1]['separates'] else
                  -abs(kv[1]['logistic_coefficient'] or 0.0))


def _coefficient(s):
    separates = s['separates']
    if separates:
        at, side = separates['failures_from'], separates['failures']
        return (f'separates the failures (every failure {">=" if side == "high" else "<="} '
                f'{at:.4g}, every pass '
                f'{"<=" if side == "high" else ">="} {separates["passes_to"]:.4g})')
    coefficient = s['logistic_coefficient']
    if coefficient is None:
        return 'n/a'
    return f'{coefficient:+.3f} +- {s["logistic_standard_error"]:.3f}'


def _margin(value):
    return value if isinstance(value, str) else f'{value:.3g}'


def _rate(value):
    return 'n/a' if value is None else f'{value:.3g}'


def _figures(config, path, summary, out):
    """Write the campaign's figures; return their paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import pyarrow.parquet as pq
    file = pq.ParquetFile(path)
    passed = _column(file, 'passed').astype(bool)
    written = []
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for ax, name in zip(axes.ravel(), metrics.FIELDS):
        values = _column(file, name)
        finite = np.isfinite(values)
        if finite.any():
            bins = np.histogram_bin_edges(values[finite], bins=40)
            ax.hist([values[finite & passed], values[finite & ~passed]], bins=bins,
                    stacked=True, color=['tab:blue', 'tab:red'], label=['passed', 'failed'])
        ax.set_xlabel(f'{name} ({UNITS[name]})')
        ax.set_ylabel('runs')
        ax.set_yscale('log')
        ax.set_title(f'{name}: {int(finite.sum())} of {len(values)} reached', fontsize=9)
    axes[0, 0].legend()
    fig.suptitle(f'Campaign of {summary["runs"]} runs: figures (pass rate '
                 f'{summary["pass_rate"]:.4g})')
    fig.tight_layout()
    written.append(os.path.join(out, 'campaign_histograms.png'))
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)

    ranked = _ranked(summary)[:6]
    if ranked:
        rng = np.random.default_rng(0)
        metric = max(((k, v) for k, v in summary['failures_by_criterion'].items()
                      if k in UNITS), key=lambda kv: kv[1], default=('peak_error', 0))[0]
        y = _column(file, metric)
        fig, axes = plt.subplots(2, 3, figsize=(13, 7))
        for ax, (name, s) in zip(axes.ravel(), ranked):
            x = _column(file, name)
            for mask, colour, label in ((passed, 'tab:blue', 'passed'),
                                        (~passed, 'tab:red', 'failed')):
                where = np.flatnonzero(mask)
                if where.size > _SCATTER:
                    where = rng.choice(where, _SCATTER, replace=False)
                ax.scatter(x[where], y[where], s=3, color=colour, label=label, alpha=0.5)
            c = s['logistic_coefficient']
            ax.set_title(f'{name} (coefficient {c:+.2f})' if c is not None else name,
                         fontsize=9)
            ax.set_xlabel(name)
            ax.set_ylabel(f'{metric} ({UNITS[metric]})')
        for ax in axes.ravel()[len(ranked):]:
            ax.axis('off')
        axes[0, 0].legend()
        fig.suptitle('Campaign: failures against the parameters failure is most sensitive to')
        fig.tight_layout()
        written.append(os.path.join(out, 'campaign_failures.png'))
        fig.savefig(written[-1], dpi=100)
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(9, 5))
        peak = 0.0
        for name, s in ranked:
            rates = [np.nan if r is None else r for r in s['failure_rate']]
            ax.plot(range(1, len(rates) + 1), rates, marker='o', label=name)
            peak = max([peak] + [r for r in rates if r == r])
        ax.set_xlabel('decile of the parameter')
        ax.set_ylabel('failure rate')
        # A rate is in [0, 1]: the axis starts at 0 (and with no failure shows all of it).
        ax.set_ylim(0.0, 1.05 * peak if peak > 0.0 else 1.0)
        ax.set_title('Campaign: failure rate per decile of each parameter'
                     + ('' if peak > 0.0 else ' (no run failed)'))
        ax.legend(fontsize=8)
        fig.tight_layout()
        written.append(os.path.join(out, 'campaign_deciles.png'))
        fig.savefig(written[-1], dpi=100)
        plt.close(fig)
    return written


def write(config, path, out, timing=None, figures=True):
    """Write summary.json, summary.txt and the figures into out; return (summary, lines)."""
    summary = summarise(config, path)
    if timing:
        summary['timing'] = timing
    lines = _lines(summary, config, timing)
    with open(os.path.join(out, 'summary.json'), 'w') as f:
        json.dump(summary, f, indent=1)
    with open(os.path.join(out, 'summary.txt'), 'w') as f:
        f.write('\n'.join(lines) + '\n')
    if figures:
        summary['written'] = _figures(config, path, summary, out)
    return summary, lines
