"""The redundancy-utilisation PV command generator of the paper, eq. (6)/(13), discretised.

Continuous law (eq. 6): qdot = K J+ (Xd - X) + K alpha (I - J+ J) grad Phi.

Discretisation (Tustin, period T): the trapezoidal rule q_{k+1} = q_k + T/2 (qdot_k +
qdot_{k+1}) with qdot_{k+1} taken from the task error linearised through J_k gives, for
the primary term, the explicit step

    q_{k+1} = q_k + T qdot_k,  qdot_k = K' J+ ebar + K alpha (I - J+ J) grad Phi,
    K' = K / (1 + K T / 2),    ebar = (Xd_k + Xd_{k+1}) / 2 - X_k,

so that an error in R(J) decays with the pole (1 - KT/2) / (1 + KT/2), the bilinear image
of the continuous exp(-K T) (the paper's theorem, Xdot = K (Xd - X)_R(J)).

alpha comes from the secondary policy: fixed; eq. (9) for dPhi/dt = rate; eq. (10) for
dPhi/dt = -lambda (Phi - M). Both use the primary velocity actually commanded (K' J+ ebar
in place of K J+ (Xd - X)), so the predicted rate grad Phi^T qdot equals the prescribed
one whenever it is achievable. alpha = 0 when grad Phi has no component in N(J). The
secondary velocity is clipped to ||K alpha (I - J+ J) grad Phi|| <= r ||K' J+ ebar||
(section III.B; ``clip_ratio`` r), optionally to an absolute ``max_speed``, and halved
on each reversal of its direction (``damp_reversals``, a project addition).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .objectives import Objective
from .pinv import PinvCounters, PseudoInverse
from .rls import RlsGradient
from .tasks import Task


@dataclass(frozen=True)
class GeneratorConfig:
    """K (``gain``, 1/s), T (``period``, s) and the pseudo-inverse of :mod:`pinv`."""

    gain: float = 100.0
    period: float = 0.002
    pinv: str = "normal"
    series_terms: int = 3
    series_limit: float = 0.5
    rank_tol: float = 1e-6

    def __post_init__(self) -> None:
        for name in ("gain", "period"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")


@dataclass(frozen=True)
class FixedAlpha:
    """alpha held at ``alpha`` (positive increases Phi, eq. 6)."""

    alpha: float


@dataclass(frozen=True)
class PrescribedRate:
    """alpha from eq. (9) for dPhi/dt = ``rate`` (per s; + to maximise, - to minimise)."""

    rate: float


@dataclass(frozen=True)
class ConvergeTo:
    """alpha from eq. (10): dPhi/dt = -``rate`` (Phi - ``target``), ``rate`` > 0 in 1/s."""

    target: float
    rate: float


@dataclass(frozen=True)
class RlsConfig:
    """Gradient estimate of :mod:`rls`, updated every ``interval`` s of generator time."""

    beta: float = 0.95
    p0: float = 1e3
    perturbation: float = 1e-2
    interval: float = 0.01
    seed: int | None = None


@dataclass(frozen=True)
class Secondary:
    """The secondary term: objective, alpha policy, gradient source and clipping.

    ``gradient`` is ``"analytic"`` (the objective's own) or ``"rls"`` (eq. 16-17 with
    ``rls``). ``clip_ratio`` is r of section III.B (None: no relative clip; note that with
    r the secondary term is zero whenever the task error is zero). ``max_speed`` (rad/s,
    Euclidean norm) bounds the secondary velocity absolutely. ``damp_reversals`` (not in
    the paper) halves the secondary speed whenever its direction reverses from one step
    to the next, which removes the discrete law's period-2 chatter at the optimum of Phi
    in N(J) (docs/paper.md shows it with and without).
    """

    objective: Objective
    policy: FixedAlpha | PrescribedRate | ConvergeTo
    gradient: str = "analytic"
    clip_ratio: float | None = 8.0
    max_speed: float | None = None
    damp_reversals: bool = True
    rls: RlsConfig = field(default_factory=RlsConfig)

    def __post_init__(self) -> None:
        if self.gradient not in ("analytic", "rls"):
            raise ValueError(f"gradient must be 'analytic' or 'rls', got {self.gradient!r}")
        if self.gradient == "analytic" and not self.objective.analytic:
            raise ValueError(
                f"objective {self.objective.name!r} has no analytic gradient; use gradient='rls'"
            )
        if isinstance(self.policy, ConvergeTo) and self.policy.rate <= 0:
            raise ValueError(f"ConvergeTo rate must be positive (1/s), got {self.policy.rate}")
        for name in ("clip_ratio", "max_speed"):
            value = getattr(self, name)
            if value is not None and not value >= 0.0:
                raise ValueError(f"{name} must be >= 0 or None, got {value!r}")


@dataclass
class Counters:
    """Event counts since construction or :meth:`CommandGenerator.reset`."""

    steps: int = 0
    alpha_zero: int = 0
    clipped: int = 0
    reversals: int = 0
    rls_updates: int = 0
    pinv: PinvCounters = field(default_factory=PinvCounters)


class StepResult:
    """One generator step. Arrays are reused: the next step overwrites them (copy to keep).

    ``qdot`` rad/s, ``q_next`` = q + T qdot rad, ``error`` the task error ebar used (task
    rows, m and rad), ``primary``/``secondary`` rad/s, ``alpha``, ``phi`` (objective value
    at q, nan without a secondary term), ``gradient`` (grad Phi used, per rad),
    ``dphi_dt`` = grad^T qdot (predicted rate per s), ``clipped`` (the secondary term was
    clipped) and ``rate_achieved`` (the policy's rate was commanded unclipped).
    """

    def __init__(self, n: int, m: int) -> None:
        self.qdot = np.zeros(n)
        self.q_next = np.zeros(n)
        self.error = np.zeros(m)
        self.primary = np.zeros(n)
        self.secondary = np.zeros(n)
        self.gradient = np.zeros(n)
        self.alpha = 0.0
        self.phi = math.nan
        self.dphi_dt = math.nan
        self.clipped = False
        self.rate_achieved = False


class CommandGenerator:
    """Joint commands for task ``task`` of the frame of kinematics provider ``kin``."""

    def __init__(
        self,
        kin,
        task: Task,
        config: GeneratorConfig | None = None,
        secondary: Secondary | None = None,
    ) -> None:
        self.kin = kin
        self.task = task
        self.config = config or GeneratorConfig()
        self.secondary = secondary
        n, m = kin.n, task.dim
        self.n, self.m = n, m
        c = self.config
        self.pinv = PseudoInverse(m, n, c.pinv, c.series_terms, c.series_limit, c.rank_tol)
        self.counters = Counters(pinv=self.pinv.counters)
        self.result = StepResult(n, m)
        if secondary is None:
            self.result.qdot = self.result.primary  # qdot is the primary term alone
        self._J = np.zeros((m, n))
        self._e2 = np.zeros(m)
        self._k_primary = c.gain / (1.0 + 0.5 * c.gain * c.period)
        self._last_secondary = np.zeros(n)
        self._damping = 1.0
        self.rls: RlsGradient | None = None
        if secondary is not None and secondary.gradient == "rls":
            r = secondary.rls
            rng = np.random.default_rng(r.seed)
            self.rls = RlsGradient(n, r.beta, r.p0, r.perturbation, rng)
            self._rls_every = max(1, round(r.interval / c.period))
            self._probe = kin.spawn()

    @property
    def jacobian(self) -> np.ndarray:
        """The task Jacobian J (m x n) of the last step."""
        return self._J

    def reset(self) -> None:
        """Forget the series' G_k and the RLS estimate; zero the counters."""
        self.pinv.reset()
        if self.rls is not None:
            self.rls.reset()
        c = self.counters
        c.steps = c.alpha_zero = c.clipped = c.rls_updates = c.reversals = 0
        c.pinv.reset()
        self._last_secondary[:] = 0.0
        self._damping = 1.0

    def step(self, q: np.ndarray, target, target_next=None) -> StepResult:
        """One step from joint angles ``q`` (rad) towards ``target`` (layout of :mod:`tasks`).

        With ``target_next`` (the target one period later) the error is the Tustin midpoint
        ebar = (e(target) + e(target_next)) / 2; without it, e(target).
        """
        q = self._check_shape(q)
        self.kin.update(q)
        kin, e = self.kin, self.result.error
        try:
            self.task.error(_as_target(target), kin.position, kin.rotation, e)
            if target_next is not None:
                self.task.error(_as_target(target_next), kin.position, kin.rotation, self._e2)
                e += self._e2
                e *= 0.5
        except (ValueError, IndexError, TypeError):
            # Re-raise as a message naming the expected layout.
            self.task.check_target(target)
            if target_next is not None:
                self.task.check_target(target_next)
            raise
        # A non-finite q makes X, hence e, non-finite too: one check covers both.
        if not math.isfinite(float(e.sum())):
            self._check_finite(q)
            raise ValueError(f"task error is not finite ({e.tolist()}): check the target")
        return self._advance()

    def step_error(self, q: np.ndarray, error: np.ndarray) -> StepResult:
        """One step from ``q`` (rad) for a given task error Xd - X (task rows, m and rad)."""
        q = self._check_finite(self._check_shape(q))
        error = np.asarray(error, float)
        if error.shape != (self.m,) or not math.isfinite(float(error.sum())):
            raise ValueError(
                f"{self.task.name} error must be {self.m} finite values, got {error.tolist()}"
            )
        self.kin.update(q)
        self.result.error[:] = error
        return self._advance()

    def primary_map(self, q: np.ndarray) -> np.ndarray:
        """The primary term's matrix at ``q`` (rad): ``K' J+`` (n x m; rad/s per unit of
        task error, m or rad), so that primary = primary_map(q) @ e (eq. 6 with the Tustin
        gain K' = K / (1 + K T / 2), eq. 13). The term is linear in the error, so a caller
        can prepare this matrix before the error is known; a copy, not reused."""
        q = self._check_finite(self._check_shape(q))
        self.kin.update(q)
        self.task.jacobian(self.kin.J6, self.kin.rotation, self._J)
        return self._k_primary * self.pinv.compute(self._J)

    def _check_shape(self, q) -> np.ndarray:
        if type(q) is not np.ndarray or q.dtype != np.float64:
            q = np.asarray(q, float)
        if q.shape != (self.n,):
            raise ValueError(f"q must have {self.n} joint angles (rad), got shape {q.shape}")
        return q

    def _check_finite(self, q: np.ndarray) -> np.ndarray:
        if not math.isfinite(float(q.sum())):
            raise ValueError(f"q must be finite, got {q.tolist()}")
        return q

    def _advance(self) -> StepResult:
        kin, res, cfg = self.kin, self.result, self.config
        J = self._J
        self.task.jacobian(kin.J6, kin.rotation, J)
        Jp = self.pinv.compute(J)
        np.matmul(Jp, res.error, out=res.primary)
        res.primary *= self._k_primary
        if self.secondary is not None:
            self._secondary(Jp, J)
            np.add(res.primary, res.secondary, out=res.qdot)
            res.dphi_dt = float(res.gradient @ res.qdot)
        np.multiply(res.qdot, cfg.period, out=res.q_next)
        res.q_next += kin.q  # kin.q, not q: callers may pass the last q_next back in
        self.counters.steps += 1
        return res

    def _secondary(self, Jp: np.ndarray, J: np.ndarray) -> None:
        sec, res, kin, K = self.secondary, self.result, self.kin, self.config.gain
        phi = sec.objective.value(kin)
        res.phi = phi
        if self.rls is not None:
            if self.counters.steps % self._rls_every == 0:
                self.rls.perturb_and_observe(self._probe_value, kin.q, phi)
                self.counters.rls_updates += 1
            res.gradient[:] = self.rls.estimate
        else:
            res.gradient[:] = sec.objective.gradient(kin)
        g = res.gradient
        Ng = g - Jp @ (J @ g)
        gNg = float(g @ Ng)
        res.clipped = False
        res.rate_achieved = False
        if not gNg > 1e-12 * float(g @ g):
            res.alpha = 0.0
            res.secondary[:] = 0.0
            self.counters.alpha_zero += 1
            return
        policy = sec.policy
        if isinstance(policy, FixedAlpha):
            alpha = policy.alpha
        else:
            wanted = (
                policy.rate
                if isinstance(policy, PrescribedRate)
                else -policy.rate * (phi - policy.target)
            )
            alpha = (wanted - float(g @ res.primary)) / (K * gNg)  # eq. (9) / (10)
        np.multiply(Ng, K * alpha, out=res.secondary)
        bound = math.inf
        if sec.clip_ratio is not None:
            bound = sec.clip_ratio * math.sqrt(float(res.primary @ res.primary))
        if sec.max_speed is not None:
            bound = min(bound, sec.max_speed)
        speed = math.sqrt(float(res.secondary @ res.secondary))
        damping = self._reversal_damping(res.secondary)
        if sec.damp_reversals:
            bound = min(bound, speed) * damping
        if speed > bound:
            scale = bound / speed
            res.secondary *= scale
            alpha *= scale
            res.clipped = True
            self.counters.clipped += 1
        else:
            res.rate_achieved = not isinstance(policy, FixedAlpha)
        res.alpha = alpha

    def _reversal_damping(self, secondary: np.ndarray) -> float:
        """Count a reversal of the secondary direction; the factor damping reversals.

        Near the optimum of Phi in N(J) the rate law asks for a huge alpha, the clipped
        step overshoots the optimum and the next one comes back: a period-2 chatter of the
        discrete law. The factor halves on each reversal and regrows 10 % a step without
        one, so that the chatter shrinks geometrically.
        """
        if float(secondary @ self._last_secondary) < 0.0:
            self._damping *= 0.5
            self.counters.reversals += 1
        else:
            self._damping = min(1.0, 1.1 * self._damping)
        self._last_secondary[:] = secondary
        return self._damping

    def _probe_value(self, q: np.ndarray) -> float:
        self._probe.update(q)
        return self.secondary.objective.value(self._probe)


def _as_target(target):
    homogeneous = getattr(target, "homogeneous", None)
    return homogeneous if homogeneous is not None else target
