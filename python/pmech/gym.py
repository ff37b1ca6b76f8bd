"""The tilting head as a Gymnasium environment, ``pmech/TiltingHead-v0``.

Importing this module (it needs ``gymnasium``: ``pip install pmech[gym]``)
registers the environment; ``import pmech`` alone does not import it.

>>> import gymnasium, pmech.gym
>>> env = gymnasium.make("pmech/TiltingHead-v0", preset="realistic", duration=0.01)
>>> obs, info = env.reset(seed=0)
>>> obs.shape
(18,)

The task: track the paper's trajectory (eq 44) from rest at ``X_d(0)``
with the pm-sim plant (``pmech.Plant``, one sample period ``T_s`` per
step), for ``duration`` seconds.

Observation (18,) float64, what the controller sees at the sample ``t_k``:
``[d (4), ḋ (4), f_4 (1), X_d (3), Ẋ_d (3), Ẍ_d (3)]``: the measured limb
lengths (m), limb rates (m/s) and limb 4's force (N), then the reference
at ``t_k`` (m, rad; per s; per s²).

Action (4,) float64:

* ``action="forces"`` (default): the four drive commands Γ (N) within the
  drive limits ``±Plant.force_limit``;
* ``action="residual"``: a correction within ``±residual_limit`` (N) added
  to the command of a built-in ``HybridController`` (``controller_config``;
  default: the proposed BP-network PID, configured for the preset as
  ``simulate_paper`` configures it), which sees the same measurement.

Either way the plant limits the command to the drive limits, and on the
realistic preset applies it one sample later (the computation delay).

Reward after a step to ``t_{k+1}``:
``r = −(|d − d_d| / 1 mm) − effort_weight · mean((a / a_max)²)``, with
``d`` the plant's *true* limb lengths, ``d_d = IK(X_d(t_{k+1}))`` the
desired ones, ``a`` the action and ``a_max`` its bound (the force limit
or ``residual_limit``).

An episode terminates when the plant leaves its valid state (a
``PlantError``), a true limb length leaves the stroke
``[stroke_min, stroke_max]``, or (residual mode) the built-in controller
faults; ``info["reason"]`` says which. It is truncated at the
trajectory's end (``duration / T_s`` steps). A bad action (wrong shape,
not finite) raises ``ValueError`` or ``pmech.PlantError`` before the
plant moves.

``TiltingHeadVectorEnv`` is the vector version over ``pmech.PlantBatch``
(gymnasium's ``VectorEnv`` API, next-step autoreset), registered as the
environment's ``vector_entry_point``: ``gymnasium.make_vec(ENV_ID,
num_envs=64, vectorization_mode="vector_entry_point")``.
"""

from __future__ import annotations

from typing import Any, Literal

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from numpy.typing import NDArray

import pmech

__all__ = ["ENV_ID", "OBSERVATION", "TiltingHeadEnv", "TiltingHeadVectorEnv", "default_controller"]

ENV_ID = "pmech/TiltingHead-v0"
"""The registered id."""

OBSERVATION = (
    "d1 d2 d3 d4 d1_dot d2_dot d3_dot d4_dot f4 z_d alpha_d beta_d z_d_dot alpha_d_dot beta_d_dot "
    "z_d_ddot alpha_d_ddot beta_d_ddot"
).split()
"""Names of the observation's 18 entries, in order."""

_TRACKING_SCALE = 1e-3  # m: the reward's unit of tracking error (1 mm)


def default_controller(preset: Literal["ideal", "realistic"]) -> pmech.HybridConfig:
    """The built-in controller of ``action="residual"``: the proposed BP-network PID
    (``HybridConfig.proposed(Params.paper())``), with every compensation for the
    realistic preset's drives (2 ms lag, one-sample delay) on that preset, as
    ``simulate_paper`` configures it."""
    config = pmech.HybridConfig.proposed(pmech.Params.paper())
    return config.compensated(0.002, 1) if preset == "realistic" else config


