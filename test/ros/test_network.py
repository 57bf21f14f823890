"""
Off the network by default: what make starts keeps DDS discovery on this machine.

The Makefile exports ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless the
environment already has a value. Checked three ways: the variable every recipe
sees, the environment of the node that ``make run`` starts, and, where the
machine lets an unprivileged user create network namespaces, discovery itself:
``make run`` in one namespace, a SUBNET-only peer in another namespace on a
virtual Ethernet link between the two.
"""

import os
import shutil
import signal
import subprocess
import sys
import time

import psutil
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PEER = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'peer.py')
VARIABLE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
SHOW = f'show-discovery-range: ; @echo "[$${VARIABLE}]"'


def user_env(value=None):
    """Return the test's environment as a user's shell would have it: value, or unset."""
    env = {k: v for k, v in os.environ.items() if k != VARIABLE}
    if value is not None:
        env[VARIABLE] = value
    return env


@pytest.mark.parametrize('value, seen', [(None, 'LOCALHOST'), ('SUBNET', 'SUBNET'),
                                         ('OFF', 'OFF')])
def test_every_make_recipe_gets_localhost_discovery_unless_the_user_set_it(value, seen):
    # An extra rule evaluated after the Makefile: its recipe sees what run, demo, test and
    # bench see, since the variable is exported for all of them at once.
    done = subprocess.run(['make', '-s', '-C', ROOT, '--eval', SHOW, 'show-discovery-range'],
                          env=user_env(value), capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f'[{seen}]'


def _cmdline(process):
    try:
        return process.cmdline()
    except psutil.Error:   # ended, or not yet exec'd, between listing and reading
        return []


def start_make_run(env):
    # -o build: make run exactly as the user runs it, without rebuilding under the tests.
    return subprocess.Popen(['make', '-s', '-C', ROOT, '-o', 'build', 'run'], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_the_node_make_run_starts_has_localhost_discovery_in_its_environment():
    make = start_make_run(user_env())
    try:
        deadline = time.monotonic() + 30
        node = None
        while node is None and time.monotonic() < deadline and make.poll() is None:
            node = next((p for p in psutil.Process(make.pid).children(recursive=True)
                         if any(a.endswith('/attitude_sim') for a in _cmdline(p))), None)
            time.sleep(0.05)
        assert node is not None, 'make run started no attitude_sim'
        assert node.environ()[VARIABLE] == 'LOCALHOST'
        # Its first log line: the node is up, SIGINT is a normal end from here on.
        lines = iter(make.stdout.readline, '')
        assert any('RK4 step' in line for line in lines), 'attitude_sim ended before its start'
        node.send_signal(signal.SIGINT)
        assert make.wait(timeout=20) == 0
    finally:
        if make.poll() is None:
            make.kill()
            make.wait()
        make.stdout.close()


def _unprivileged_netns():
    tools = all(shutil.which(t) for t in ('unshare', 'nsenter', 'ip'))
    return tools and subprocess.run(
        ['unshare', '--user', '--map-root-user', '--net', 'true'],
        capture_output=True).returncode == 0


# Runs as root of a new user namespace, in a new network namespace A (no privilege of the
# real machine is used). B is a second network namespace; one veth pair links A and B with
# addresses of their own (nothing outside the two namespaces is reachable from them).
NETNS_SCRIPT = r"""
set -eu
trap 'kill ${B:-} ${MAKE:-} 2>/dev/null || true' EXIT
ip link set lo up
unshare --net sleep 300 &
B=$!
sleep 0.2
ip link add vA type veth peer name vB netns $B
ip addr add 10.213.0.1/24 dev vA
ip link set vA up
ip route add 224.0.0.0/4 dev vA
nsenter -t $B -n sh -c 'ip link set lo up && ip addr add 10.213.0.2/24 dev vB &&
    ip link set vB up && ip route add 224.0.0.0/4 dev vB'
make -s -C "$ROOT" -o build run > "$LOG" 2>&1 &
MAKE=$!
# The node is up and discoverable where it runs...
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "$PYTHON" "$PEER" graph / 30 attitude_sim | sed 's/^/A /'
# ...and a SUBNET-only peer on the other namespace's link looks for it.
ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET nsenter -t $B -n "$PYTHON" "$PEER" graph / 6 attitude_sim \
    | sed 's/^/B /'
NODE=$(pgrep -P $MAKE)
kill -INT $NODE
status=0
wait $MAKE || status=$?
echo "make run exited $status"
"""


@pytest.mark.skipif(not _unprivileged_netns(),
                    reason='no unprivileged network namespaces here: the environment '
                           'checks above are what is tested')
@pytest.mark.parametrize('value, reachable', [(None, False), ('SUBNET', True)])
def test_make_run_is_not_discoverable_from_another_network_namespace(tmp_path, value,
                                                                     reachable):
    env = dict(user_env(value), ROOT=ROOT, PEER=PEER, PYTHON=sys.executable,
               LOG=str(tmp_path / 'run.log'))
    done = subprocess.run(['unshare', '--user', '--map-root-user', '--net', '--fork',
                           'bash', '-c', NETNS_SCRIPT], env=env, capture_output=True,
                          text=True, timeout=120)
    report = done.stdout + done.stderr + (tmp_path / 'run.log').read_text()
    assert done.returncode == 0, report
    lines = dict(line.split(' ', 1) for line in done.stdout.splitlines() if ' ' in line)
    assert 'attitude_sim' in lines['A'].split(), report    # it ran and was discoverable
    assert ('attitude_sim' in lines['B'].split()) == reachable, report
    assert 'make run exited 0' in done.stdout, report
