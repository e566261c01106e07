"""Forward-Euler direct transcription (time stepping, eq. 24).

Decision variables, by name: states X (nx, N+1) at the knots t_k = k·dt and inputs U (nu, N),
piecewise constant: input k acts on [t_k, t_k+1). Constraint ``dynamics``:
X(k+1) = f_dt(X(k), U(k), dt). A condition of a step (``samples``) is judged on the
input of the step and the state it leads to, (U(k), X(k+1)), as the time-stepping
complementarity of the paper pairs them. The running cost is the Euler sum dt·Σ L(X(k), U(k),
U̇(k)) with U̇(k) the forward difference of the inputs (zero in the last step).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ciplan.transcription.nlp import NLPBuilder, Samples


class ForwardEuler:
    """Transcribe x(k+1) = step(x(k), u(k), dt) on [0, horizon] with N steps into ``builder``."""

    def __init__(self, builder: NLPBuilder, step: ca.Function, n_steps: int, horizon: float,
                 state_labels: tuple[str, ...] | None = None,
                 input_labels: tuple[str, ...] | None = None):
        """``step`` is f_dt(x, u, dt); labels name the rows ("quantity component") for reports."""
        self.builder = builder
        self.n_steps, self.dt = n_steps, horizon / n_steps
        self.times = np.linspace(0.0, horizon, n_steps + 1)
        nx, nu = step.size1_in(0), step.size1_in(1)
        builder.set_grid("knot", self.times)
        builder.set_grid("step", self.times[:-1])  # a step's inputs act from its start
        self.X = builder.variable("X", nx, n_steps + 1, labels=state_labels, grid="knot")
        self.U = builder.variable("U", nu, n_steps, labels=input_labels, grid="step")
        self._step, self._labels = step, state_labels

    def add_dynamics(self) -> None:
        """The constraint X(k+1) − f_dt(X(k), U(k), dt) = 0 of every step, one function of
        (X(k), U(k), X(k+1)) mapped over the steps."""
        step = self._step
        symbol = ca.MX if step.is_a("MXFunction") else ca.SX
        x, u, x_next = (symbol.sym(name, step.size1_in(i)) for name, i in
                        (("x", 0), ("u", 1), ("x_next", 0)))
        defect = ca.Function("dynamics", [x, u, x_next], [x_next - step(x, u, self.dt)])
        X = self.X
        self.builder.mapped_constraint("dynamics", defect, (X[:, :-1], self.U, X[:, 1:]),
                                       grid="step", labels=self._labels)

    def samples(self, grid: str) -> Samples:
        """The samples of a condition's grid: for "sample" each step's input with the state it
        leads to, (U(k), X(k+1)), k = 0..N−1; for "state" every knot state X(k), k = 0..N."""
        if grid == "sample":
            return Samples(self.X[:, 1:], self.U, "step", ("X",), ("U",))
        if grid == "state":
            return Samples(self.X, ca.DM.zeros(self.U.size1(), self.n_steps + 1), "knot",
                           ("X",), ())
        raise ValueError(f"unknown condition grid '{grid}'")

    def between_steps(self, fraction: float) -> Samples:
        """The straight path X(k) + fraction·(X(k+1) − X(k)) between knots, with U(k)."""
        X = self.X
        return Samples(X[:, :-1] + fraction * (X[:, 1:] - X[:, :-1]), self.U, "step", (), ())

    @property
    def input_rates(self) -> ca.MX:
        """U̇(k) = (U(k+1) − U(k))/dt, zero in the last step (nu, N)."""
        U = self.U
        return ca.horzcat((U[:, 1:] - U[:, :-1]) / self.dt, ca.MX.zeros(U.size1(), 1))

    def integral(self, stage_cost: ca.Function, *extra) -> ca.MX:
        """Euler sum dt·Σ_k stage_cost(X(k), U(k), U̇(k), *extra) (extra: one column per step)."""
        values = stage_cost.map(self.n_steps)(self.X[:, :-1], self.U, self.input_rates, *extra)
        return self.dt * ca.sum2(values)
