# Hand-written stub of the native module built from crates/pm-py (pyo3).
# Checked against the built module by `python -m mypy.stubtest pmech`.
#
# Array arguments must be numpy.ndarray of float64, C-contiguous, with the
# item shape given in each docstring or a leading N axis (N items). Per-item
# scalars come back as Python floats/ints for one item and as (N,) arrays
# for N items, hence the `float | NDArray` unions.

import os
from typing import Any, Final, Literal, TypeAlias, final

import numpy as np
from numpy.typing import NDArray

_F64: TypeAlias = NDArray[np.float64]
_FloatOrArray: TypeAlias = float | NDArray[np.float64]
_IntOrArray: TypeAlias = int | NDArray[np.int64]

__all__ = [
    "COS_ALPHA_MIN",
    "LIMBS",
    "SIGMA_MIN_SINGULAR",
    "Conditioning",
    "FkOptions",
    "ForwardKinematics",
    "KinematicsError",
    "LimbGeometry",
    "Params",
    "ParamsError",
    "PlatformJacobian",
    "PmechError",
    "Pose",
    "acceleration_bias",
    "check_stroke",
    "conditioning",
    "forward_jacobian",
    "forward_kinematics",
    "ik",
    "inverse_jacobian",
    "inverse_jacobian_rate",
    "inverse_kinematics",
    "joint_jacobian",
    "platform_jacobian",
    "platform_jacobian_rate",
    "pose",
    "task_from_rotation_height",
    "DistributionError",
    "Distribution",
    "DynamicsError",
    "SimulationError",
    "SimulationResult",
    "bounded",
    "coriolis_matrix",
    "coriolis_vector",
    "forward_dynamics",
    "generalized_gravity",
    "kinetic_energy",
    "mass_matrix",
    "minimum_norm",
    "null_space",
    "potential_energy",
    "simulate_paper",
    "sweep_columns",
    "sweep_expand",
    "sweep_local",
    "sweep_run",
    "sweep_to_csv",
    "SweepOutput",
    "task_force",
    "reference_task_force",
    "Command",
    "ControlError",
    "ControllerFault",
    "ControllerStatus",
    "HybridConfig",
    "HybridController",
    "Reference",
    "paper_trajectory",
    "CalibrationError",
    "calibrate_geometry",
    "__version__",
    "Live",
    "LiveFrames",
    "LiveError",
    "ReferenceRejected",
    "ParameterRejected",
    "RequestRejected",
    "wire_layouts",
    "BaseParameters",
    "Identification",
    "IdentificationError",
    "base_parameters",
    "identify_arrays",
    "identify_mcap",
    "structured_parameters",
    "Measurement",
    "MeasurementBatch",
    "Plant",
    "PlantBatch",
    "PlantError",
    "PathError",
    "plan_path",
]

__version__: Final[str]
LIMBS: Final[int]
COS_ALPHA_MIN: Final[float]
SIGMA_MIN_SINGULAR: Final[float]

# ---------------------------------------------------------------- errors

class PmechError(ValueError):
    """Base class of every error pmech reports (pm-core's message)."""

    row: int | None

class ParamsError(PmechError):
    """Params(...) rejected a value (pm_core::ParamsError)."""

class KinematicsError(PmechError):
    """Failure of a kinematic computation (pm_core::KinematicsError)."""

class DynamicsError(PmechError):
    """Failure of a dynamics computation (pm_core::DynamicsError)."""

class DistributionError(PmechError):
    """Failure of a force distribution (pm_core::DistributionError)."""

class SimulationError(PmechError):
    """A simulation that cannot start (pm_sim::scenario::SimError)."""

# ---------------------------------------------------------------- params

