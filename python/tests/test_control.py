"""The controllers as stepped objects (HybridConfig, HybridController) and paper_trajectory.

Independent checks: the paper's trajectory against eq 44 in closed form and
against finite differences; the wrench identity J_0^T Gamma = u_p at zero
error against ``task_force``; and a closed loop written in Python (the
exact forward dynamics integrated with the Bogacki-Shampine tableau in
numpy) against the Rust simulator.
"""

from __future__ import annotations

import math

import numpy as np
import pmech
import pytest

TS = 1e-3


def eq44(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = math.pi / 6
    s, c = math.sin(2 * t), math.cos(2 * t)
    return (
        np.array([0.7 + 0.02 * s, a * s, a * c]),
        np.array([0.04 * c, 2 * a * c, -2 * a * s]),
        np.array([-0.08 * s, -4 * a * s, -4 * a * c]),
    )


# ---------------------------------------------------------------- paper_trajectory


def test_paper_trajectory_is_eq44_and_its_derivatives() -> None:
    for t in (0.0, 0.3, 1.7, 4.2):
        r = pmech.paper_trajectory(t)
        x, v, a = eq44(t)
        np.testing.assert_allclose(r.position, x, rtol=0, atol=1e-15)
        np.testing.assert_allclose(r.velocity, v, rtol=0, atol=1e-15)
        np.testing.assert_allclose(r.acceleration, a, rtol=0, atol=1e-15)
        h = 1e-5
        plus, minus = pmech.paper_trajectory(t + h), pmech.paper_trajectory(t - h)
        np.testing.assert_allclose((plus.position - minus.position) / (2 * h), r.velocity, atol=1e-8)
        np.testing.assert_allclose((plus.velocity - minus.velocity) / (2 * h), r.acceleration, atol=1e-8)


def test_paper_trajectory_vectorised_equals_scalar() -> None:
    t = np.linspace(0.0, 5.0, 101)
    r = pmech.paper_trajectory(t)
    assert r.position.shape == (101, 3)
    for i in (0, 37, 100):
        one = pmech.paper_trajectory(float(t[i]))
        assert np.array_equal(r.position[i], one.position)
        assert np.array_equal(r.velocity[i], one.velocity)
        assert np.array_equal(r.acceleration[i], one.acceleration)


def test_paper_trajectory_errors() -> None:
    with pytest.raises(ValueError, match="finite"):
        pmech.paper_trajectory(float("nan"))
    with pytest.raises(ValueError, match="finite"):
        pmech.paper_trajectory(np.array([0.0, np.inf]))
    with pytest.raises(TypeError):
        pmech.paper_trajectory(np.array([0, 1], dtype=np.int64))
    with pytest.raises(TypeError):
        pmech.paper_trajectory("1.0")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="contiguous"):
        pmech.paper_trajectory(np.linspace(0, 1, 10)[::2])


# ---------------------------------------------------------------- HybridConfig


def test_constructors(params: pmech.Params) -> None:
    proposed = pmech.HybridConfig.proposed(params)
    assert proposed.position_law == "bp-network"
    assert proposed.mode == "wrench-consistent"
    assert proposed.model == "paper"
    assert proposed.sample_time == TS
    assert proposed.amplification.shape == (3, 3)
    assert (proposed.amplification > 0).all()
    np.testing.assert_array_equal(proposed.learning_rate, [0.01] * 3)
    conventional = pmech.HybridConfig.conventional(params)
    assert conventional.position_law == "joint-pid"
    assert (conventional.pid_gains > 0).all()
    # The paper's printed numbers (eq 45; §6: K = diag(8700, 300, 70), one
    # factor for all three terms, read as per-term gains [K, K/T_s, K T_s]).
    np.testing.assert_array_equal(pmech.HybridConfig.paper_conventional(params).pid_gains, [[1100.0, 20.0, 20.0]] * 3)
    paper = pmech.HybridConfig.paper_proposed(params)
    k = np.array([8700.0, 300.0, 70.0])
    np.testing.assert_allclose(paper.amplification, np.column_stack([k, k / TS, k * TS]), rtol=1e-15)
    assert paper.force_kv == 120.0
    assert proposed.force_kv == 0.5


