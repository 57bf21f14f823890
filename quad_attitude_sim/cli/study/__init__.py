"""
The reference study, reproduced offline: figures, CSVs and printed summaries.

``study SUBCOMMAND [options]`` (also ``python -m quad_attitude_sim.cli.study``)
writes PNG figures and a CSV of the plotted data per study into ``--out``
(default ``out/``) and prints a short summary. Subcommands:

* ``convergence``: Fig. 1, L2 error of omega at t = 1 s against h, with an
  O(h^4) reference line; the fitted slope and the largest h below 1e-3 rad/s.
* ``stability``: zero torque from omega0 for 5 s; energy and momentum drift.
* ``control-authority``: tau = [T, -T, T/2] for several T, omega_x over 2 s.
* ``sensitivity``: several J_x with tau = [0.1, 0, 0], omega_x over 2 s.
* ``disturbance``: the gust on omega_y; its permanent change.
* ``timeseries``: the study's Figs. 2-5 (omega, torque, angular acceleration,
  kinetic energy) under the phase-shifted sinusoid from only omega_z != 0.
* ``closed-loop``: attitude_controller's law closing the loop on the node's
  vehicle (h = 0.0125 s, the rate clamp, 0.1 N m): 30 degree steps of roll,
  pitch and yaw from rest, their step-response figures per axis, and the
  closed-loop bandwidth from a small-signal sine sweep.
* ``rejection``: the same loop holding level against the study's gust and
  against a constant disturbance torque, with and without the integral.
* ``fidelity``: the closed loop of ``closed-loop`` (the controller fed the
  imu's gyro reading), ideal against each fidelity model in turn (actuator
  lag, gyro noise, turbulence) and all three: attitude error and torque, RMS
  figures; ``--open-loop`` runs the time series' open-loop set-up instead.
* ``allan``: the Allan deviation of the simulated gyro at zero rate against
  the configured white-noise and bias-random-walk lines.
* ``estimation``: the attitude estimator under a real IMU's noise (ADIS16448 class):
  convergence from a 30 degree wrong start, roll and pitch error at rest, yaw drift
  without and with the magnetometer, the closed loop on the truth against on the
  estimate, and the Allan deviation of the accelerometer and the magnetometer.
* ``authority``: the torque polytope of the rotors (mixer and speed limits) at hover
  thrust against the seed's +-max_torque box, and the rotors' numbering.
* ``motor-saturation``: the closed-loop steps with the rotors in the loop (allocation,
  desaturation, rotor lag) against the torque box.
* ``faults``: holding level with one motor at 50 % and with it lost.
* ``all``: every study above, plus ``index.html`` showing them all.
* ``campaign --config FILE``, ``campaign-replay``: Monte Carlo campaigns of the closed
  loop (:mod:`.campaign`, ``docs/campaigns.md``).

Set-ups are the study notebook's (omega0 = [1, -2, 0.5] rad/s, J = [0.002,
0.002, 0.004] kg m^2, RK4 h = 0.01 s, torque evaluated at the RK4 stage times,
no rate clamp; see ``shared/reference/FIGURES.md``). ``--params FILE`` takes
inertia, step_size and max_angular_velocity from an attitude_sim parameter
file; flags override both. ``--clamp`` turns on the node's per-axis rate clamp
(max_angular_velocity, +-30 rad/s by default) after every step; it is off by
default because the study's own runs reach 30.5 and 200 rad/s. Parameter
sweeps run as one batch call of :func:`.rigid_body.simulate`. The closed-loop
studies run :func:`.closed_loop.run_closed_loop`, the offline twin of the
attitude_sim + attitude_controller pair; ``--controller FILE`` takes the
controller's parameters from an attitude_controller parameter file.
``--controller KIND:TARGET`` (a campaign's kinds: ``python:module:Class``,
``compiled:module:function``, ``policy:FILE.onnx``, or ``reference``) flies a controller
of the user's in closed-loop, rejection, estimation and faults
(:mod:`..campaign.single`), with ``--controller-parameters`` its fixed
``parameters.NAME`` and ``--observation`` a policy's mode; both forms may be given.
"""