@final
class Params:
    """The validated, immutable model (pm_core::Params)."""

    def __new__(
        cls,
        *,
        base_radius: float,
        platform_radius: float,
        platform_mass: float,
        lower_mass: float,
        upper_mass: float,
        lower_com: float,
        upper_com: float,
        platform_inertia: _F64,
        lower_inertia: _F64,
        upper_inertia: _F64,
        stroke_min: float,
        stroke_max: float,
        gravity: _F64,
    ) -> Params: ...
    @staticmethod
    def paper() -> Params: ...
    def values(self) -> dict[str, Any]: ...
    @property
    def base_radius(self) -> float: ...
    @property
    def platform_radius(self) -> float: ...
    @property
    def platform_mass(self) -> float: ...
    @property
    def lower_mass(self) -> float: ...
    @property
    def upper_mass(self) -> float: ...
    @property
    def lower_com(self) -> float: ...
    @property
    def upper_com(self) -> float: ...
    @property
    def platform_inertia(self) -> _F64: ...
    @property
    def lower_inertia(self) -> _F64: ...
    @property
    def upper_inertia(self) -> _F64: ...
    @property
    def stroke_min(self) -> float: ...
    @property
    def stroke_max(self) -> float: ...
    @property
    def gravity(self) -> _F64: ...
    @property
    def base_points(self) -> _F64: ...
    @property
    def platform_points(self) -> _F64: ...
    def __getnewargs_ex__(self) -> tuple[tuple[()], dict[str, Any]]: ...
    def __eq__(self, value: object, /) -> bool: ...

# ---------------------------------------------------------------- pose

@final
class Pose:
    """Platform pose(s) (pm_core::pose::Pose)."""

    @property
    def task(self) -> _F64: ...
    @property
    def rotation(self) -> _F64: ...
    @property
    def position(self) -> _F64: ...

def pose(x: _F64) -> Pose: ...
def task_from_rotation_height(rotation: _F64, height: _FloatOrArray, tolerance: float) -> _F64: ...

# ---------------------------------------------------------------- inverse kinematics

@final
class LimbGeometry:
    """Limb geometry of pose(s) (pm_core::inverse_kinematics::LimbGeometry)."""

    @property
    def pose(self) -> Pose: ...
    @property
    def lengths(self) -> _F64: ...
    @property
    def directions(self) -> _F64: ...
    @property
    def base_points(self) -> _F64: ...
    @property
    def platform_offsets(self) -> _F64: ...

def inverse_kinematics(params: Params, x: _F64) -> LimbGeometry: ...
def ik(params: Params, x: _F64) -> _F64: ...
def check_stroke(params: Params, lengths: _F64) -> None: ...

# ---------------------------------------------------------------- jacobians

@final
class PlatformJacobian:
    """J_vp, J_wp (or their rates) of pose(s) (pm_core::jacobian::PlatformJacobian)."""

    @property
    def linear(self) -> _F64: ...
    @property
    def angular(self) -> _F64: ...
    def stacked(self) -> _F64: ...

@final
class Conditioning:
    """Singular values of J_0 (pm_core::jacobian::Conditioning)."""

    @property
    def sigma_min(self) -> _FloatOrArray: ...
    @property
    def sigma_max(self) -> _FloatOrArray: ...
    def condition_number(self) -> _FloatOrArray: ...

def inverse_jacobian(params: Params, x: _F64) -> _F64: ...
def joint_jacobian(params: Params, x: _F64) -> _F64: ...
def acceleration_bias(params: Params, x: _F64, xdot: _F64) -> _F64: ...
def inverse_jacobian_rate(params: Params, x: _F64, xdot: _F64) -> _F64: ...
def platform_jacobian(x: _F64) -> PlatformJacobian: ...
def platform_jacobian_rate(x: _F64, xdot: _F64) -> PlatformJacobian: ...
def forward_jacobian(j0: _F64) -> _F64: ...
def conditioning(j0: _F64) -> Conditioning: ...

# ---------------------------------------------------------------- forward kinematics

@final
class FkOptions:
    """Settings of forward_kinematics (pm_core::forward_kinematics::FkOptions)."""

    def __new__(
        cls,
        *,
        step_tolerance: float = ...,
        max_iterations: int = ...,
        residual_tolerance: float = ...,
        initial_damping: float = ...,
    ) -> FkOptions: ...
    @property
    def step_tolerance(self) -> float: ...
    @property
    def max_iterations(self) -> int: ...
    @property
    def residual_tolerance(self) -> float: ...
    @property
    def initial_damping(self) -> float: ...
    def __eq__(self, value: object, /) -> bool: ...

