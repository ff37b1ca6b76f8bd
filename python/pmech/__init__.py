"""pmech: the 2RPU-2SPR parallel mechanism from Python.

Thin bindings of the Rust crates pm-core and pm-sim (module
``pmech._native``); every name mirrors the Rust one. ``read_mcap`` (pure
Python, the ``mcap`` package) reads a pm-sim recording back into arrays; ``Plant`` and ``PlantBatch``
step pm-sim's plant from Python, and the submodule ``pmech.gym`` (needs
the ``gymnasium`` extra, ``pmech[gym]``) wraps it as a Gymnasium
environment. The project's SPEC.md fixes frames, limb
numbering (1-4) and units (SI: m, rad, kg, N, s); equations ``(eq N)`` are
those of the paper.

Conventions
-----------
* The model is a ``Params`` (``Params.paper()`` or ``Params(**values)``),
  validated once and immutable.
* Task coordinates ``x = [z, alpha, beta]`` (m, rad, rad); joint coordinates
  the four limb lengths ``d_1 .. d_4`` (m).
* Arrays in must be ``numpy.ndarray`` of float64, C-contiguous: a single item
  (``(3,)`` pose, ``(4,)`` lengths, ``(4, 3)`` J_0) or a stack ``(N, ...)`` of
  them. Results are fresh arrays with the same leading axis. Anything else
  raises ``TypeError`` (not an array, wrong dtype) or ``ValueError`` (wrong
  shape, not contiguous).
* Where Rust takes an earlier step's result (the limb geometry, the pose),
  Python takes what it is computed from: ``inverse_jacobian(params, x)``.
* Failures reported by pm-core raise ``PmechError`` (a ``ValueError``) or a
  subclass (``ParamsError``, ``KinematicsError``, ``DynamicsError``,
  ``DistributionError``, ``SimulationError``, ``ControlError``,
  ``ControllerFault``, ``PlantError``, ``PathError``) with the Rust message; a
  vectorised call stops at the first failing row and sets the exception's
  ``row``. Vectorised calls release the GIL.

Example
-------
>>> import numpy as np, pmech
>>> params = pmech.Params.paper()
>>> d = pmech.ik(params, np.array([0.7, 0.0, 0.0]))
>>> round(float(d[0]), 12)
0.713667289428
>>> fk = pmech.forward_kinematics(params, d, np.array([0.68, 0.05, 0.0]))
>>> bool(np.allclose(fk.task, [0.7, 0.0, 0.0], atol=1e-12))
True
"""

from pmech import live
from pmech._native import (
    BaseParameters,
    COS_ALPHA_MIN,
    CalibrationError,
    Command,
    Conditioning,
    ControlError,
    ControllerFault,
    ControllerStatus,
    Distribution,
    DistributionError,
    DynamicsError,
    FkOptions,
    ForwardKinematics,
    HybridConfig,
    HybridController,
    Identification,
    IdentificationError,
    KinematicsError,
    LIMBS,
    LimbGeometry,
    Live,
    LiveError,
    LiveFrames,
    Measurement,
    MeasurementBatch,
    ParameterRejected,
    Params,
    ParamsError,
    PathError,
    Plant,
    PlantBatch,
    PlantError,
    PlatformJacobian,
    PmechError,
    Pose,
    Reference,
    ReferenceRejected,
    RequestRejected,
    SIGMA_MIN_SINGULAR,
    SimulationError,
    SimulationResult,
    SweepOutput,
    __version__,
    acceleration_bias,
    bounded,
    calibrate_geometry,
    check_stroke,
    conditioning,
    coriolis_matrix,
    coriolis_vector,
    forward_dynamics,
    forward_jacobian,
    forward_kinematics,
    generalized_gravity,
    identify_arrays,
    identify_mcap,
    ik,
    inverse_jacobian,
    inverse_jacobian_rate,
    inverse_kinematics,
    joint_jacobian,
    kinetic_energy,
    mass_matrix,
    minimum_norm,
    null_space,
    paper_trajectory,
    plan_path,
    platform_jacobian,
    platform_jacobian_rate,
    pose,
    potential_energy,
    simulate_paper,
    structured_parameters,
    sweep_columns,
    sweep_expand,
    sweep_local,
    sweep_run,
    sweep_to_csv,
    task_force,
    reference_task_force,
    task_from_rotation_height,
    wire_layouts,
)
from pmech.calibration import Calibration, calibrate
from pmech.identification import IdentificationResult, base_parameters, identify
from pmech.recording import Recording, read_mcap
from pmech.sweeps import plot_sweep_map, sweep
from pmech.sweeps import read_csv as sweep_read_csv

__all__ = [
    "BaseParameters",
    "COS_ALPHA_MIN",
    "Calibration",
    "CalibrationError",
    "Command",
    "Conditioning",
    "ControlError",
    "ControllerFault",
    "ControllerStatus",
    "Distribution",
    "DistributionError",
    "DynamicsError",
    "FkOptions",
    "ForwardKinematics",
    "HybridConfig",
    "HybridController",
    "Identification",
    "IdentificationError",
    "IdentificationResult",
    "KinematicsError",
    "LIMBS",
    "LimbGeometry",
    "Live",
    "LiveError",
    "LiveFrames",
    "Measurement",
    "MeasurementBatch",
    "ParameterRejected",
    "Params",
    "ParamsError",
    "PathError",
    "Plant",
    "PlantBatch",
    "PlantError",
    "PlatformJacobian",
    "PmechError",
    "Pose",
    "Recording",
    "Reference",
    "ReferenceRejected",
    "RequestRejected",
    "SIGMA_MIN_SINGULAR",
    "SimulationError",
    "SimulationResult",
    "SweepOutput",
    "__version__",
    "acceleration_bias",
    "base_parameters",
    "bounded",
    "calibrate",
    "calibrate_geometry",
    "check_stroke",
    "conditioning",
    "coriolis_matrix",
    "coriolis_vector",
    "forward_dynamics",
    "forward_jacobian",
    "forward_kinematics",
    "generalized_gravity",
    "identify",
    "identify_arrays",
    "identify_mcap",
    "ik",
    "inverse_jacobian",
    "inverse_jacobian_rate",
    "inverse_kinematics",
    "joint_jacobian",
    "kinetic_energy",
    "live",
    "mass_matrix",
    "minimum_norm",
    "null_space",
    "paper_trajectory",
    "plan_path",
    "platform_jacobian",
    "platform_jacobian_rate",
    "plot_sweep_map",
    "pose",
    "potential_energy",
    "read_mcap",
    "simulate_paper",
    "structured_parameters",
    "sweep",
    "sweep_columns",
    "sweep_expand",
    "sweep_local",
    "sweep_read_csv",
    "sweep_run",
    "sweep_to_csv",
    "task_force",
    "reference_task_force",
    "task_from_rotation_height",
    "wire_layouts",
]
