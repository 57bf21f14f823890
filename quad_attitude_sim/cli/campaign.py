"""
``study campaign``, ``campaign-replay``, ``campaign-plan``: Monte Carlo campaigns from the shell.

``study campaign --config campaign.yaml [--out DIR] [--workers N | --scheduler ADDRESS]
[--resume]`` validates the configuration (a bad one is refused before any run, naming
its key), runs every block with a progress bar (runs, runs per second, time left),
writes ``DIR/results.parquet`` (one row per run), ``summary.txt``, ``summary.json`` and
the figures, and prints the summary; ``--controller KIND:TARGET`` flies another
controller (``docs/campaigns.md``, Your controller), ``--controller-node 'COMMAND'`` or
``--controller-node-class module:Class`` a ROS 2 controller node over DDS (Your ROS 2
node). ``study campaign-replay --out DIR --index I``
runs run I again offline from its row, checks that every figure comes back bit for bit,
and with ``--params-out P`` writes the parameter files that replay it over ROS; a run
of a python controller is replayed by running its whole block again.
``study campaign-plan --failure-rate P [--confidence C] [--failures K ...]`` prints the
runs a campaign needs to claim a failure rate <= P at one-sided confidence C with no
failure among them, and with K failures allowed (the exact binomial bound,
:func:`..campaign.stats.runs_needed`).
``--method importance|search|sobol`` runs a method of :mod:`..campaign.methods` instead
of plain Monte Carlo (its runs replay the same way).
"""

import json
import math
import os
import sys

__all__ = ['COMMANDS', 'add_parsers', 'main']

COMMANDS = ('campaign', 'campaign-replay', 'campaign-plan')


def add_parsers(sub):
    """Add the campaign subcommands to study's subparsers."""
    text = 'a Monte Carlo campaign of the closed loop (docs/campaigns.md)'
    p = sub.add_parser('campaign', help=text, description=text)
    p.add_argument('--config', required=True, metavar='FILE', help='campaign YAML file')
    p.add_argument('--out', default=os.path.join('out', 'campaign'), metavar='DIR',
                   help='folder for results.parquet, the summary and figures '
                        '(default: out/campaign)')
    p.add_argument('--workers', type=int, default=os.cpu_count() or 1, metavar='N',
                   help='local worker processes (default: one per core; 1 runs in this '
                        'process)')
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help="a Dask scheduler's address (e.g. tcp://10.0.0.5:8786) to run on "
                        'its cluster instead')
    p.add_argument('--resume', action='store_true',
                   help='keep the blocks already written to --out and run the missing ones')
    p.add_argument('--controller', metavar='KIND:TARGET',
                   help='the controller to fly, replacing controller.kind and .target: '
                        'reference (the default), python:module:Class '
                        '(e.g. python:examples.numpy_cascade:NumpyCascade), '
                        'compiled:module:function or policy:FILE.onnx')
    nodes = p.add_mutually_exclusive_group()
    nodes.add_argument('--controller-node', metavar="'COMMAND'",
                       help='fly the runs through a ROS 2 controller node: COMMAND is '
                            'started once per vehicle with --ros-args -r __ns:=/<vehicle> '
                            '-p use_sim_time:=true --params-file <its gains> appended '
                            '(controller.kind node)')
    nodes.add_argument('--controller-node-class', metavar='MODULE:CLASS',
                       help="fly the runs through an rclpy Node class: a fleet's instances "
                            'in one child process, one executor (controller.kind node_class)')
    p.add_argument('--no-figures', action='store_true', help='write no figures')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p.add_argument('--method', default='monte-carlo',
                   choices=('monte-carlo', 'importance', 'search', 'sobol'),
                   help='monte-carlo: campaign.runs plain runs (default); importance: the '
                        'failure rate by cross-entropy importance sampling in campaign.runs '
                        'runs; search: the worst runs by CMA-ES in campaign.runs runs; '
                        'sobol: Sobol indices from a Saltelli sample of N = 1024 '
                        '(docs/campaigns.md, Methods)')
    text = 'run one campaign run again offline (bit for bit), or write its ROS parameters'
    p = sub.add_parser('campaign-replay', help=text, description=text)
    p.add_argument('--out', default=os.path.join('out', 'campaign'), metavar='DIR',
                   help='the campaign folder (default: out/campaign)')
    p.add_argument('--index', type=int, metavar='I',
                   help='the run to replay (default: the worst run)')
    p.add_argument('--params-out', metavar='DIR',
                   help='write attitude_sim.yaml, attitude_controller.yaml and scenario.yaml '
                        '(and attitude_sim_profiles.yaml, the inputs of the exact replay) for '
                        'this run here')
    text = ('the runs a campaign needs to claim a failure rate at a one-sided confidence, '
            'with 0 and with K failures allowed')
    p = sub.add_parser('campaign-plan', help=text, description=text)
    p.add_argument('--failure-rate', type=float, required=True, metavar='P',
                   help='the failure rate to claim the campaign is below, in (0, 1)')
    p.add_argument('--confidence', type=float, default=0.95, metavar='C',
                   help='the one-sided confidence of the claim, in (0, 1) (default: 0.95)')
    p.add_argument('--failures', type=int, nargs='+', default=[1, 2, 3], metavar='K',
                   help='failures allowed among the runs, besides 0 (default: 1 2 3)')


