"""The closed-loop studies on a controller of the user's: --controller KIND:TARGET."""

import math
import os

import numpy as np
import pytest
from quad_attitude_sim.cli import study
from quad_attitude_sim.cli.study import common, loop, sensing
from quad_attitude_sim.sim.params import ParameterError

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))))
CASCADE = 'python:examples.numpy_cascade:NumpyCascade'
LAW = 'compiled:examples.compiled_cascade:law'
GEOMETRIC = 'compiled:examples.geometric_law:law'
# The numpy cascade is the reference law in numpy: its sqrt of a sum and arctan2 differ
# from hypot4 and libm's atan2 by an ulp or so per sample, and the stable loop keeps the
# figures near rounding (the campaign's test bounds its table the same way).
TOLERANCE = 1e-9


@pytest.fixture(autouse=True)
def _examples_importable(monkeypatch):
    # module:Class targets are imported with the working directory on the path.
    monkeypatch.chdir(ROOT)


@pytest.fixture
def short_sweep(monkeypatch):
    # Three frequencies of the sweep (one below, two above the -3 dB points): the same
    # runs as the full sweep's at those frequencies.
    monkeypatch.setattr(loop, 'SWEEP_FREQUENCIES', (0.5, 2.0, 4.0))


def flown(option, **changes):
    spec = None
    if option is not None:
        from quad_attitude_sim.campaign import single
        spec = single.parse_option(option)
        single.probe(spec)
    return common.Setup(flown=spec, **changes)


def close(a, b, path='numbers'):
    """Assert nested figures a and b are equal within TOLERANCE (NaN equal to NaN)."""
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for key in a:
            close(a[key], b[key], f'{path}.{key}')
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            close(x, y, f'{path}[{i}]')
    elif isinstance(a, (bool, str)) or a is None:
        assert a == b, path
    else:
        x, y = float(a), float(b)
        assert (math.isnan(x) and math.isnan(y)) or abs(x - y) <= TOLERANCE, (path, x, y)


def csv_columns(path):
    import csv
    with open(path) as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(v) for v in row] for row in rows[1:]])


def test_closed_loop_on_the_numpy_cascade_and_the_compiled_law_is_the_references(
        tmp_path, short_sweep):
    results = {}
    for option in (None, CASCADE, LAW):
        out = tmp_path / str(option).split(':')[0]
        results[option] = study.closed_loop(flown(option, out=str(out)))
    reference = results[None]
    assert len(reference.numbers['bandwidth_hz']) == 3
    for option in (CASCADE, LAW):
        mine = results[option]
        close(reference.numbers, mine.numbers)
        assert mine.summary[0].startswith(f'controller: {option.split(":")[0]} ')
        # The trajectory, every sample: attitude, setpoint, rates, torque.
        header, ref = csv_columns(tmp_path / 'None' / 'closed_loop.csv')
        _, got = csv_columns(tmp_path / option.split(':')[0] / 'closed_loop.csv')
        shared = [i for i, name in enumerate(header)
                  if not name.startswith(('rate_setpoint', 'integral', 'saturated'))]
        assert np.abs(ref[:, shared] - got[:, shared]).max() <= TOLERANCE
        # The saturation: one flag for the three axes, the package's on any axis.
        cut = [i for i, name in enumerate(header) if name.startswith('saturated')]
        assert (got[:, cut] == ref[:, cut].any(axis=1)[:, None]).all()
        # Not reported by a controller of the user's.
        assert np.isnan(got[:, [header.index('integral_x [N m]')]]).all()


def test_rejection_on_a_controller_of_yours_is_the_references(tmp_path):
    reference = study.rejection(flown(None, out=str(tmp_path / 'ref')))
    for option in (CASCADE, LAW):
        mine = study.rejection(flown(option, out=str(tmp_path / option.split(':')[0])))
        # The integral is the package controller's own: not reported by yours.
        assert all(math.isnan(v) for v in mine.numbers['integral_final'])
        assert all(math.isnan(v) for v in mine.numbers['cancellation'])
        same = {k: v for k, v in reference.numbers.items()
                if k not in ('integral_final', 'cancellation')}
        close(same, {k: mine.numbers[k] for k in same})
        assert any('the command' in line and 'of -d' in line for line in mine.summary)
    # The command holds what the integral holds, to the P and D terms' residue.
    assert np.allclose(reference.numbers['command_cancellation'],
                       reference.numbers['cancellation'], atol=1e-3)


def test_estimation_flies_a_controller_of_yours_on_the_truth_and_on_the_estimate(
        tmp_path, monkeypatch):
    # The estimator's own runs (no controller) shortened; the closed loop as the study has it.
    monkeypatch.setattr(sensing, 'ESTIMATION_DURATIONS', dict(
        sensing.ESTIMATION_DURATIONS, convergence=6.0, hover=6.0, yaw=2.0))
    reference = study.estimation(flown(None, out=str(tmp_path / 'ref'), duration=20.0))
    for option in (CASCADE, LAW):
        mine = study.estimation(flown(option, out=str(tmp_path / option.split(':')[0]),
                                      duration=20.0))
        close(reference.numbers, mine.numbers)
        assert any(line.startswith('controller: ') for line in mine.summary)


def test_faults_allocate_a_controller_of_yours_to_the_rotors(tmp_path):
    reference = study.faults(flown(None, out=str(tmp_path / 'ref')))
    numpy_cascade = study.faults(flown(CASCADE, out=str(tmp_path / 'python')))
    law = study.faults(flown(LAW, out=str(tmp_path / 'compiled')))
    weak = 'motor 3 at 50 %'
    # Healthy and weak: the allocation never cuts, so the torque allocated is the
    # package controller's.
    for mine in (numpy_cascade, law):
        close({k: reference.numbers[k] for k in ('healthy', weak)},
              {k: mine.numbers[k] for k in ('healthy', weak)})
    # Lost: the desaturation cuts, and the package's controller alone holds its integral
    # against the rotors' limits; two controllers of the user's, the same law, agree.
    close(numpy_cascade.numbers, law.numbers)