@final
class ForwardKinematics:
    """Forward-kinematics solution(s) (pm_core::forward_kinematics::ForwardKinematics)."""

    @property
    def limbs(self) -> LimbGeometry: ...
    @property
    def residual(self) -> _F64: ...
    @property
    def iterations(self) -> _IntOrArray: ...
    @property
    def task(self) -> _F64: ...
    def residual_norm(self) -> _FloatOrArray: ...

def forward_kinematics(
    params: Params,
    lengths: _F64,
    initial: _F64,
    options: FkOptions | None = None,
) -> ForwardKinematics: ...

# ---------------------------------------------------------------- dynamics

_Model: TypeAlias = Literal["paper", "exact"]

def mass_matrix(params: Params, x: _F64, model: _Model = "paper") -> _F64: ...
def coriolis_matrix(params: Params, x: _F64, xdot: _F64, model: _Model = "paper") -> _F64: ...
def coriolis_vector(params: Params, x: _F64, xdot: _F64, model: _Model = "paper") -> _F64: ...
def generalized_gravity(params: Params, x: _F64, model: _Model = "paper", wrench: _F64 | None = None) -> _F64: ...
def task_force(
    params: Params,
    x: _F64,
    xdot: _F64,
    xddot: _F64,
    model: _Model = "paper",
    wrench: _F64 | None = None,
) -> _F64: ...
def reference_task_force(
    params: Params,
    x: _F64,
    xdot: _F64,
    reference_velocity: _F64,
    reference_acceleration: _F64,
    model: _Model = "paper",
    wrench: _F64 | None = None,
) -> _F64: ...
def forward_dynamics(
    params: Params,
    x: _F64,
    xdot: _F64,
    tau: _F64,
    model: _Model = "paper",
    wrench: _F64 | None = None,
) -> _F64: ...
def kinetic_energy(params: Params, x: _F64, xdot: _F64, model: _Model = "paper") -> _FloatOrArray: ...
def potential_energy(params: Params, x: _F64) -> _FloatOrArray: ...

# ---------------------------------------------------------------- distribution

@final
class Distribution:
    """A distributed actuator force tau = tau_0 + lambda n (pm_core::distribution::Distribution)."""

    @property
    def forces(self) -> _F64: ...
    @property
    def preload(self) -> _FloatOrArray: ...
    @property
    def null_space(self) -> _F64: ...

def minimum_norm(params: Params, x: _F64, task_force: _F64) -> _F64: ...
def null_space(params: Params, x: _F64) -> _F64: ...
def bounded(params: Params, x: _F64, task_force: _F64, min: _F64, max: _F64) -> Distribution: ...

# ---------------------------------------------------------------- simulation

@final
class SimulationResult:
    """One run of the simulator as arrays (pm_sim::scenario::RunResult)."""

    @property
    def t(self) -> _F64: ...
    @property
    def task(self) -> _F64: ...
    @property
    def task_d(self) -> _F64: ...
    @property
    def lengths(self) -> _F64: ...
    @property
    def lengths_d(self) -> _F64: ...
    @property
    def command(self) -> _F64: ...
    @property
    def desired_forces(self) -> _F64: ...
    @property
    def measured_force(self) -> _F64: ...
    @property
    def tip(self) -> _F64: ...
    @property
    def tip_d(self) -> _F64: ...
    @property
    def tip_error(self) -> _F64: ...
    @property
    def axis_error(self) -> _F64: ...
    @property
    def phase_d(self) -> _F64 | None: ...
    @property
    def phase(self) -> _F64 | None: ...
    @property
    def contour(self) -> _F64 | None: ...
    @property
    def deviation(self) -> _F64 | None: ...
    @property
    def friction_feed_forward(self) -> _F64: ...
    @property
    def drive_lead(self) -> _F64: ...
    @property
    def disturbance(self) -> _F64: ...
    @property
    def metrics(self) -> dict[str, Any]: ...
    @property
    def stopped(self) -> str | None: ...

