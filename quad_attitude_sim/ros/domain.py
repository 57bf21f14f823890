"""
A ROS_DOMAIN_ID of this process's own, claimed with a lock file.

Test runs and benchmark runs on one machine (several developers, CI) must not
hear each other's nodes. Each claims a domain in 1..100 by taking an exclusive
lock on ``/tmp/quad_attitude_sim_domain_<N>.lock`` and holds it for as long as
it runs; the lock goes away with the process, so a crash never leaves a domain
taken. Domain 0, what users run on, is never claimed. Nothing here imports rclpy.
"""

import fcntl
import os
import random

__all__ = ['DOMAIN_LOCK_DIR', 'claim_domain']

DOMAIN_LOCK_DIR = '/tmp'
_DOMAINS = 100


def claim_domain(lock_dir=DOMAIN_LOCK_DIR):
    """
    Claim a free ROS domain; return (domain, lock handle).

    Keep the handle open for as long as the domain is in use: closing it (or
    the process ending) frees the domain. The search starts at a place drawn
    from the process id, so runs started together rarely contend for a lock.
    """
    first = random.Random(os.getpid()).randrange(1, _DOMAINS + 1)
    for offset in range(_DOMAINS):
        domain = 1 + (first + offset - 1) % _DOMAINS
        handle = open(os.path.join(lock_dir, f'quad_attitude_sim_domain_{domain}.lock'), 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError(f'no free ROS_DOMAIN_ID in 1..{_DOMAINS}')