def test_the_geometric_law_flies_the_closed_loop_study_from_the_command_line(
        tmp_path, short_sweep):
    assert study.main(['closed-loop', '--quiet', '--out', str(tmp_path), '--controller',
                       GEOMETRIC, '--controller-parameters',
                       '{k_R: [0.6, 0.6, 0.5], k_omega: [0.06, 0.06, 0.1]}']) == 0
    import csv
    with open(tmp_path / 'closed_loop_metrics.csv') as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        # Each 30 degree step is reached and held: a finite rise and settling time, and a
        # steady error under a degree.
        assert math.isfinite(float(row['rise_time_10_90 [s]']))
        assert math.isfinite(float(row['settling_time_2pc [s]']))
        assert abs(float(row['steady_state_error [rad]'])) < math.radians(1.0)


def test_a_parameter_file_and_a_kind_go_together(tmp_path, short_sweep):
    config = tmp_path / 'controller.yaml'
    config.write_text('attitude_controller:\n  ros__parameters:\n'
                      '    attitude_gain: [6.0, 6.0, 3.0]\n')
    args = study._parser().parse_args(['rejection', '--controller', str(config),
                                       '--controller', CASCADE])
    setup = study.setup_from_args(args)
    assert tuple(setup.controller.attitude_gain) == (6.0, 6.0, 3.0)
    assert setup.flown.kind == 'python'
    # The gains reach the user's controller as its columns.
    from quad_attitude_sim.campaign import single
    from quad_attitude_sim.sim import params
    columns = single.columns(setup.flown, params.defaults(), setup.controller)
    assert columns['attitude_gain.x'][0] == 6.0 and columns['attitude_gain.z'][0] == 3.0


@pytest.mark.parametrize('args, says', [
    (['convergence', '--controller', CASCADE],
     'study convergence does not fly a controller of yours'),
    (['all', '--controller', LAW], 'study all does not fly a controller of yours'),
    (['closed-loop', '--controller', 'python'], "'controller.target'"),
    (['closed-loop', '--controller', 'python:examples.nothing_here:Class'], 'does not import'),
    (['closed-loop', '--controller', 'compiled:examples.numpy_cascade:NumpyCascade'],
     'numba-compiled function'),
    (['closed-loop', '--controller', GEOMETRIC], 'PARAMETERS name parameters.k_R.x'),
    (['closed-loop', '--controller', CASCADE, '--controller', LAW],
     'once as a FILE and once as KIND:TARGET'),
    (['closed-loop', '--controller-parameters', '{k: 1}'], 'needs --controller KIND:TARGET'),
    (['closed-loop', '--controller', GEOMETRIC, '--controller-parameters', '{k_R: [1, 2]}'],
     '--controller-parameters k_R'),
    (['closed-loop', '--controller', CASCADE, '--observation', 'sensors'],
     'only for kind policy'),
])
def test_a_controller_a_study_cannot_fly_is_refused_in_one_line(args, says, tmp_path, capsys):
    assert study.main(args + ['--quiet', '--out', str(tmp_path / 'out')]) == 2
    error = capsys.readouterr().err
    assert says in error and error.count('\n') == 1, error
    assert not (tmp_path / 'out').exists()


def test_a_controller_returning_the_wrong_shape_is_refused_before_the_study(tmp_path):
    (tmp_path / 'wrongshape.py').write_text(
        'import numpy as np\n\n\nclass Wrong:\n    def reset(self, parameters):\n'
        '        pass\n\n    def update(self, t, attitude, rate, setpoint):\n'
        '        return np.zeros((len(rate), 4))\n')
    import sys
    sys.path.insert(0, str(tmp_path))
    try:
        from quad_attitude_sim.campaign import single
        with pytest.raises(ParameterError) as error:
            single.probe(single.parse_option('python:wrongshape:Wrong'))
    finally:
        sys.path.remove(str(tmp_path))
    assert 'wrongshape:Wrong' in str(error.value) and 'torque (1, 3) float64' in str(error.value)


def test_a_non_finite_command_is_held_at_zero_and_said_so(tmp_path, monkeypatch):
    # A damper without its saturation that gives NaN from 1 s on.
    (tmp_path / 'nanlater.py').write_text(
        'import numpy as np\n\n\nclass Damper:\n    def reset(self, parameters):\n'
        '        pass\n\n    def update(self, t, attitude, rate, setpoint):\n'
        '        return np.full((len(rate), 3), np.nan) if t >= 1.0 else -0.05 * rate\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    result = study.rejection(flown('python:nanlater:Damper', out=str(tmp_path / 'out'),
                                   duration=2.0))
    failed = [line for line in result.summary if 'non-finite torque' in line]
    assert len(failed) == 3 and all('at t = 1 s' in line for line in failed)
    assert sum('does not return saturated' in line for line in result.summary) == 3
    import csv
    with open(tmp_path / 'out' / 'rejection.csv') as f:
        rows = list(csv.DictReader(f))
    # The command is 0 from the first non-finite one on, and finite before it.
    for row in rows:
        torque = [float(row[f'torque_cmd_gust_{a} [N m]']) for a in 'xyz']
        assert all(math.isfinite(v) for v in torque)
        if float(row['t [s]']) >= 1.0:
            assert torque == [0.0, 0.0, 0.0]
