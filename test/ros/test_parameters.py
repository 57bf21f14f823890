"""
Overrides that name no parameter, as every installed executable meets them.

Given to the node (``-p``, or a params file section that names it), such an
override is refused at start-up in one line naming it and the closest known name.
From a section for every node (``/**``), which may carry other nodes' keys, it is
a warning with the same names, and the node runs.
"""

import signal

from harness import executable, installed_config, NodeProcess
import pytest


def refusal(output):
    """Return the one 'cannot start' line of output (and that there is no traceback)."""
    assert 'Traceback' not in output, output
    [line] = [x for x in output.splitlines() if 'cannot start' in x]
    return line


# (executable, arguments before --ros-args, a misspelt -p override, the name it misspells).
MISSPELT = [
    ('attitude_sim', (), 'intertia:=[0.001,0.001,0.002]', 'inertia'),
    ('attitude_controller', (), 'atitude_gain:=[10.0,10.0,5.0]', 'attitude_gain'),
    ('fleet_sim', (), 'vehicle_cont:=3', 'vehicle_count'),
    ('fleet_sim', (), 'uav1.intertia:=[0.002,0.002,0.004]', 'uav1.inertia'),
    ('scenario', (), 'rat:=5.0', 'rate'),
]


def test_a_misspelt_override_is_refused_by_every_node_naming_the_closest_name():
    # Started together: each is a whole Python process, and they are independent.
    running = []
    for name, before, override, meant in MISSPELT:
        command = [executable(name), *before, '--ros-args', '-p', override]
        running.append((NodeProcess(command=command), name, override.split(':=')[0], meant))
    for process, name, given, meant in running:
        code, output, _ = process.finish(timeout=60)
        assert code == 1, output
        line = refusal(output)
        assert line.startswith(f'{name}: cannot start: '), line
        assert f"parameter '{given}'" in line and 'unknown parameter' in line, line
        assert f"did you mean '{meant}'?" in line, line


def test_record_has_no_parameters_and_refuses_one(tmp_path):
    command = [executable('record'), '-o', str(tmp_path / 'bag.mcap'), '/angular_velocity',
               '--ros-args', '-p', 'duration:=1.0']
    code, output, _ = NodeProcess(command=command).finish(timeout=30)
    assert code == 1, output
    line = refusal(output)
    assert "parameter 'duration'" in line and 'command-line arguments' in line, line
    assert not (tmp_path / 'bag.mcap').exists()


@pytest.mark.parametrize('section', ['attitude_sim', '/**/attitude_sim'])
def test_a_misspelling_in_the_nodes_own_params_file_section_is_refused(tmp_path, section):
    config = tmp_path / 'params.yaml'
    config.write_text(f'{section}:\n  ros__parameters:\n'
                      '    intertia: [0.001, 0.001, 0.002]\n    real_time_factor: 1.0\n')
    code, output, _ = NodeProcess('--params-file', str(config)).finish(timeout=30)
    assert code == 1, output
    line = refusal(output)
    assert "parameter 'intertia'" in line and "did you mean 'inertia'?" in line, line


def test_one_shared_section_for_two_nodes_warns_each_about_the_others_keys(tmp_path, namespace):
    # One file for the pair: each node takes its own keys and names the ones it does not
    # have (another node's, and a misspelling) with the closest name it has.
    config = tmp_path / 'pair.yaml'
    config.write_text('/**:\n  ros__parameters:\n'
                      '    max_torque: [0.05, 0.05, 0.05]\n'      # both nodes have it
                      '    real_time_factor: 1.0\n'               # attitude_sim's
                      '    attitude_gain: [8.0, 8.0, 4.0]\n'      # attitude_controller's
                      '    intertia: [0.002, 0.002, 0.004]\n')    # nobody's
    sim = NodeProcess('--params-file', str(config), namespace=namespace)
    controller = NodeProcess('--params-file', str(config), name='attitude_controller',
                             namespace=namespace)
    try:
        sim.wait_for('RK4 step')
        controller.wait_for('answering imu')
    finally:
        outputs = {'sim': sim.finish(signal.SIGINT), 'controller': controller.finish(
            signal.SIGINT)}
    for code, output, _ in outputs.values():
        assert code == 0 and 'cannot start' not in output and 'Traceback' not in output, output
    sim_log, controller_log = outputs['sim'][1], outputs['controller'][1]
    # The values each node does have apply: attitude_sim reports its max_torque at start.
    assert 'max_torque [0.05, 0.05, 0.05]' in sim_log, sim_log
    warnings = {name: [x for x in log.splitlines() if 'section for every node' in x]
                for name, log in (('sim', sim_log), ('controller', controller_log))}
    [line] = [x for x in warnings['sim'] if "'attitude_gain'" in x]
    assert 'not a parameter of attitude_sim' in line, line
    [line] = [x for x in warnings['sim'] if "'intertia'" in x]
    assert "did you mean 'inertia'?" in line, line
    [line] = [x for x in warnings['controller'] if "'real_time_factor'" in x]
    assert 'not a parameter of attitude_controller' in line, line
    [line] = [x for x in warnings['controller'] if "'intertia'" in x]
    assert "did you mean 'inertia'?" in line, line
    assert len(warnings['sim']) == 2 and len(warnings['controller']) == 2, warnings


def test_the_shipped_configs_start_every_node_without_a_warning():
    # The shipped files name their node; none carries a key its node does not have.
    cases = [('attitude_sim', 'params.yaml'), ('attitude_controller', 'attitude_controller.yaml'),
             ('fleet_sim', 'fleet_sim.yaml'), ('scenario', 'scenario.yaml')]
    running = [(NodeProcess('--params-file', installed_config(config), name=name), name)
               for name, config in cases]
    for process, name in running:
        try:
            # The first log line comes once the node is made (a warning would be first).
            process.wait_for(f'[{name}]', timeout_s=60)
        finally:
            code, output, _ = process.finish(signal.SIGINT, timeout=30)
        assert code == 0, output
        assert 'not a parameter' not in output and 'cannot start' not in output, output