def simulate_paper(
    controller: Literal["bpnn", "pid", "adaptive"] | None = None,
    mode: _Mode | None = None,
    preset: Literal["ideal", "realistic"] = "ideal",
    gains: Literal["default", "paper"] | None = None,
    duration: float | None = None,
    seed: int = 1,
    payload: float = 1.0,
    controller_config: HybridConfig | None = None,
    trajectory: Literal["paper", "circle", "cone"] = "paper",
    direction: Literal["ccw", "cw"] = "ccw",
    radius: float | None = None,
    tilt: float | None = None,
    height: float | None = None,
    feed: float | None = None,
    ramp_time: float | None = None,
    revolutions: int = 1,
    tool_length: float | None = None,
    compensate: str | None = None,
    params: str | os.PathLike[str] | None = None,
    friction_scale: float = 1.0,
    bandwidth: float | None = None,
    observer_bandwidth: float | None = None,
    entry: Literal["lead-in", "paper"] = "lead-in",
) -> SimulationResult: ...

# ---------------------------------------------------------------- plant

_Preset: TypeAlias = Literal["ideal", "realistic"]

class PlantError(PmechError):
    """A plant that cannot start or advance (pm_sim::plant::PlantError)."""

@final
class Measurement:
    """One sample of the plant's sensors (pm_core::control::hybrid::Measurement)."""

    @property
    def t(self) -> float: ...
    @property
    def lengths(self) -> _F64: ...
    @property
    def rates(self) -> _F64: ...
    @property
    def force(self) -> float: ...
    @property
    def vision(self) -> tuple[_F64, float]: ...

@final
class Plant:
    """The pm-sim plant stepped one sample period per call (pm_sim::plant::sampled)."""

    def __new__(
        cls,
        preset: _Preset = "ideal",
        *,
        params: Params | None = None,
        payload: float = 1.0,
        friction_scale: float = 1.0,
        cutting: bool = False,
        seed: int = 1,
        sample_time: float = 1e-3,
        delay: bool | None = None,
    ) -> Plant: ...
    def reset(self, x0: _F64 | None = None, xdot0: _F64 | None = None, seed: int | None = None) -> Measurement: ...
    def step(self, forces: _F64) -> Measurement: ...
    @property
    def t(self) -> float: ...
    @property
    def task(self) -> _F64: ...
    @property
    def task_rate(self) -> _F64: ...
    @property
    def drive_forces(self) -> _F64: ...
    @property
    def lengths(self) -> _F64: ...
    @property
    def rates(self) -> _F64: ...
    @property
    def transmitted(self) -> _F64: ...
    @property
    def seed(self) -> int: ...
    @property
    def preset(self) -> str: ...
    @property
    def sample_time(self) -> float: ...
    @property
    def delay(self) -> bool: ...
    @property
    def force_limit(self) -> float: ...
    @property
    def params(self) -> Params: ...

@final
class MeasurementBatch:
    """One sample of N plants' sensors, as (N, ...) arrays."""

    @property
    def ok(self) -> NDArray[np.bool_]: ...
    @property
    def t(self) -> _F64: ...
    @property
    def lengths(self) -> _F64: ...
    @property
    def rates(self) -> _F64: ...
    @property
    def force(self) -> _F64: ...
    @property
    def vision_rotation(self) -> _F64: ...
    @property
    def vision_height(self) -> _F64: ...

