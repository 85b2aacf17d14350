"""Beyond the paper: the free-swimming fish (model S1), pure Python and numpy (no rclpy).

- `hull`: HullParameters (the hull's five parameters, Lamb's added masses, drag constants);
- `motion`: the equations of motion on floats or arrays (BodyState, the fin on the moving body,
  the drive's torque and the power balance);
- `swimmer`: FreeSwimmer, the per-command stepper (SwimSample);
- `batch`: simulate_free, many drive cases at once from rest, with per-case statistics;
- `steady`: steady_free, their periodic steady states by shooting (maps of the settled speed).
"""
from fish_sim.physics.batch import FreeSwimResult, FreeSwimStatistics, simulate_free
from fish_sim.physics.hull import HullParameters, lamb_coefficients
from fish_sim.physics.motion import FREE_JOINT_MODELS, BodyState, check_joint_model
from fish_sim.physics.steady import steady_free
from fish_sim.physics.swimmer import FreeSwimmer, SwimSample, held_still

__all__ = [
    'FREE_JOINT_MODELS',
    'BodyState',
    'FreeSwimResult',
    'FreeSwimStatistics',
    'FreeSwimmer',
    'HullParameters',
    'SwimSample',
    'check_joint_model',
    'held_still',
    'lamb_coefficients',
    'simulate_free',
    'steady_free',
]
