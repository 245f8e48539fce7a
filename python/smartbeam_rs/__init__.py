"""smartbeam_rs — active vibration control of piezoelectric smart beams.

The pipeline of Moutsopoulou, Stavroulakis & Pouliezos (2014): an Euler–Bernoulli
finite-element beam with embedded piezo sensors/actuators, its state-space plant,
loads and noise, LQR with a reduced-order observer, full-order and fixed-order
H∞ synthesis, closed-loop simulation under actuator saturation, and the paper's
figures. Numerical kernels run in Rust (``smartbeam_rs._core``); each has a
pure-NumPy twin in :mod:`smartbeam_rs.reference`.
"""

from . import loads, noise
from .analysis import ClosedLoopMaps, closed_loop_maps
from .assessment import ControllerAssessment, assess_controller, paper_controller
from .batch import BatchResult, simulate_batch
from .beam import DENSE_LIMIT, AffineParts, Beam, FEModel, ModalDamping, Patch, RayleighDamping
from .codegen import export_c
from .controller import Controller, as_controller
from .design import HinfDesign
from .digital import SampleRateStudy, sample_rate_study
from .discrete import discretize
from .errors import InputError, NumericalError
from .family import plant_family
from .fixed_order import hifoo
from .hinf import hinfsyn
from .loads import Load
from .lqr import LQRDesign, bryson_weights, lqr_design
from .margin import StabilityMargin, matrix_stability_margin, stability_margin, uncertain_model
from .noise import Noise
from .norms import (
    NormGradient,
    NormResult,
    frequency_response,
    hinf_norm,
    hinf_norm_gradient,
    sigma,
    state_space_matrices,
)
from .observers import (
    Observer,
    default_observer_poles,
    kalman_observer,
    observer_controller,
    paper_noise_intensities,
    reduced_order_observer,
)
from .placement import Layout, PlacementResult, placement_study
from .plant import GeneralizedPlant, Plant, lft, lft_matrices, plant_from_fe
from .reduction import hankel_singular_values, reduce
from .robustness import MonteCarloResult, WorstCase, monte_carlo, worst_case
from .simulate import SimResult, reduction, simulate
from .uncertainty import Uncertainty
from .weights import DiagonalWeight, Weights, generalized_plant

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
    "Layout",
    "Load",
    "ModalDamping",
    "MonteCarloResult",
    "StabilityMargin",
    "NormGradient",
    "NormResult",
    "Noise",
    "NumericalError",
    "Observer",
    "Patch",
    "PlacementResult",
    "Plant",
    "RayleighDamping",
    "SimResult",
    "BatchResult",
    "Uncertainty",
    "Weights",
    "WorstCase",
    "as_controller",
    "assess_controller",
    "bryson_weights",
    "closed_loop_maps",
    "discretize",
    "sample_rate_study",
    "SampleRateStudy",
    "export_c",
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
    "noise",
    "lqr_design",
    "matrix_stability_margin",
    "monte_carlo",
    "observer_controller",
    "paper_controller",
    "placement_study",
    "plant_family",
    "paper_noise_intensities",
    "plant_from_fe",
    "reduce",
    "reduced_order_observer",
    "sigma",
    "state_space_matrices",
    "reduction",
    "simulate",
    "simulate_batch",
    "stability_margin",
    "uncertain_model",
    "worst_case",
]

__version__ = "0.1.0"
