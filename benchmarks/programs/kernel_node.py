"""
attitude_sim in a process that first imports numba and loads the compiled kernels.

    python3 kernel_node.py --ros-args ...

What the node's start-up would cost if its single-body step were the compiled
kernel (the kernels must be in numba's cache already, or this compiles them).
"""

import sys


def main():
    """Load the RK4 kernels, then run attitude_sim; return its exit status."""
    from quad_attitude_sim.physics import compiled
    compiled.compile_signatures()
    from quad_attitude_sim.ros.attitude_sim import main as run_node
    return run_node()


if __name__ == '__main__':
    sys.exit(main())
