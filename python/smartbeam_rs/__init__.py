"""smartbeam_rs — active vibration control of piezoelectric smart beams.

The pipeline of Moutsopoulou, Stavroulakis & Pouliezos (2014): an Euler–Bernoulli
finite-element beam with embedded piezo sensors/actuators, its state-space plant,
loads and noise, LQR with a reduced-order observer, full-order and fixed-order
H∞ synthesis, closed-loop simulation under actuator saturation, and the paper's
figures. Numerical kernels run in Rust (``smartbeam_rs._core``); each has a
pure-NumPy twin in :mod:`smartbeam_rs.reference`.
"""

from . import loads
from .assessment import ControllerAssessment, assess_controller, paper_controller
from .beam import DENSE_LIMIT, AffineParts, Beam, FEModel, ModalDamping, Patch, RayleighDamping
from .controller import Controller, as_controller
from .errors import InputError, NumericalError
from .fixed_order import hifoo
from .hinf import HinfDesign, hankel_singular_values, hinfsyn, reduce
from .loads import Load, Noise
from .lqr import (
    LQRDesign,
    Observer,
    bryson_weights,
    default_observer_poles,
    kalman_observer,
    lqr_design,
    observer_controller,
    paper_noise_intensities,
    reduced_order_observer,
)
from .norms import (
    NormGradient,
    NormResult,
    frequency_response,
    hinf_norm,
    hinf_norm_gradient,
    sigma,
    state_space_matrices,
)
from .plant import GeneralizedPlant, Plant, lft, lft_matrices, plant_from_fe
from .simulate import SimResult, reduction, simulate
from .weights import ClosedLoopMaps, DiagonalWeight, Weights, closed_loop_maps, generalized_plant

__all__ = [
    "AffineParts",
    "Beam",
    "ClosedLoopMaps",
    "ControllerAssessment",
    "Controller",
    "DENSE_LIMIT",
    "DiagonalWeight",
    "FEModel",
    "GeneralizedPlant",
    "HinfDesign",
    "InputError",
    "LQRDesign",
    "Load",
    "ModalDamping",
    "NormGradient",
    "NormResult",
    "Noise",
    "NumericalError",
    "Observer",
    "Patch",
    "Plant",
    "RayleighDamping",
    "SimResult",
    "Weights",
    "as_controller",
    "assess_controller",
    "bryson_weights",
    "closed_loop_maps",
    "default_observer_poles",
    "generalized_plant",
    "hankel_singular_values",
    "hifoo",
    "hinfsyn",
    "kalman_observer",
    "frequency_response",
    "hinf_norm",
    "hinf_norm_gradient",
    "lft",
    "lft_matrices",
    "loads",
    "lqr_design",
    "observer_controller",
    "paper_controller",
    "paper_noise_intensities",
    "plant_from_fe",
    "reduce",
    "reduced_order_observer",
    "sigma",
    "state_space_matrices",
    "reduction",
    "simulate",
]

__version__ = "0.1.0"