import argparse
from dataclasses import replace
import html
import math
import os
import sys
import time

from .common import (  # noqa: F401
    ALLAN_MIN_CLUSTERS, ALLAN_POINTS_PER_DECADE, CONTROL_TORQUES, CONVERGENCE_REFERENCE_STEP,
    CONVERGENCE_STEPS, CONVERGENCE_TORQUE, DURATIONS, EPS, ERROR_CRITERION, FAULT_EFFICIENCY,
    FAULT_MOTOR, FAULT_TIME, FIDELITY_HOLD_FROM, FIDELITY_LAG, FIDELITY_SEED,
    FIDELITY_TORQUE_WINDOW, FIDELITY_TURBULENCE, MPU6000_NOISE_DENSITY, POLYTOPE_DIRECTIONS,
    POLYTOPE_THRUSTS, PROGRESS_STEPS, RECOVERY_BAND, REJECTION_CONSTANT, REJECTION_START, Result,
    ROTORS_BIAS_RANDOM_WALK, SENSITIVITY_JX, SENSITIVITY_TORQUE, Setup, SetupError, STEP_ANGLE,
    STEP_TIMES, STUDY_INERTIA, STUDY_OMEGA0, STUDY_STEP, SWEEP_AMPLITUDE, SWEEP_FREQUENCIES,
    SWEEP_PERIODS, SWEEP_SETTLE, TIMESERIES_OMEGA0, USER_CONTROLLER_STUDIES)
from .loop import (  # noqa: F401
    _controller_line, _metric_text, bandwidth, closed_loop, closed_loop_setpoint, loop_params,
    rejection, step_metrics, write_metrics_csv)
from .models import (  # noqa: F401
    allan, allan_deviation, attitude_error, fidelity, integrate_rates, open_loop_command,
    run_plant)
from .plant import (  # noqa: F401
    control_authority, convergence, disturbance, sensitivity, stability, timeseries)
from .rotors import (  # noqa: F401
    authority, faults, motor_saturation, rotor_params)
from .sensing import (  # noqa: F401
    estimation, ESTIMATION_DURATIONS, ESTIMATION_START_ERROR, HOLD_AFTER, REAL_IMU,
    ROLL_STEP_TIMES, YAW_BIAS)
from .. import campaign as campaign_cli
from ...control import params as control_params
from ...sim import params, profiles

__all__ = ['Setup', 'Result', 'STUDIES', 'main', 'run']

PROG = 'study'


STUDIES = {
    'convergence': convergence,
    'stability': stability,
    'control-authority': control_authority,
    'sensitivity': sensitivity,
    'disturbance': disturbance,
    'timeseries': timeseries,
    'closed-loop': closed_loop,
    'rejection': rejection,
    'fidelity': fidelity,
    'allan': allan,
    'estimation': estimation,
    'authority': authority,
    'motor-saturation': motor_saturation,
    'faults': faults,
}


def write_index(out, results):
    """Write out/index.html showing every figure with its study's summary; return its path."""
    parts = ['<!DOCTYPE html>', '<html><head><meta charset="utf-8">',
             '<title>quad_attitude_sim: the reference study, reproduced</title>',
             '<style>body{font-family:sans-serif;max-width:60em;margin:auto}'
             'img{max-width:100%}pre{background:#f4f4f4;padding:.5em;white-space:pre-wrap}'
             '</style></head><body>',
             '<h1>quad_attitude_sim: the reference study, reproduced</h1>']
    for r in results:
        parts.append(f'<h2 id="{html.escape(r.name)}">{html.escape(r.name)}</h2>')
        parts.append(f'<p>{html.escape(r.title)}</p>')
        parts.append('<pre>' + html.escape('\n'.join(r.summary)) + '</pre>')
        for p in r.figures:
            name = os.path.relpath(p, out)
            parts.append(f'<p><img src="{html.escape(name)}" alt="{html.escape(name)}"></p>')
        for p in r.csv:
            name = os.path.relpath(p, out)
            parts.append(f'<p>data: <a href="{html.escape(name)}">{html.escape(name)}</a></p>')
    parts.append('</body></html>')
    path = os.path.join(out, 'index.html')
    with open(path, 'w') as f:
        f.write('\n'.join(parts) + '\n')
    return path