def test_properties_round_trip(params: pmech.Params) -> None:
    c = pmech.HybridConfig.proposed(params)
    c.mode = "paper-selection"
    c.model = "exact"
    c.feed_forward = False
    c.force_kv, c.force_ki = 0.3, 20.0
    c.force_limit = np.array([1500.0, 1600.0, 1700.0, 1800.0])
    c.slew_rate = 1e6
    c.initial_pose = np.array([0.69, 0.01, 0.5])
    c.force_bounds = np.array([[-500.0] * 4, [900.0] * 4])
    gains = c.amplification * 0.5
    c.amplification = gains
    c.learning_rate = np.array([0.0, 0.01, 0.02])
    c.pose_source = "vision"
    c.vision_tolerance = 1e-2
    c.fk = pmech.FkOptions(max_iterations=30)
    assert (c.mode, c.model, c.feed_forward, c.force_kv, c.force_ki) == ("paper-selection", "exact", False, 0.3, 20.0)
    np.testing.assert_array_equal(c.force_limit, [1500.0, 1600.0, 1700.0, 1800.0])
    assert c.slew_rate == 1e6
    np.testing.assert_array_equal(c.initial_pose, [0.69, 0.01, 0.5])
    np.testing.assert_array_equal(c.force_bounds, [[-500.0] * 4, [900.0] * 4])
    np.testing.assert_array_equal(c.amplification, gains)
    np.testing.assert_array_equal(c.learning_rate, [0.0, 0.01, 0.02])
    assert c.pose_source == "vision" and c.vision_tolerance == 1e-2
    assert c.fk.max_iterations == 30
    c.force_bounds = None
    c.slew_rate = None
    assert c.force_bounds is None and c.slew_rate is None
    copy = c.copy()
    assert copy == c
    copy.force_kv = 0.1
    assert copy != c


def test_setter_errors(params: pmech.Params) -> None:
    c = pmech.HybridConfig.proposed(params)
    with pytest.raises(ValueError, match="mode must be one of"):
        c.mode = "hybrid"  # type: ignore[assignment]
    with pytest.raises(ValueError, match="model"):
        c.model = "rigid"  # type: ignore[assignment]
    with pytest.raises(ValueError, match="pose_source"):
        c.pose_source = "laser"  # type: ignore[assignment]
    with pytest.raises(ValueError, match="shape"):
        c.amplification = np.ones(3)
    with pytest.raises(TypeError):
        c.force_limit = [1.0, 2.0, 3.0, 4.0]  # type: ignore[assignment]
    with pytest.raises(ValueError, match="joint PID"):
        pmech.HybridConfig.conventional(params).amplification  # noqa: B018
    with pytest.raises(ValueError, match="BP network"):
        c.pid_gains = np.ones((3, 3))


@pytest.mark.parametrize(
    ("field", "value", "named"),
    [
        ("sample_time", 0.0, "sample_time"),
        ("sample_time", float("nan"), "sample_time"),
        ("force_limit", np.array([2000.0, 2000.0, 0.0, 2000.0]), "force_limit"),
        ("slew_rate", -1.0, "slew_rate"),
        ("vision_tolerance", 0.0, "vision_tolerance"),
        ("initial_pose", np.array([0.7, 1.6, 0.0]), "initial_pose"),
        ("force_bounds", np.array([[1.0] * 4, [0.0] * 4]), "desired_forces"),
    ],
)
def test_invalid_config_raises_control_error(params: pmech.Params, field: str, value: object, named: str) -> None:
    c = pmech.HybridConfig.proposed(params)
    setattr(c, field, value)
    with pytest.raises(pmech.ControlError, match=f"`{named}`"):
        pmech.HybridController(c)


def test_invalid_gain_raises_control_error(params: pmech.Params) -> None:
    c = pmech.HybridConfig.proposed(params)
    g = c.amplification
    g[1, 2] = -1.0
    c.amplification = g
    with pytest.raises(pmech.ControlError):
        pmech.HybridController(c)
    assert issubclass(pmech.ControlError, pmech.PmechError)
    assert issubclass(pmech.ControllerFault, ValueError)


# ---------------------------------------------------------------- HybridController