@final
class PlantBatch:
    """N pm-sim plants stepped together on rayon with the GIL released."""

    def __new__(
        cls,
        n: int,
        preset: _Preset = "ideal",
        *,
        params: Params | None = None,
        payload: float = 1.0,
        friction_scale: float = 1.0,
        cutting: bool = False,
        seed: int = 1,
        sample_time: float = 1e-3,
        delay: bool | None = None,
    ) -> PlantBatch: ...
    def reset(
        self,
        x0: _F64 | None = None,
        xdot0: _F64 | None = None,
        seed: int | None = None,
        mask: NDArray[np.bool_] | None = None,
    ) -> MeasurementBatch: ...
    def step(self, forces: _F64, mask: NDArray[np.bool_] | None = None) -> MeasurementBatch: ...
    def __len__(self) -> int: ...
    @property
    def n(self) -> int: ...
    @property
    def errors(self) -> list[str | None]: ...
    @property
    def t(self) -> _F64: ...
    @property
    def task(self) -> _F64: ...
    @property
    def task_rate(self) -> _F64: ...
    @property
    def drive_forces(self) -> _F64: ...
    @property
    def lengths(self) -> _F64: ...
    @property
    def rates(self) -> _F64: ...
    @property
    def transmitted(self) -> _F64: ...
    @property
    def seeds(self) -> list[int]: ...
    @property
    def preset(self) -> str: ...
    @property
    def sample_time(self) -> float: ...
    @property
    def delay(self) -> bool: ...
    @property
    def force_limit(self) -> float: ...
    @property
    def params(self) -> Params: ...

# ---------------------------------------------------------------- control

_Mode: TypeAlias = Literal["wrench-consistent", "paper-selection"]

class ControlError(PmechError):
    """A controller configuration out of range (pm_core::control::ControlError)."""

class ControllerFault(PmechError):
    """A controller sample that produced no command (pm_core::control::hybrid::Fault)."""

@final
class HybridConfig:
    """Configuration of a hybrid force/position controller (pm_core::control::hybrid::HybridConfig)."""

    @staticmethod
    def proposed(params: Params) -> HybridConfig: ...
    @staticmethod
    def conventional(params: Params) -> HybridConfig: ...
    @staticmethod
    def adaptive(params: Params, friction: _F64 | None = None) -> HybridConfig: ...
    @staticmethod
    def paper_proposed(params: Params) -> HybridConfig: ...
    @staticmethod
    def paper_conventional(params: Params) -> HybridConfig: ...
    def copy(self) -> HybridConfig: ...
    @property
    def params(self) -> Params: ...
    @params.setter
    def params(self, value: Params) -> None: ...
    @property
    def model(self) -> _Model: ...
    @model.setter
    def model(self, value: _Model) -> None: ...
    @property
    def sample_time(self) -> float: ...
    @sample_time.setter
    def sample_time(self, value: float) -> None: ...
    @property
    def mode(self) -> _Mode: ...
    @mode.setter
    def mode(self, value: _Mode) -> None: ...
    @property
    def position_law(self) -> Literal["bp-network", "joint-pid"]: ...
    @property
    def amplification(self) -> _F64: ...
    @amplification.setter
    def amplification(self, value: _F64) -> None: ...
    @property
    def learning_rate(self) -> _F64: ...
    @learning_rate.setter
    def learning_rate(self, value: _F64) -> None: ...
    @property
    def pid_gains(self) -> _F64: ...
    @pid_gains.setter
    def pid_gains(self, value: _F64) -> None: ...
    @property
    def feed_forward(self) -> bool: ...
    @feed_forward.setter
    def feed_forward(self, value: bool) -> None: ...
    @property
    def force_kv(self) -> float: ...
    @force_kv.setter
    def force_kv(self, value: float) -> None: ...
    @property
    def force_ki(self) -> float: ...
    @force_ki.setter
    def force_ki(self, value: float) -> None: ...
    @property
    def force_bounds(self) -> _F64 | None: ...
    @force_bounds.setter
    def force_bounds(self, value: _F64 | None) -> None: ...
    @property
    def force_limit(self) -> _F64: ...
    @force_limit.setter
    def force_limit(self, value: _F64) -> None: ...
    @property
    def slew_rate(self) -> float | None: ...
    @slew_rate.setter
    def slew_rate(self, value: float | None) -> None: ...
    @property
    def pose_source(self) -> Literal["forward-kinematics", "vision"]: ...
    @pose_source.setter
    def pose_source(self, value: Literal["forward-kinematics", "vision"]) -> None: ...
    @property
    def fk(self) -> FkOptions: ...
    @fk.setter
    def fk(self, value: FkOptions) -> None: ...
    @property
    def vision_tolerance(self) -> float: ...
    @vision_tolerance.setter
    def vision_tolerance(self, value: float) -> None: ...
    @property
    def initial_pose(self) -> _F64: ...
    @initial_pose.setter
    def initial_pose(self, value: _F64) -> None: ...
    @property
    def friction(self) -> _F64 | None: ...
    @friction.setter
    def friction(self, value: _F64 | None) -> None: ...
    @property
    def friction_smoothing(self) -> float: ...
    @friction_smoothing.setter
    def friction_smoothing(self, value: float) -> None: ...
    @property
    def friction_measured_weight(self) -> float: ...
    @friction_measured_weight.setter
    def friction_measured_weight(self, value: float) -> None: ...
    @property
    def drive_time_constant(self) -> float: ...
    @drive_time_constant.setter
    def drive_time_constant(self, value: float) -> None: ...
    @property
    def drive_delay(self) -> int: ...
    @drive_delay.setter
    def drive_delay(self, value: int) -> None: ...
    @property
    def lag_compensation(self) -> bool: ...
    @lag_compensation.setter
    def lag_compensation(self, value: bool) -> None: ...
    @property
    def delay_compensation(self) -> bool: ...
    @delay_compensation.setter
    def delay_compensation(self, value: bool) -> None: ...
    @property
    def observer_bandwidth(self) -> float | None: ...
    @observer_bandwidth.setter
    def observer_bandwidth(self, value: float | None) -> None: ...
    def compensated(
        self, drive_time_constant: float, drive_delay: int, friction: _F64 | None = None
    ) -> HybridConfig: ...
    def with_bandwidth(self, omega: float) -> HybridConfig: ...
    def __eq__(self, value: object, /) -> bool: ...