def run(name, setup, stream=sys.stdout):
    """Run one study (or 'all') with setup, print its summary to stream; return the results."""
    names = list(STUDIES) if name == 'all' else [name]
    os.makedirs(setup.out, exist_ok=True)
    results = []
    for i, n in enumerate(names):
        if len(names) > 1:
            print(f'[{i + 1}/{len(names)}] {n}', file=stream, flush=True)
        started = time.monotonic()
        result = STUDIES[n](setup)
        result.summary.append(f'ran in {time.monotonic() - started:.1f} s')
        print(result.report(), file=stream, flush=True)
        results.append(result)
    if name == 'all':
        print(f'wrote {write_index(setup.out, results)}', file=stream, flush=True)
    return results


# Command line ------------------------------------------------------------------

def read_node_params(path, node='attitude_sim', validate=params.validate, option='--params'):
    """Return the validated parameters of node in a --params-file style YAML file."""
    import yaml
    try:
        with open(path) as f:
            document = yaml.safe_load(f)
    except OSError as error:
        raise SetupError(f'cannot read {option} {path}: {error.strerror}') from None
    except yaml.YAMLError as error:
        raise SetupError(f'{option} {path} is not valid YAML: '
                         f'{str(error).splitlines()[0]}') from None
    section = params.node_section(document, node)
    if section is not None:
        return validate(section)
    raise SetupError(f'{option} {path} has no {node}: ros__parameters: section')