def _campaign(args):
    from .. import campaign
    from ..sim.params import ParameterError
    config = campaign.load(args.config, controller=args.controller,
                           node=getattr(args, 'controller_node', None),
                           node_class=getattr(args, 'controller_node_class', None))
    method = getattr(args, 'method', 'monte-carlo')
    if method != 'monte-carlo':
        if config.kind in ('node', 'node_class'):
            raise ParameterError('--method', method, 'is not yet supported through nodes: '
                                 'run plain Monte Carlo')
        return _method(args, config, method)
    workers = max(1, min(args.workers, config.blocks))
    if not args.scheduler and args.workers > workers:
        # A block is the unit of work: more workers than blocks would sit idle.
        blocks = f'{config.blocks} block{"s" if config.blocks > 1 else ""}'
        print(f'campaign: --workers {args.workers}, but all {config.runs} runs fit in '
              f'{blocks} of campaign.block = {config.block}: running on {workers} '
              f'worker{"s" if workers > 1 else ""} (a smaller campaign.block spreads them '
              'over more)', file=sys.stderr)
    where = (f'the cluster at {args.scheduler}' if args.scheduler else
             f'{workers} local worker process{"es" if workers > 1 else ""}')
    print(f'campaign: {config.runs} runs of {config.duration:g} s in {config.blocks} blocks '
          f'of {config.block}, seed {config.seed}, on {where}', file=sys.stderr)
    done = campaign.run(config, args.out, workers=workers, scheduler=args.scheduler,
                        resume=args.resume, progress=not args.quiet,
                        figures=not args.no_figures)
    print('\n'.join(done['lines']))
    print(f'wrote {done["results"]} and {os.path.join(args.out, "summary.txt")}')
    return 0


def _method(args, config, method):
    from ..campaign import methods
    methods.check(config, method)
    where = (f'the cluster at {args.scheduler}' if args.scheduler else
             f'{args.workers} local worker process{"es" if args.workers > 1 else ""}')
    print(f'campaign --method {method}: seed {config.seed}, blocks of {config.block}, on '
          f'{where}', file=sys.stderr)
    done = methods.run(config, args.out, method, workers=max(1, args.workers),
                       scheduler=args.scheduler, resume=args.resume,
                       progress=not args.quiet)
    print('\n'.join(done['lines']))
    print(f'wrote {done["results"]} and {os.path.join(args.out, "summary.txt")}')
    return 0