@final
class ControllerStatus:
    """What one controller sample computed (pm_core::control::hybrid::Status)."""

    @property
    def task(self) -> _F64: ...
    @property
    def task_rate(self) -> _F64: ...
    @property
    def task_error(self) -> _F64: ...
    @property
    def fk_iterations(self) -> int: ...
    @property
    def fk_residual(self) -> float: ...
    @property
    def feed_forward(self) -> _F64: ...
    @property
    def feedback(self) -> _F64: ...
    @property
    def position_force(self) -> _F64: ...
    @property
    def desired_forces(self) -> _F64: ...
    @property
    def preload(self) -> float: ...
    @property
    def distribution_infeasible(self) -> bool: ...
    @property
    def force_law(self) -> float: ...
    @property
    def force_error(self) -> float: ...
    @property
    def network_gains(self) -> _F64: ...
    @property
    def saturated(self) -> list[bool]: ...
    @property
    def slew_limited(self) -> bool: ...
    @property
    def friction_feed_forward(self) -> _F64: ...
    @property
    def drive_lead(self) -> _F64: ...
    @property
    def disturbance(self) -> _F64: ...
    @property
    def estimates(self) -> _F64 | None: ...

@final
class Command:
    """One controller sample's command (pm_core::control::hybrid::Command)."""

    @property
    def forces(self) -> _F64: ...
    @property
    def status(self) -> ControllerStatus: ...

@final
class HybridController:
    """The hybrid force/position controller, stepped one sample at a time."""

    def __new__(cls, config: HybridConfig) -> HybridController: ...
    @property
    def config(self) -> HybridConfig: ...
    def reset(self) -> None: ...
    def set_adaptation_frozen(self, frozen: bool) -> bool: ...
    def reset_adaptation(self) -> bool: ...
    def step(
        self,
        lengths: _F64,
        rates: _F64,
        force: float,
        x_d: _F64,
        xd_dot: _F64 | None = None,
        xd_ddot: _F64 | None = None,
        vision: tuple[_F64, float] | None = None,
    ) -> Command: ...

@final
class Reference:
    """A reference (X_d, Xd_dot, Xd_ddot) (pm_core::trajectory::Reference)."""

    @property
    def position(self) -> _F64: ...
    @property
    def velocity(self) -> _F64: ...
    @property
    def acceleration(self) -> _F64: ...