def _parser():
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('--out', default='out', metavar='DIR',
                        help='folder for figures, CSVs and index.html (default: out)')
    common.add_argument('--params', metavar='FILE',
                        help='attitude_sim parameter file (e.g. config/params.yaml): takes '
                             'inertia, step_size and max_angular_velocity from it')
    common.add_argument('--inertia', nargs=3, type=float, metavar=('JX', 'JY', 'JZ'),
                        help='principal inertia in kg m^2 (default: 0.002 0.002 0.004)')
    common.add_argument('--step-size', type=float, metavar='H',
                        help="RK4 step in s (default: 0.01, the study notebook's; the "
                             'convergence study uses its own list of steps)')
    common.add_argument('--duration', type=float, metavar='T',
                        help='simulated seconds (default per study: ' + ', '.join(
                            f'{k} {v:g}' for k, v in DURATIONS.items()) + ')')
    common.add_argument('--omega0', nargs=3, type=float, metavar=('WX', 'WY', 'WZ'),
                        help='initial angular velocity in rad/s (default: 1 -2 0.5; '
                             'timeseries: 0 0 0.5)')
    common.add_argument('--clamp', action='store_true',
                        help="apply the node's per-axis rate clamp (max_angular_velocity, "
                             '+-30 rad/s by default) after every step; off by default, as in '
                             "the study's runs, which reach 30.5 and 200 rad/s")
    common.add_argument('--torques', nargs='+', type=float, metavar='T',
                        help='control-authority: T values in N m (default: 0.01 0.05 0.1)')
    common.add_argument('--jx', nargs='+', type=float, metavar='JX',
                        help='sensitivity: J_x values in kg m^2 (default: 0.001 0.002 0.004)')
    common.add_argument('--profile', metavar='YAML',
                        help='timeseries: torque profile as a YAML block or file, e.g. '
                             '"{profile: sinusoid, amplitude: [0.05, 0.05, 0.05]}" '
                             "(default: the study's phase-shifted sinusoid)")
    common.add_argument('--gust', metavar='YAML',
                        help='disturbance: gust profile as a YAML block or file, applied on '
                             'start <= t < end (default: "{profile: gust, torque: [0, 0.1, 0], '
                             'start: 0.5, end: 0.6}")')
    common.add_argument('--controller', metavar='FILE|KIND:TARGET', action='append',
                        help='closed-loop, rejection, fidelity: attitude_controller parameter '
                             'file (e.g. config/attitude_controller.yaml) for the gains '
                             "(default: the controller's defaults); closed-loop, rejection, "
                             'estimation, faults: KIND:TARGET, a controller of yours as a '
                             'campaign takes it (python:module:Class, compiled:module:function, '
                             'policy:FILE.onnx; reference, the default); both may be given')
    common.add_argument('--controller-parameters', metavar='YAML',
                        help='with --controller KIND:TARGET: its parameters.NAME as a YAML '
                             'mapping or file of numbers or 3-lists, e.g. "{k_R: [0.6, 0.6, '
                             '0.5], k_omega: [0.06, 0.06, 0.1]}"')
    common.add_argument('--observation', choices=('attitude_error', 'sensors'),
                        help='with --controller policy:FILE: the observation mode (default: '
                             'attitude_error)')
    common.add_argument('--gyro', nargs=2, type=float, metavar=('N', 'B'),
                        help='fidelity, allan: gyro white-noise density N in rad/s/sqrt(Hz) '
                             'and bias random walk B in rad/s^2/sqrt(Hz) (default: '
                             f'{MPU6000_NOISE_DENSITY:.4g} {ROTORS_BIAS_RANDOM_WALK:.4g})')
    common.add_argument('--open-loop', action='store_true',
                        help="fidelity: the time series' open-loop set-up through the plant "
                             '(default: the closed loop of closed-loop)')
    common.add_argument('--quiet', action='store_true', help='no progress lines')
    parser = argparse.ArgumentParser(
        prog=PROG, description='Reproduce the reference study: figures, CSVs, summaries.')
    sub = parser.add_subparsers(dest='study', required=True, metavar='STUDY')
    helps = {'convergence': 'Fig. 1: RK4 error against step size',
             'stability': 'zero torque: omega and its invariants',
             'control-authority': 'omega_x under tau = [T, -T, T/2] for several T',
             'sensitivity': 'omega_x for several J_x under tau = [0.1, 0, 0]',
             'disturbance': 'the gust on omega_y and the change it leaves',
             'timeseries': 'Figs. 2-5 under the phase-shifted sinusoid',
             'closed-loop': 'the controller on the vehicle: 30 degree steps, bandwidth',
             'rejection': 'the closed loop against the gust and a constant disturbance',
             'fidelity': 'the closed loop, ideal against actuator lag, gyro noise, turbulence',
             'allan': 'Allan deviation of the simulated gyro',
             'estimation': 'the attitude estimator: convergence, noise, yaw, closed loop',
             'authority': "the rotors' torque polytope against the seed's box",
             'motor-saturation': 'the 30 degree steps with the rotors in the loop',
             'faults': 'holding level with a weak and a lost motor',
             'all': 'every study, plus index.html'}
    for name, text in helps.items():
        sub.add_parser(name, parents=[common], help=text, description=text)
    campaign_cli.add_parsers(sub)
    return parser


def _profile_arg(text, name):
    if os.path.isfile(text):
        with open(text) as f:
            text = f.read()
    return profiles.from_yaml(text, prefix=f'--{name} ')


def _controller_args(args):
    """Return (parameter files, KIND:TARGET options) of the --controller values."""
    values = args.controller or []
    if not values:
        return [], []
    from ...campaign.kinds import KINDS
    kinds = [v for v in values if v.partition(':')[0] in KINDS]
    return [v for v in values if v not in kinds], kinds


