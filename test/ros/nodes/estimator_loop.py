"""
attitude_estimator and attitude_controller as one controller of a node campaign.

``python estimator_loop.py --ros-args -r __ns:=/<vehicle> -p use_sim_time:=true
--params-file <gains>`` (what the command form appends) starts the installed
attitude_estimator (lockstep, in that namespace) and attitude_controller (its params
file, its imu remapped to the estimate, imu/data; the estimator its defaults), both in
this process's group, and
ends with the first of them to end (the other is ended with SIGINT).
"""

import signal
import subprocess
import sys

from quad_attitude_sim.ros.testing import executable


def main():
    args = sys.argv[sys.argv.index('--ros-args'):]
    # The params file holds the controller's parameters: the estimator keeps its defaults.
    at = args.index('--params-file')
    estimator = subprocess.Popen([executable('attitude_estimator'), *args[:at],
                                  *args[at + 2:], '-p', 'lockstep:=true'])
    controller = subprocess.Popen([executable('attitude_controller'), *args, '-r',
                                   'imu:=imu/data'])
    children = (estimator, controller)

    def forward(signum, frame):
        for child in children:
            child.send_signal(signal.SIGINT)
    signal.signal(signal.SIGINT, forward)
    signal.signal(signal.SIGTERM, forward)
    while True:
        for child in children:
            try:
                code = child.wait(timeout=0.2)
            except subprocess.TimeoutExpired:
                continue
            for other in children:
                if other is not child:
                    other.send_signal(signal.SIGINT)
                    other.wait()
            return code


if __name__ == '__main__':
    sys.exit(main())
