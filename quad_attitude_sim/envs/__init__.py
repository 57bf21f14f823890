"""
Gymnasium environments of the attitude-tracking task, registered on import.

``import quad_attitude_sim.envs`` registers ``quad_attitude_sim/Attitude-v0``:

* ``gymnasium.make("quad_attitude_sim/Attitude-v0", **options)`` makes an
  :class:`~.attitude.AttitudeEnv` (one vehicle);
* ``gymnasium.make_vec("quad_attitude_sim/Attitude-v0", num_envs=N,
  vectorization_mode="vector_entry_point", **options)`` makes an
  :class:`~.attitude.AttitudeVectorEnv` stepping N vehicles as one batch in the
  compiled kernel.

``gymnasium.make("quad_attitude_sim.envs:quad_attitude_sim/Attitude-v0")`` imports
this module by itself. Gymnasium is needed by this package only; the nodes never
import it.
"""

from gymnasium.envs.registration import register, registry

from .attitude import AttitudeEnv, AttitudeVectorEnv, TaskConfig

__all__ = ['AttitudeEnv', 'AttitudeVectorEnv', 'ENV_ID', 'TaskConfig']

ENV_ID = 'quad_attitude_sim/Attitude-v0'

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point='quad_attitude_sim.envs.attitude:AttitudeEnv',
        vector_entry_point='quad_attitude_sim.envs.attitude:AttitudeVectorEnv',
    )