def paper_trajectory(t: _FloatOrArray) -> Reference: ...
def sweep_expand(spec: str, format: Literal["toml", "json"] = "toml") -> list[str]: ...
def sweep_columns() -> list[str]: ...
def sweep_run(run: str) -> dict[str, Any]: ...
def sweep_local(runs: list[str], threads: int | None = None) -> list[dict[str, Any]]: ...
def sweep_to_csv(runs: list[str], out: str | os.PathLike[str], threads: int | None = None) -> dict[str, int]: ...

@final
class SweepOutput:
    def __new__(cls, path: str | os.PathLike[str]) -> SweepOutput: ...
    def holds(self, id: str) -> bool: ...
    def append(self, row: dict[str, Any]) -> None: ...

# ---------------------------------------------------------------- live (pm-daemon)

class LiveError(PmechError):
    """A live connection to pm-daemon failed (services, closed, timeout, steering busy)."""

class ReferenceRejected(LiveError):
    """The daemon (or the local finiteness check) refused a reference sample."""

    reason: str
    index: int
    value: float
    limit: float
    sequence: int
    t: float | None

class ParameterRejected(LiveError):
    """The daemon refused a parameter update."""

    reason: str
    index: int
    value: float
    limit: float
    sequence: int
    t: float | None

class RequestRejected(LiveError):
    """The daemon refused a request (enable, clear fault, stop)."""

    reason: str
    index: int
    value: float
    limit: float
    sequence: int
    t: float | None

_Columns: TypeAlias = dict[str, NDArray[Any]]

def wire_layouts() -> list[dict[str, Any]]: ...

@final
class LiveFrames:
    """Iterator over batches of new cycle frames (Live.frames)."""

    def __iter__(self) -> LiveFrames: ...
    def __next__(self) -> _Columns: ...
    @property
    def skipped(self) -> int: ...

@final
class Live:
    """A live connection to a running pm-daemon: watch every cycle, steer what is safe."""

    def __new__(cls, prefix: str, *, domain: str | None = None, capacity: int = 10000) -> Live: ...
    @property
    def prefix(self) -> str: ...
    @property
    def domain(self) -> str | None: ...
    @property
    def capacity(self) -> int: ...
    @property
    def closed(self) -> bool: ...
    @property
    def reference_active(self) -> bool: ...
    @property
    def reference_skipped(self) -> int: ...
    def latest(self, n: int | None = None, source: Literal["cycle", "feedback", "command"] = "cycle") -> _Columns: ...
    def counts(self) -> dict[str, dict[str, int]]: ...
    def status(self, timeout: float | None = 2.0) -> dict[str, Any]: ...
    def next_status(self, after: int, timeout: float | None = 2.0) -> dict[str, Any]: ...
    def frames(self, timeout: float = 1.0, *, from_start: bool = False) -> LiveFrames: ...
    def send_reference(
        self,
        t: _F64,
        position: _F64,
        velocity: _F64 | None = None,
        acceleration: _F64 | None = None,
        *,
        rate: float | None = None,
    ) -> int: ...
    def wait_reference(self, timeout: float | None = None) -> int: ...
    def set_parameters(
        self,
        *,
        force_kv: float | None = None,
        force_ki: float | None = None,
        pid_gains: _F64 | None = None,
        learning_rate: float | None = None,
        amplification: _F64 | None = None,
        force_bounds: _F64 | None = None,
        force_limit: _F64 | None = None,
        friction: _F64 | None = ...,
        friction_smoothing: float | None = None,
        friction_measured_weight: float | None = None,
        feed_override: float | None = None,
    ) -> int: ...
    def wait_parameters(self, sequence: int, timeout: float | None = 5.0) -> int: ...
    def enable(self, timeout: float | None = 5.0) -> None: ...
    def clear_fault(self, timeout: float | None = 5.0) -> None: ...
    def stop(self, timeout: float | None = 5.0) -> None: ...
    def feed_hold(self, timeout: float | None = 5.0) -> None: ...
    def feed_resume(self, timeout: float | None = 5.0) -> None: ...
    @staticmethod
    def state_name(code: int) -> str: ...
    def close(self) -> None: ...
    def __enter__(self) -> Live: ...
    def __exit__(self, *_args: object) -> bool: ...