def _flown(args, kinds):
    """Return the Spec of --controller KIND:TARGET (None for the package's), checked."""
    if not kinds:
        for option in ('controller_parameters', 'observation'):
            if getattr(args, option, None) is not None:
                raise SetupError(f'--{option.replace("_", "-")} needs --controller '
                                 'KIND:TARGET (a controller of yours)')
        return None
    from ...campaign import single
    parameters = None
    if args.controller_parameters is not None:
        import yaml
        text = args.controller_parameters
        if os.path.isfile(text):
            with open(text) as f:
                text = f.read()
        try:
            parameters = yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise SetupError(f'--controller-parameters is not valid YAML: '
                             f'{str(error).splitlines()[0]}') from None
    spec = single.parse_option(kinds[0], parameters, args.observation)
    if spec.kind == 'reference':
        return None
    if args.study not in USER_CONTROLLER_STUDIES:
        raise SetupError(f'study {args.study} does not fly a controller of yours: --controller '
                         f'{kinds[0]} (kind {spec.kind}) is taken by '
                         f'{", ".join(USER_CONTROLLER_STUDIES)}')
    single.probe(spec)
    return spec


def setup_from_args(args):
    """Build a :class:`Setup` from parsed arguments: study defaults < --params < flags."""
    setup = Setup(out=args.out, progress=None if args.quiet else sys.stderr)
    clamp = params.defaults().max_angular_velocity
    node_params = None
    if args.params:
        p = read_node_params(args.params)
        setup = replace(setup, inertia=p.inertia, step_size=p.step_size)
        clamp = p.max_angular_velocity
        node_params = p
    overrides = {}
    files, kinds = _controller_args(args)
    if len(files) > 1 or len(kinds) > 1:
        raise SetupError('--controller may be given once as a FILE and once as KIND:TARGET, '
                         f'got {", ".join(files + kinds)}')
    if files:
        overrides['controller'] = read_node_params(
            files[0], 'attitude_controller', control_params.validate_controller,
            '--controller')
    flown = _flown(args, kinds)
    if flown is not None:
        overrides['flown'] = flown
    if args.inertia:
        overrides['inertia'] = params.validate({'inertia': args.inertia}).inertia
    if args.step_size is not None:
        overrides['step_size'] = params.validate({'step_size': args.step_size}).step_size
        node_params = (node_params or params.defaults()).with_changes(
            step_size=overrides['step_size'])
    if node_params is not None:
        overrides['node_params'] = node_params
    if args.omega0:
        overrides['omega0'] = params.validate(
            {'initial_angular_velocity': args.omega0}).initial_angular_velocity
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise params.ParameterError('--duration', args.duration, 'must be finite and > 0 (s)')
        overrides['duration'] = args.duration
    if args.torques:
        if not all(math.isfinite(v) for v in args.torques):
            raise params.ParameterError('--torques', args.torques, 'each must be finite (N m)')
        overrides['torques'] = tuple(args.torques)
    if args.jx:
        overrides['jx'] = tuple(args.jx)
    if args.profile:
        overrides['profile'] = _profile_arg(args.profile, 'profile')
    if args.gust:
        overrides['gust'] = _profile_arg(args.gust, 'gust')
    if args.clamp:
        overrides['max_angular_velocity'] = clamp
    if args.gyro:
        checked = params.validate({'gyro_noise_density': args.gyro[0],
                                   'gyro_bias_random_walk': args.gyro[1]})
        overrides['gyro'] = (checked.gyro_noise_density, checked.gyro_bias_random_walk)
    if args.open_loop:
        overrides['open_loop'] = True
    return replace(setup, **overrides)


def main(argv=None):
    """Run the study command line; return the exit status."""
    args = _parser().parse_args(argv)
    if args.study in campaign_cli.COMMANDS:
        return campaign_cli.main(args)
    try:
        setup = setup_from_args(args)
        run(args.study, setup)
    except (SetupError, params.ParameterError) as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0