class _Task:
    """What the scalar and vector environments share: the reference over the
    episode, the spaces, the reward and the checks."""

    def __init__(
        self,
        preset: str,
        action: str,
        duration: float,
        sample_time: float,
        residual_limit: float,
        effort_weight: float,
        force_limit: float,
        params: pmech.Params,
    ) -> None:
        if action not in ("forces", "residual"):
            raise ValueError(f'action must be "forces" or "residual", got {action!r}')
        if not (np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be finite and positive, got {duration}")
        if not (np.isfinite(residual_limit) and residual_limit > 0):
            raise ValueError(f"residual_limit must be finite and positive, got {residual_limit}")
        if not (np.isfinite(effort_weight) and effort_weight >= 0):
            raise ValueError(f"effort_weight must be finite and >= 0, got {effort_weight}")
        self.preset = preset
        self.residual = action == "residual"
        self.steps = max(1, round(duration / sample_time))
        t = np.asarray(np.arange(self.steps + 1) * sample_time, dtype=np.float64)
        reference = pmech.paper_trajectory(t)
        self.reference = np.hstack([reference.position, reference.velocity, reference.acceleration])
        self.lengths_d = pmech.ik(pmech.Params.paper(), np.ascontiguousarray(reference.position))
        self.stroke = (params.stroke_min, params.stroke_max)
        self.action_limit = residual_limit if self.residual else force_limit
        self.effort_weight = effort_weight
        limit = np.full(4, self.action_limit)
        self.action_space = spaces.Box(-limit, limit, dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(len(OBSERVATION),), dtype=np.float64)

    def observation(self, lengths: NDArray[np.float64], rates: NDArray[np.float64], force: Any, k: Any) -> Any:
        """Observation rows from measurement rows and sample indices."""
        return np.concatenate([lengths, rates, np.asarray(force)[..., None], self.reference[k]], axis=-1)

    def reward(self, lengths: NDArray[np.float64], k: Any, action: NDArray[np.float64]) -> Any:
        """The reward (module docs) for true lengths at sample k after action."""
        tracking = np.linalg.norm(lengths - self.lengths_d[k], axis=-1) / _TRACKING_SCALE
        effort = np.mean((action / self.action_limit) ** 2, axis=-1)
        return -(tracking + self.effort_weight * effort)

    def out_of_stroke(self, lengths: NDArray[np.float64]) -> Any:
        """Whether true lengths leave the stroke (or are NaN)."""
        low, high = self.stroke
        return ~np.all((lengths >= low) & (lengths <= high), axis=-1)


def _action(action: Any, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """The action as a float64 array of `shape`, or ValueError / PlantError."""
    a = np.ascontiguousarray(action, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    bad = ~np.isfinite(a).reshape(-1, 4).all(axis=1)
    if bad.any():
        error = pmech.PlantError(f"action is not finite: {a.tolist()}")
        if a.ndim == 2:
            error.row = int(np.argmax(bad))
        raise error
    return a


class TiltingHeadEnv(gymnasium.Env[NDArray[np.float64], NDArray[np.float64]]):
    """The tilting head tracking the paper's trajectory (module docs).

    Args:
        preset: the plant, ``"ideal"`` or ``"realistic"`` (``pmech.Plant``).
        action: ``"forces"`` (the drive commands) or ``"residual"`` (added to
            the built-in controller's command).
        duration: episode length (s); truncation after ``duration / T_s`` steps.
        residual_limit: the residual action's bound (N).
        effort_weight: weight of the effort term of the reward.
        controller_config: the built-in controller of the residual mode
            (None: ``default_controller(preset)``).
        **plant: further ``pmech.Plant`` options (params, payload,
            friction_scale, cutting, sample_time, delay); the noise seed comes
            from ``reset(seed=...)``.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        preset: Literal["ideal", "realistic"] = "ideal",
        *,
        action: str = "forces",
        duration: float = 1.0,
        residual_limit: float = 200.0,
        effort_weight: float = 0.1,
        controller_config: pmech.HybridConfig | None = None,
        **plant: Any,
    ) -> None:
        self.plant = pmech.Plant(preset, **plant)
        self.task = _Task(
            preset,
            action,
            duration,
            self.plant.sample_time,
            residual_limit,
            effort_weight,
            self.plant.force_limit,
            self.plant.params,
        )
        self.action_space = self.task.action_space
        self.observation_space = self.task.observation_space
        self.controller = (
            pmech.HybridController(controller_config or default_controller(preset)) if self.task.residual else None
        )
        self._k = 0
        self._measurement: pmech.Measurement | None = None
        self._obs = np.zeros(len(OBSERVATION))

    def _observe(self, m: pmech.Measurement) -> NDArray[np.float64]:
        self._measurement = m
        self._obs = self.task.observation(m.lengths, m.rates, m.force, self._k)
        return self._obs

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """Back to rest at X_d(0), t = 0; the plant's noise seed is drawn from the
        environment's generator (seeded by ``seed``)."""
        super().reset(seed=seed)
        noise_seed = int(self.np_random.integers(2**63))
        self._k = 0
        if self.controller is not None:
            self.controller.reset()
        return self._observe(self.plant.reset(seed=noise_seed)), {"t": 0.0}

    def step(
        self, action: Any
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """One sample period with ``action`` (module docs)."""
        if self._measurement is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        a = _action(action, (4,))
        forces = a
        if self.controller is not None:
            m, r = self._measurement, self.task.reference[self._k]
            try:
                command = self.controller.step(m.lengths, m.rates, m.force, r[0:3], r[3:6], r[6:9], vision=m.vision)
            except pmech.ControllerFault as fault:
                return self._end(f"controller fault: {fault}")
            forces = command.forces + a
        try:
            m = self.plant.step(forces)
        except pmech.PlantError as error:
            return self._end(f"plant: {error}")
        self._k += 1
        obs = self._observe(m)
        lengths = self.plant.lengths
        reward = float(self.task.reward(lengths, self._k, a))
        info: dict[str, Any] = {"t": m.t}
        terminated = bool(self.task.out_of_stroke(lengths))
        if terminated:
            info["reason"] = "stroke"
        return obs, reward, terminated, self._k >= self.task.steps, info

    def _end(self, reason: str) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Termination without a new state: the last observation, a reward of −1 s of
        the worst tracking the stroke allows."""
        self._measurement = None
        low, high = self.task.stroke
        return self._obs, -2.0 * (high - low) / _TRACKING_SCALE, True, False, {"reason": reason}


class TiltingHeadVectorEnv(VectorEnv[NDArray[np.float64], NDArray[np.float64], NDArray[Any]]):
    """``num_envs`` TiltingHeadEnv over one ``pmech.PlantBatch`` (gymnasium's
    ``VectorEnv`` API, next-step autoreset: the step after an episode ends resets
    that environment and returns its first observation with reward 0).

    Args:
        num_envs: number of environments.
        preset, action, duration, residual_limit, effort_weight,
            controller_config, **plant: as ``TiltingHeadEnv``.
    """

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        preset: Literal["ideal", "realistic"] = "ideal",
        *,
        action: str = "forces",
        duration: float = 1.0,
        residual_limit: float = 200.0,
        effort_weight: float = 0.1,
        controller_config: pmech.HybridConfig | None = None,
        **plant: Any,
    ) -> None:
        self.num_envs = num_envs
        self.plants = pmech.PlantBatch(num_envs, preset, **plant)
        self.task = _Task(
            preset,
            action,
            duration,
            self.plants.sample_time,
            residual_limit,
            effort_weight,
            self.plants.force_limit,
            self.plants.params,
        )
        self.single_action_space = self.task.action_space
        self.single_observation_space = self.task.observation_space
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, num_envs)
        config = controller_config or default_controller(preset)
        self.controllers = [pmech.HybridController(config) for _ in range(num_envs)] if self.task.residual else None
        self._k = np.zeros(num_envs, dtype=np.int64)
        self._done = np.zeros(num_envs, dtype=bool)
        self._obs = np.zeros((num_envs, len(OBSERVATION)))
        self._m: Any = None

    def _noise_seed(self) -> int:
        return int(self.np_random.integers(2**63 - 2**20))

    def _merge(self, m: pmech.MeasurementBatch, rows: NDArray[np.bool_]) -> None:
        obs = self.task.observation(m.lengths, m.rates, m.force, self._k)
        self._obs = np.where(rows[:, None], obs, self._obs)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """Every environment back to rest at X_d(0); plant i's noise seed is a drawn
        base plus i."""
        if isinstance(seed, list):
            seed = seed[0]
        super().reset(seed=seed)
        self._k[:] = 0
        self._done[:] = False
        if self.controllers is not None:
            for c in self.controllers:
                c.reset()
        self._m = self.plants.reset(seed=self._noise_seed())
        self._merge(self._m, np.ones(self.num_envs, dtype=bool))
        return self._obs.copy(), {}

    def step(
        self, actions: Any
    ) -> tuple[NDArray[np.float64], NDArray[Any], NDArray[Any], NDArray[Any], dict[str, Any]]:
        """One sample period of every environment (class docs)."""
        if self._m is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        a = _action(actions, (self.num_envs, 4))
        n = self.num_envs
        rewards = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        reason: list[str | None] = [None] * n
        done = self._done.copy()
        if done.any():
            self._k[done] = 0
            if self.controllers is not None:
                for i in np.flatnonzero(done):
                    self.controllers[i].reset()
            fresh = self.plants.reset(seed=self._noise_seed(), mask=done)
            self._merge(fresh, done)
            self._m = _Rows(fresh, self._m, done)
        live = ~done
        forces = a.copy()
        m = self._m
        if self.controllers is not None:
            for i in np.flatnonzero(live):
                r = self.task.reference[self._k[i]]
                vision = (np.ascontiguousarray(m.vision_rotation[i]), float(m.vision_height[i]))
                try:
                    c = self.controllers[i].step(
                        m.lengths[i], m.rates[i], float(m.force[i]), r[0:3], r[3:6], r[6:9], vision=vision
                    )
                except pmech.ControllerFault as fault:
                    terminated[i], reason[i] = True, f"controller fault: {fault}"
                    continue
                forces[i] += c.forces
        stepping = live & ~terminated
        stepped = self.plants.step(np.ascontiguousarray(forces), mask=stepping)
        failed = stepping & ~stepped.ok
        errors = self.plants.errors
        for i in np.flatnonzero(failed):
            reason[i] = f"plant: {errors[i]}"
        self._k[stepping & stepped.ok] += 1
        ok = stepping & stepped.ok
        self._merge(stepped, ok)
        lengths = self.plants.lengths
        rewards[ok] = self.task.reward(lengths[ok], self._k[ok], a[ok])
        stroke = ok & self.task.out_of_stroke(lengths)
        for i in np.flatnonzero(stroke):
            reason[i] = "stroke"
        low, high = self.task.stroke
        ended = live & ~ok
        rewards[ended] = -2.0 * (high - low) / _TRACKING_SCALE
        terminated |= failed | stroke
        truncated = ok & ~stroke & (self._k >= self.task.steps)
        self._done = terminated | truncated
        # The next step takes the masked-in measurements of this one.
        self._m = _Rows(stepped, self._m, ok)
        info: dict[str, Any] = {"reason": np.array(reason, dtype=object), "_reason": np.array([r is not None for r in reason])}
        return self._obs.copy(), rewards, terminated, truncated, info


class _Rows:
    """The freshest measurement row of each environment: ``new``'s where ``rows``,
    else ``old``'s (a MeasurementBatch-like view for the controllers)."""

    def __init__(self, new: Any, old: Any, rows: NDArray[np.bool_]) -> None:
        pick = lambda a, b: np.where(rows.reshape((-1,) + (1,) * (np.ndim(a) - 1)), a, b)  # noqa: E731
        self.lengths = pick(new.lengths, old.lengths)
        self.rates = pick(new.rates, old.rates)
        self.force = pick(new.force, old.force)
        self.vision_rotation = pick(new.vision_rotation, old.vision_rotation)
        self.vision_height = pick(new.vision_height, old.vision_height)


gymnasium.register(
    id=ENV_ID,
    entry_point="pmech.gym:TiltingHeadEnv",
    vector_entry_point="pmech.gym:TiltingHeadVectorEnv",
)
