"""smartbeam_rs — active vibration control of piezoelectric smart beams.

The pipeline of Moutsopoulou, Stavroulakis & Pouliezos (2014): an Euler–Bernoulli
finite-element beam with embedded piezo sensors/actuators, its state-space plant,
loads and noise, LQR with a reduced-order observer, full-order and fixed-order
H∞ synthesis, closed-loop simulation under actuator saturation, and the paper's
figures. Numerical kernels run in Rust (``smartbeam_rs._core``); each has a
pure-NumPy twin in :mod:`smartbeam_rs.reference`.
"""

from . import loads
from .beam import DENSE_LIMIT, Beam, FEModel, ModalDamping, RayleighDamping
from .controller import Controller, as_controller
from .errors import InputError, NumericalError
from .loads import Load, Noise
from .plant import GeneralizedPlant, Plant, lft, lft_matrices, plant_from_fe
from .simulate import SimResult, reduction, simulate

__all__ = [
    "DENSE_LIMIT",
    "Beam",
    "Controller",
    "FEModel",
    "GeneralizedPlant",
    "InputError",
    "Load",
    "ModalDamping",
    "Noise",
    "NumericalError",
    "Plant",
    "RayleighDamping",
    "SimResult",
    "as_controller",
    "lft",
    "lft_matrices",
    "loads",
    "plant_from_fe",
    "reduction",
    "simulate",
]

__version__ = "0.1.0"