def _replay(args):
    from .. import campaign
    from ..control import metrics
    with open(os.path.join(args.out, 'campaign.json')) as f:
        state = json.load(f)
    config = campaign.parse(state['config'])
    results = os.path.join(args.out, 'results.parquet')
    index = args.index
    if index is None:
        with open(os.path.join(args.out, 'summary.json')) as f:
            index = json.load(f)['worst'][0]['index']
    row = campaign.row(results, index)
    if config.kind in ('node', 'node_class'):
        return _replay_node(args, config, row, index)
    if config.kind != 'reference':
        return _replay_block(args, config, state, row, index)
    _, figures = campaign.replay(config, row)
    same = all(figures[k] == row[k] or (isinstance(figures[k], float) and math.isnan(figures[k])
                                        and math.isnan(row[k])) for k in figures)
    print(f'run {index}: ' + ', '.join(f'{k} {figures[k]:.6g}' for k in metrics.FIELDS)
          + f', diverged {figures["diverged"]}, clamped {figures["clamped"]}')
    print(f'offline replay equals the campaign row bit for bit: {"yes" if same else "NO"}')
    if args.params_out:
        for path in campaign.write_params(config, row, args.params_out):
            print(f'wrote {path}')
    return 0 if same else 1


def _plan(args):
    from ..campaign import stats
    from ..sim.params import ParameterError
    rate, confidence = args.failure_rate, args.confidence
    for name, value in (('--failure-rate', rate), ('--confidence', confidence)):
        if not 0.0 < value < 1.0:
            raise ParameterError(name, value, 'must be in (0, 1)')
    for k in args.failures:
        if k < 0:
            raise ParameterError('--failures', k, 'must be >= 0')
    allowed = sorted({0, *args.failures})
    print(f'runs for the claim "failure rate <= {rate:g}" at one-sided {100 * confidence:g} % '
          'confidence (exact binomial: the least n with P(X <= k) <= 1 - C, X ~ Binomial(n, '
          'P); Hanson and Beard 2012):')
    print(f'  {"failures allowed":>16}  {"runs":>14}')
    for k in allowed:
        print(f'  {k:>16}  {stats.runs_needed(rate, confidence, k):>14}')
    return 0


def _replay_block(args, config, state, row, index):
    """Replay a run of a controller of the user's by running its whole block again."""
    from ..campaign import controllers
    from ..campaign.runs import FIGURES
    from ..control import metrics
    from ..sim.params import ParameterError
    if args.params_out:
        raise ParameterError('--params-out', args.params_out,
                             f'the nodes fly the reference cascade, not the {config.kind} '
                             f'controller {config.target}')
    again = controllers.replay(config, state.get('controller'), index)
    names = FIGURES + ('controller_failed',)
    same = all(_same(again[k], row[k]) for k in names)
    print(f'run {index}: ' + ', '.join(f'{k} {again[k]:.6g}' for k in metrics.FIELDS)
          + f', diverged {again["diverged"]}, clamped {again["clamped"]}, controller_failed '
          f'{again["controller_failed"]}')
    print(f'its block ({int(index) // config.block}) run again with {config.target} equals '
          f'the campaign row bit for bit: {"yes" if same else "NO"}')
    return 0 if same else 1


def _replay_node(args, config, row, index):
    """Replay a run of a node campaign: flown again alone through its node."""
    from ..campaign import nodes
    from ..campaign.runs import FIGURES
    from ..control import metrics
    from ..sim.params import ParameterError
    if args.params_out:
        raise ParameterError('--params-out', args.params_out,
                             f'the nodes fly the reference cascade, not the node '
                             f'{config.target!r}')
    again = nodes.replay(config, index)
    names = FIGURES + ('controller_failed', 'failure')
    same = all(_same(again[k], row[k]) for k in names)
    print(f'run {index}: ' + ', '.join(f'{k} {again[k]:.6g}' for k in metrics.FIELDS)
          + f', diverged {again["diverged"]}, clamped {again["clamped"]}, failure '
          f'{again["failure"] or "none"}')
    print(f'run again through {config.target!r} (a fleet of one) equals the campaign row '
          f'bit for bit: {"yes" if same else "NO"}')
    return 0 if same else 1


def _same(a, b):
    """Return True when a and b are the same value (NaN equal to NaN)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def main(args):
    """Run a campaign subcommand from parsed arguments; return the exit status."""
    from ..sim.params import ParameterError
    try:
        if args.study == 'campaign-plan':
            return _plan(args)
        return _campaign(args) if args.study == 'campaign' else _replay(args)
    except ParameterError as error:
        print(f'study: error: {error}', file=sys.stderr)
        return 2
    except (OSError, KeyError) as error:
        print(f'study: error: {error}', file=sys.stderr)
        return 2