# ---------------------------------------------------------------- identification

class IdentificationError(PmechError):
    """Dynamic identification failed (pm_sim::identification::IdentificationError)."""

@final
class BaseParameters:
    @property
    def rank(self) -> int: ...
    @property
    def names(self) -> list[str]: ...
    @property
    def parameter_names(self) -> list[str]: ...
    @property
    def independent(self) -> list[int]: ...
    @property
    def dependent(self) -> list[int]: ...
    @property
    def combinations(self) -> _F64: ...
    @property
    def pivots(self) -> _F64: ...
    def values(self, theta: _F64) -> _F64: ...
    def regressor(self, x: _F64, xdot: _F64, xddot: _F64) -> _F64: ...

@final
class Identification:
    @property
    def names(self) -> list[str]: ...
    @property
    def estimate(self) -> _F64: ...
    @property
    def sigma(self) -> _F64: ...
    @property
    def sigma_white(self) -> _F64: ...
    @property
    def base(self) -> BaseParameters: ...
    @property
    def theta(self) -> _F64: ...
    @property
    def samples(self) -> int: ...
    @property
    def rows(self) -> int: ...
    @property
    def condition(self) -> float: ...
    @property
    def residual_rms(self) -> _F64: ...
    @property
    def correlation_samples(self) -> float: ...
    @property
    def consistency(self) -> dict[str, Any] | None: ...
    def model(self) -> tuple[Params, _F64]: ...
    def write_params(self, path: str | os.PathLike[str]) -> None: ...

def base_parameters(
    params: Params | None = None,
    parameterisation: Literal["structured", "standard"] = "structured",
    smoothing_velocity: float = 1e-3,
) -> BaseParameters: ...
def structured_parameters(params: Params, friction: _F64 | None = None) -> _F64: ...
def identify_mcap(
    path: str | os.PathLike[str],
    nominal: Params | None = None,
    cutoff: float | None = 20.0,
    delay: int = 0,
    drive_time_constant: float = 0.0,
    measured_rates: bool = False,
    trim: float = 1.0,
    decimation: int = 5,
    parallel_cutoff: float | None = None,
    smoothing_velocity: float = 1e-3,
    momentum: bool = False,
    min_rate: float | None = None,
    consistent: bool = False,
) -> Identification: ...
def identify_arrays(
    t: _F64,
    lengths: _F64,
    forces: _F64,
    rates: _F64 | None = None,
    nominal: Params | None = None,
    cutoff: float | None = 20.0,
    delay: int = 0,
    drive_time_constant: float = 0.0,
    measured_rates: bool = False,
    trim: float = 1.0,
    decimation: int = 5,
    parallel_cutoff: float | None = None,
    smoothing_velocity: float = 1e-3,
    momentum: bool = False,
    min_rate: float | None = None,
    consistent: bool = False,
) -> Identification: ...

# ---------------------------------------------------------------- calibration

class CalibrationError(PmechError):
    """A calibration set that cannot be used (pm_sim::calibration::CalibrationError)."""

def calibrate_geometry(
    lengths: _F64,
    poses: _F64,
    *,
    params: Params | None = None,
    start: list[float] | None = None,
    sigma_length: float | None = None,
    sigma_height: float | None = None,
    sigma_angle: float | None = None,
) -> dict[str, Any]: ...

# ---------------------------------------------------------------- tool paths (pm_sim::path)

class PathError(PmechError):
    """A program refused before any motion (pm_sim::path::ReadError): FILE:LINE: reason."""

    file: str
    line: int
    reason: str

def plan_path(
    file: str | os.PathLike[str],
    *,
    params: str | os.PathLike[str] | None = None,
    tolerance: float = 5e-6,
    tip_jerk: float = 50.0,
    tip_acceleration: float = 3.0,
    joint_speed: float = 0.5,
    force_bound: float = 1800.0,
    rapid_feed: float = 0.2,
    grid: int | None = None,
    sample_time: float = 1e-3,
) -> dict[str, Any]: ...