def measurement_at(params: pmech.Params, x: np.ndarray, xdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return pmech.ik(params, x), pmech.inverse_jacobian(params, x) @ xdot


@pytest.mark.parametrize("make", [pmech.HybridConfig.proposed, pmech.HybridConfig.conventional])
def test_zero_error_wrench_is_the_model_task_force(params: pmech.Params, make) -> None:  # type: ignore[no-untyped-def]
    """At zero tracking error the feedback is zero and J_0^T Gamma = M Xdd + C Xd + N (eq 33)."""
    ctrl = pmech.HybridController(make(params))
    r = pmech.paper_trajectory(0.4)
    lengths, rates = measurement_at(params, r.position, r.velocity)
    command = ctrl.step(lengths, rates, 40.0, r.position, r.velocity, r.acceleration)
    j0 = pmech.inverse_jacobian(params, r.position)
    expected = pmech.task_force(params, r.position, r.velocity, r.acceleration, model="paper")
    np.testing.assert_allclose(j0.T @ command.forces, expected, rtol=1e-9, atol=1e-9)
    s = command.status
    np.testing.assert_allclose(s.task, r.position, atol=1e-12)
    np.testing.assert_allclose(s.task_error, 0.0, atol=1e-12)
    np.testing.assert_allclose(s.feedback, 0.0, atol=1e-6)
    np.testing.assert_allclose(s.feed_forward, expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(j0.T @ s.desired_forces, expected, rtol=1e-9, atol=1e-9)
    assert s.saturated == [False] * 4
    assert 0 < s.fk_iterations < 60 and s.fk_residual < 1e-9


def test_faults_leave_the_state_unchanged(params: pmech.Params) -> None:
    config = pmech.HybridConfig.proposed(params)
    a, b = pmech.HybridController(config), pmech.HybridController(config)
    r = pmech.paper_trajectory(0.0)
    good = measurement_at(params, r.position + np.array([1e-4, 2e-4, -1e-4]), r.velocity)
    bad_cases = [
        (np.full(4, np.nan), good[1], 40.0, r.position, "measurement is not finite"),
        (good[0], good[1], float("inf"), r.position, "measurement is not finite"),
        (good[0] + np.array([0.0, 0.0, 0.0, 5.0]), good[1], 40.0, r.position, "measurement rejected"),
        (good[0], good[1], 40.0, np.array([0.7, np.nan, 0.0]), "reference is not finite"),
        (good[0] + np.array([0.0, 0.0, 0.0, 1e-3]), good[1], 40.0, r.position, "measurement rejected"),
        (good[0], good[1], 40.0, np.array([3.0, 0.0, 0.0]), "reference"),
    ]
    for lengths, rates, force, x_d, message in bad_cases:
        with pytest.raises(pmech.ControllerFault, match=message):
            a.step(lengths, rates, force, x_d, r.velocity, r.acceleration)
    for _ in range(3):
        ca = a.step(*good, 40.0, r.position, r.velocity, r.acceleration)
        cb = b.step(*good, 40.0, r.position, r.velocity, r.acceleration)
        assert np.array_equal(ca.forces, cb.forces)
        assert np.isfinite(ca.forces).all()


def test_vision_pose_source(params: pmech.Params) -> None:
    config = pmech.HybridConfig.proposed(params)
    config.pose_source = "vision"
    ctrl = pmech.HybridController(config)
    r = pmech.paper_trajectory(0.2)
    lengths, rates = measurement_at(params, r.position, r.velocity)
    with pytest.raises(pmech.ControllerFault, match="vision pose required"):
        ctrl.step(lengths, rates, 40.0, r.position)
    p = pmech.pose(r.position)
    command = ctrl.step(lengths, rates, 40.0, r.position, vision=(p.rotation, float(r.position[0])))
    assert command.status.fk_iterations == 0
    np.testing.assert_allclose(command.status.task, r.position, atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        ctrl.step(lengths, rates, 40.0, r.position, vision=(np.eye(2), 0.7))


def test_step_argument_errors(params: pmech.Params) -> None:
    ctrl = pmech.HybridController(pmech.HybridConfig.proposed(params))
    r = pmech.paper_trajectory(0.0)
    lengths, rates = measurement_at(params, r.position, r.velocity)
    with pytest.raises(ValueError, match="shape"):
        ctrl.step(lengths[:3], rates, 40.0, r.position)
    with pytest.raises(TypeError):
        ctrl.step(lengths.astype(np.float32), rates, 40.0, r.position)
    with pytest.raises(TypeError):
        ctrl.step(lengths, rates, "40", r.position)  # type: ignore[arg-type]


def test_reset_and_config_copy(params: pmech.Params) -> None:
    config = pmech.HybridConfig.proposed(params)
    ctrl = pmech.HybridController(config)
    config.force_kv = 99.0
    assert ctrl.config.force_kv == 0.5
    r = pmech.paper_trajectory(0.0)
    meas = measurement_at(params, r.position + np.array([2e-4, 0.0, 1e-3]), r.velocity)

    def three() -> list[np.ndarray]:
        return [ctrl.step(*meas, 40.0, r.position, r.velocity, r.acceleration).forces for _ in range(3)]

    first = three()
    assert not np.array_equal(first[0], first[2])  # the integrators and networks advance
    ctrl.reset()
    assert all(np.array_equal(u, v) for u, v in zip(first, three(), strict=True))


# ---------------------------------------------------------------- closed loop


def python_closed_loop(config: pmech.HybridConfig, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """The ideal-preset run written by hand: exact forward dynamics, Bogacki-Shampine (one step per period), ideal drives."""
    params = pmech.Params.paper()
    ctrl = pmech.HybridController(config)
    x = pmech.paper_trajectory(0.0).position
    xdot = np.zeros(3)
    applied = pmech.minimum_norm(params, x, pmech.generalized_gravity(params, x, model="exact"))
    tasks, commands = [], []

    def f(x: np.ndarray, xdot: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return xdot, pmech.forward_dynamics(params, x, xdot, tau, model="exact")

    for k in range(round(duration / TS)):
        r = pmech.paper_trajectory(k * TS)
        lengths, rates = measurement_at(params, x, xdot)
        command = ctrl.step(lengths, rates, float(applied[3]), r.position, r.velocity, r.acceleration).forces
        tasks.append(x.copy())
        commands.append(command)
        tau = np.clip(command, -2000.0, 2000.0)
        k1 = f(x, xdot, tau)
        k2 = f(x + TS / 2 * k1[0], xdot + TS / 2 * k1[1], tau)
        k3 = f(x + 3 * TS / 4 * k2[0], xdot + 3 * TS / 4 * k2[1], tau)
        x = x + TS * (2 / 9 * k1[0] + 1 / 3 * k2[0] + 4 / 9 * k3[0])
        xdot = xdot + TS * (2 / 9 * k1[1] + 1 / 3 * k2[1] + 4 / 9 * k3[1])
        applied = tau
    return np.array(tasks), np.array(commands)


@pytest.mark.parametrize("make", [pmech.HybridConfig.proposed, pmech.HybridConfig.conventional, pmech.HybridConfig.adaptive])
def test_python_loop_agrees_with_the_rust_simulator(params: pmech.Params, make) -> None:  # type: ignore[no-untyped-def]
    config = make(params)
    duration = 0.3
    tasks, commands = python_closed_loop(config, duration)
    run = pmech.simulate_paper(controller_config=config, duration=duration, entry="paper")
    assert run.stopped is None
    assert run.task.shape == tasks.shape
    np.testing.assert_allclose(tasks, run.task, rtol=0, atol=1e-10)
    np.testing.assert_allclose(commands, run.command, rtol=0, atol=1e-6)
    assert np.abs(run.command).max() > 10.0  # the comparison is not of zeros


def test_adaptive_estimates_freeze_and_reset(params: pmech.Params) -> None:
    friction = np.tile([40.0, 15.0, 0.0], (4, 1))
    config = pmech.HybridConfig.adaptive(params, friction)
    ctrl = pmech.HybridController(config)
    x = np.array([0.7, 0.0, 0.5])
    lengths, rates = measurement_at(params, x, np.zeros(3))
    # A platform 1 mm below the reference: the estimates move every sample.
    target = x + np.array([1e-3, 0.0, 0.0])
    first = ctrl.step(lengths, rates, 0.0, target).status.estimates
    assert first is not None and first.shape == (34,)
    # Near the start values (one update): the platform mass, the table's viscous friction.
    assert abs(first[0] - params.platform_mass) < 0.05 * params.platform_mass
    assert np.allclose(first[22::3], 40.0, rtol=1e-3)
    second = ctrl.step(lengths, rates, 0.0, target).status.estimates
    assert second is not None and np.abs(second - first).max() > 0.0
    assert ctrl.set_adaptation_frozen(True)
    held = ctrl.step(lengths, rates, 0.0, target).status.estimates
    assert held is not None and np.array_equal(held, second)
    assert ctrl.reset_adaptation()
    assert ctrl.set_adaptation_frozen(True)
    again = ctrl.step(lengths, rates, 0.0, target).status.estimates
    # Back at the start values (frozen: no update after the reset).
    assert again is not None and again[0] == pytest.approx(params.platform_mass, rel=1e-12)
    assert first[0] != again[0]
    bp = pmech.HybridController(pmech.HybridConfig.proposed(params))
    assert bp.step(lengths, rates, 0.0, target).status.estimates is None
    assert not bp.set_adaptation_frozen(True) and not bp.reset_adaptation()
    with pytest.raises(ValueError):
        pmech.HybridConfig.adaptive(params, np.zeros((3, 3)))


def test_simulate_with_a_config(params: pmech.Params) -> None:
    default = pmech.simulate_paper(duration=0.5)
    same = pmech.simulate_paper(controller_config=pmech.HybridConfig.proposed(params), duration=0.5)
    assert np.array_equal(default.command, same.command)
    assert default.metrics == same.metrics
    pid = pmech.simulate_paper(controller_config=pmech.HybridConfig.conventional(params), duration=0.5)
    assert pid.metrics["controller"] == "pid"
    assert np.array_equal(pid.command, pmech.simulate_paper(controller="pid", duration=0.5).command)
    softer = pmech.HybridConfig.proposed(params)
    softer.amplification = softer.amplification * 0.25
    changed = pmech.simulate_paper(controller_config=softer, duration=0.5)
    assert not np.array_equal(changed.command, default.command)
    with pytest.raises(ValueError, match="one or the other"):
        pmech.simulate_paper(controller="pid", controller_config=softer)
    bad = pmech.HybridConfig.proposed(params)
    bad.sample_time = -1.0
    with pytest.raises(pmech.SimulationError, match="sample_time"):
        pmech.simulate_paper(controller_config=bad)


# ---------------------------------------------------------------- random input


@pytest.mark.parametrize("make", [pmech.HybridConfig.proposed, pmech.HybridConfig.conventional])
def test_random_samples_give_a_finite_command_or_a_fault(params: pmech.Params, make) -> None:  # type: ignore[no-untyped-def]
    """Random measurements and references (near the workspace, and anything):
    either a finite command or ControllerFault, never a crash or a NaN."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st
    from hypothesis.extra import numpy as hnp

    values = st.one_of(
        st.floats(0.4, 1.1),
        st.floats(-1.0, 1.0),
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([0.0, 1e308, -1e308, 5e-324]),
    )
    ctrl = pmech.HybridController(make(params))
    home = pmech.paper_trajectory(0.0)
    outcomes = {"command": 0, "fault": 0}
    near = hnp.arrays(np.float64, (4,), elements=st.floats(-1e-3, 1e-3))

    @settings(max_examples=300, deadline=None, derandomize=True, database=None, suppress_health_check=list(HealthCheck))
    @given(
        near,
        hnp.arrays(np.float64, (4,), elements=values),
        hnp.arrays(np.float64, (4,), elements=values),
        values,
        hnp.arrays(np.float64, (3,), elements=values),
        hnp.arrays(np.float64, (3,), elements=values),
        st.booleans(),
    )
    def check(dl, lengths, rates, force, x_d, xd_dot, plausible) -> None:  # type: ignore[no-untyped-def]
        if plausible:  # lengths close to a real pose, so FK and the laws run
            lengths = pmech.ik(params, home.position) + dl
            x_d = home.position + 0.01 * np.tanh(np.nan_to_num(x_d))
        try:
            command = ctrl.step(lengths, rates, force, x_d, xd_dot)
        except pmech.ControllerFault:
            outcomes["fault"] += 1
            ctrl.reset()
            return
        outcomes["command"] += 1
        assert np.isfinite(command.forces).all()
        assert (np.abs(command.forces) <= ctrl.config.force_limit).all()

    check()
    assert outcomes["command"] > 20 and outcomes["fault"] > 20, outcomes


# ---------------------------------------------------------------- compensations (issue 19)

LAW = np.array([[40.0, 15.0, 0.5], [35.0, 12.0, -1.0], [42.0, 16.0, 2.0], [0.0, 9.0, 0.0]])


def test_compensation_properties(params: pmech.Params) -> None:
    c = pmech.HybridConfig.proposed(params)
    assert c.friction is None and c.observer_bandwidth is None
    assert (c.drive_time_constant, c.drive_delay, c.lag_compensation, c.delay_compensation) == (0.0, 0, False, False)
    with pytest.raises(ValueError, match="no friction feed-forward"):
        c.friction_smoothing  # noqa: B018
    c.friction = LAW
    np.testing.assert_array_equal(c.friction, LAW)
    assert (c.friction_smoothing, c.friction_measured_weight) == (1e-3, 0.0)  # FrictionCompensation::new
    c.friction_smoothing, c.friction_measured_weight = 2e-3, 0.5
    c.friction = 2 * LAW  # keeps the smoothing and the weight
    assert (c.friction_smoothing, c.friction_measured_weight) == (2e-3, 0.5)
    c.observer_bandwidth = 120.0
    c.drive_time_constant, c.drive_delay, c.lag_compensation, c.delay_compensation = 2e-3, 1, True, True
    assert (c.observer_bandwidth, c.drive_time_constant, c.drive_delay) == (120.0, 2e-3, 1)
    pmech.HybridController(c)
    c.friction, c.observer_bandwidth = None, None
    assert c.friction is None and c.observer_bandwidth is None

    full = pmech.HybridConfig.proposed(params).compensated(2e-3, 1, LAW)
    assert (full.lag_compensation, full.delay_compensation, full.drive_delay) == (True, True, 1)
    assert full.observer_bandwidth == 150.0  # pm-core's default
    np.testing.assert_array_equal(full.friction, LAW)
    assert pmech.HybridConfig.proposed(params).compensated(2e-3, 1).friction is None
    faster = c.with_bandwidth(160.0)  # twice the default design: P scales with omega^2
    np.testing.assert_allclose(faster.amplification[:, 0], 4 * c.amplification[:, 0], rtol=1e-12)
    np.testing.assert_allclose(faster.amplification[:, 2], 2 * c.amplification[:, 2], rtol=1e-12)


@pytest.mark.parametrize(
    ("change", "error"),
    [
        (lambda c: setattr(c, "friction", np.where(LAW == 15.0, -15.0, LAW)), pmech.ControlError),
        (lambda c: setattr(c, "friction", np.full((4, 3), np.nan)), pmech.ControlError),
        (lambda c: setattr(c, "friction", LAW[:, :2].copy()), ValueError),
        (lambda c: (setattr(c, "friction", LAW), setattr(c, "friction_measured_weight", 1.5)), pmech.ControlError),
        (lambda c: setattr(c, "observer_bandwidth", -1.0), pmech.ControlError),
        (lambda c: setattr(c, "drive_time_constant", float("nan")), pmech.ControlError),
        (lambda c: setattr(c, "drive_delay", 9), pmech.ControlError),
        (lambda c: c.with_bandwidth(0.0), pmech.ControlError),
        (lambda c: c.compensated(2e-3, 1, np.ones(4)), ValueError),
    ],
)
def test_bad_compensation_values_raise(params: pmech.Params, change, error) -> None:  # type: ignore[no-untyped-def]
    c = pmech.HybridConfig.proposed(params)
    with pytest.raises(error):
        change(c)
        pmech.HybridController(c)


def test_friction_feed_forward_is_the_friction_law(params: pmech.Params) -> None:
    """A controller with a friction table and one without, fed the same samples, differ by
    exactly c_v v + F_c tanh(v / v_s) + f_0 at v = (1 - w) d_d' + w d' (computed here; the
    desired rates d_d' by central differences of the inverse kinematics)."""
    plain = pmech.HybridConfig.proposed(params)
    friction = plain.copy()
    friction.friction, friction.friction_smoothing, friction.friction_measured_weight = LAW, 2e-3, 0.25
    a, b = pmech.HybridController(plain), pmech.HybridController(friction)
    rng = np.random.default_rng(5)
    for k in range(0, 400, 7):
        t, h = k * TS, 1e-6
        r = pmech.paper_trajectory(t)
        desired = (pmech.ik(params, eq44(t + h)[0]) - pmech.ik(params, eq44(t - h)[0])) / (2 * h)
        lengths = pmech.ik(params, r.position + rng.normal(0.0, 1e-4, 3))  # a consistent pose off X_d
        rates = desired + rng.normal(0.0, 1e-3, 4)
        ca = a.step(lengths, rates, 40.0, r.position, r.velocity, r.acceleration)
        cb = b.step(lengths, rates, 40.0, r.position, r.velocity, r.acceleration)
        v = 0.75 * desired + 0.25 * rates
        law = LAW[:, 0] * v + LAW[:, 1] * np.tanh(v / 2e-3) + LAW[:, 2]
        np.testing.assert_allclose(cb.forces - ca.forces, law, rtol=0, atol=1e-5, err_msg=f"t = {t}")
        np.testing.assert_allclose(cb.status.friction_feed_forward, law, rtol=0, atol=1e-5)
        np.testing.assert_array_equal(ca.status.friction_feed_forward, np.zeros(4))
        assert cb.status.drive_lead.shape == (4,) and cb.status.disturbance.shape == (3,)
        np.testing.assert_array_equal(cb.status.disturbance, np.zeros(3))  # no observer
