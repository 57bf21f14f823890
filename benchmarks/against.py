"""
This tree's benchmarks against another commit's, side by side in one sitting, alternated.

Run with ``python3 -m benchmarks.against REV [--rounds 3] [--only NAME ...] [--out FILE]``
in a shell with this tree's package sourced (REV: a commit, e.g. the 0.4.0 release).
REV is checked out beside, in a git worktree under
``~/.cache/quad_attitude_sim/against/<commit>``, built there with colcon and warmed
(its kernels compiled) once. Then each round runs ``benchmarks.bench --only ...`` of both
trees, each in its own sourced install, in alternating order (base first in odd rounds),
so that the machine's drift falls on both alike.

Every numeric figure the two reports share is compared on its median over the rounds:
times (``_us``, ``_ns``, ``ns_per``, seconds) are better lower, rates (``per_s``,
``_hz``) better higher; a figure whose name says neither is listed without a verdict.
``WORSE`` marks a figure more than ``--tolerance`` (5 % by default) worse than the base.
The floors and the plain baselines the reports carry (numpy, plain float) are compared
too: they ran the same code in both trees, so their spread is the sitting's noise.
When that noise is larger than the tolerance, :mod:`.instructions` counts the work per
call of the same workloads in both trees (callgrind), which the load does not move.
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CACHE = os.path.join(os.path.expanduser('~'), '.cache', 'quad_attitude_sim', 'against')
SKIP = ('machine', 'smoke', 'domain', 'load_at_start', 'load_at_end', 'raw', 'targets',
        'rounds', 'n', 'N', 'num_envs', 'steps', 'count', 'min', 'max')
LOWER = ('_us', '_ns', 'ns_per', 'us_per', '_ms', 'seconds', 'latency', 'wall_s', '_s.')
# Each mark ends a name's part ('.'): 'per_s.' is a rate, 'us_per_step' is not.
HIGHER = ('per_s.', 'steps_s.', '_hz.', 'rate', 'throughput')


def _run(command, cwd):
    return subprocess.run(['bash', '-c', command], cwd=cwd, check=True)


def prepare(rev):
    """Check rev out beside (once), build and warm it; return its tree."""
    sha = subprocess.run(['git', 'rev-parse', '--verify', f'{rev}^{{commit}}'], cwd=ROOT,
                         check=True, capture_output=True, text=True).stdout.strip()
    tree = os.path.join(CACHE, sha[:12])
    if not os.path.exists(os.path.join(tree, 'install', 'setup.bash')):
        os.makedirs(CACHE, exist_ok=True)
        if not os.path.exists(tree):
            _run(f'git worktree add --detach {tree} {sha}', ROOT)
        _run('colcon build --packages-select quad_attitude_sim '
             '--event-handlers console_cohesion- > /dev/null', tree)
        _run('source install/setup.bash && python3 -m quad_attitude_sim.cli.warm', tree)
    return tree


def bench(tree, only, out):
    """Run tree's benchmarks (only these names) in its own install; return the report."""
    names = ' '.join(only)
    _run(f'source install/setup.bash && python3 -m benchmarks.bench --only {names} '
         f'--out {out} > {out}.txt', tree)
    with open(out) as f:
        return json.load(f)


def flatten(report, prefix=''):
    """Return {dotted path: number} of a report's figures (a stats dict gives its median)."""
    out = {}
    if isinstance(report, dict):
        if 'median' in report and isinstance(report['median'], (int, float)):
            return {prefix: float(report['median'])}
        for key, value in report.items():
            if key in SKIP:
                continue
            out.update(flatten(value, f'{prefix}.{key}' if prefix else str(key)))
    elif isinstance(report, list):
        for i, value in enumerate(report):
            label = value.get('N', i) if isinstance(value, dict) else i
            out.update(flatten(value, f'{prefix}[{label}]'))
    elif isinstance(report, (int, float)) and not isinstance(report, bool):
        if math.isfinite(report):
            out[prefix] = float(report)
    return out


def direction(path):
    """Return -1 (lower is better), +1 (higher is better) or 0 (unknown) for a figure."""
    name = path.lower() + '.'
    if path.startswith('ratios.'):
        return 0
    if any(mark in name for mark in HIGHER):
        return 1
    if any(mark in name for mark in LOWER):
        return -1
    return 0


def compare(base_runs, current_runs, tolerance):
    """Return the rows (path, base, current, current / base, verdict) over shared figures."""
    base = [flatten(r) for r in base_runs]
    current = [flatten(r) for r in current_runs]
    shared = sorted(set.intersection(*(set(r) for r in base + current)))
    rows = []
    for path in shared:
        b = statistics.median(r[path] for r in base)
        c = statistics.median(r[path] for r in current)
        ratio = c / b if b else math.nan
        sense = direction(path)
        if sense == 0 or not math.isfinite(ratio):
            verdict = ''
        elif (ratio - 1.0) * sense < -tolerance:
            verdict = 'WORSE'
        elif (ratio - 1.0) * sense > tolerance:
            verdict = 'better'
        else:
            verdict = 'same'
        rows.append((path, b, c, ratio, verdict))
    return rows


def main(argv=None):
    """Prepare the base, alternate the rounds, print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('rev', help='the base commit (e.g. the 0.4.0 release)')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--only', nargs='+', default=['rk4', 'batch', 'envs', 'rotors'],
                        help="benchmarks.bench's names (default: rk4 batch envs rotors)")
    parser.add_argument('--tolerance', type=float, default=0.05)
    parser.add_argument('--out', default=os.path.join(ROOT, 'out', 'against.json'))
    options = parser.parse_args(argv)
    base_tree = prepare(options.rev)
    _run('source install/setup.bash && python3 -m quad_attitude_sim.cli.warm', ROOT)
    os.makedirs(os.path.dirname(options.out), exist_ok=True)
    runs = {'base': [], 'current': []}
    for k in range(options.rounds):
        order = ('base', 'current') if k % 2 == 0 else ('current', 'base')
        for side in order:
            tree = base_tree if side == 'base' else ROOT
            out = f'{options.out}.{side}{k}.json'
            print(f'round {k + 1}/{options.rounds}: {side}', file=sys.stderr, flush=True)
            runs[side].append(bench(tree, options.only, out))
    rows = compare(runs['base'], runs['current'], options.tolerance)
    width = max(len(r[0]) for r in rows) if rows else 10
    lines = [f'{"figure":<{width}} {"base":>12} {"current":>12} {"cur/base":>9}  verdict']
    lines += [f'{p:<{width}} {b:>12.5g} {c:>12.5g} {r:>9.3f}  {v}' for p, b, c, r, v in rows]
    worse = [r for r in rows if r[4] == 'WORSE']
    lines.append(f'{len(rows)} figures, {len(worse)} worse than {options.rev} by more than '
                 f'{options.tolerance:.0%} (median of {options.rounds} alternated rounds)')
    print('\n'.join(lines))
    with open(options.out, 'w') as f:
        json.dump({'rev': options.rev, 'rows': rows, 'runs': runs}, f, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
