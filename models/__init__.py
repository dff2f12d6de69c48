"""Numeric models of vfstab: the fixture law, task geometry, robot, sensors,
users and the discrete-time simulator."""

from .fixture import (
    closed_loop_direction,
    consistency_residual,
    fixture_velocity,
    is_consistent,
    kernel,
    span,
)
from .params import DEFAULT_KD, PAPER_KD, paper_design

__all__ = [
    "span",
    "kernel",
    "closed_loop_direction",
    "fixture_velocity",
    "consistency_residual",
    "is_consistent",
    "paper_design",
    "PAPER_KD",
    "DEFAULT_KD",
]

# task geometry, robot, sensors, users and the simulator (issue 3)
from .robot import Robot
from .sensors import Sensor
# models.simulate is the simulator's package, callable as simulate() (a
# name bound to the function would hide the package's modules: see
# models.simulate._CallableModule)
from . import simulate
from .simulate import SimulationResult
from .tasks import LinePath, RcmCone, SinePath
from .users import HumanModel

__all__ += [
    "simulate",
    "SimulationResult",
    "benchmark_simulation",
    "SinePath",
    "LinePath",
    "RcmCone",
    "Robot",
    "Sensor",
    "HumanModel",
]


def __getattr__(name):
    # the simulator's benchmark lives in bench/ (loaded on first use)
    if name == "benchmark_simulation":
        from bench.simulation import benchmark_simulation

        return benchmark_simulation
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
