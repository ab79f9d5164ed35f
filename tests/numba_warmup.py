"""Compile (or load from numba's cache) the kernels the test suite runs, once, before it starts.

``python tests/numba_warmup.py GROUP``: ``loops`` compiles the point-mass closed loops (RK4 and
Dormand-Prince) and the recursive estimators; ``many`` the parallel Monte Carlo loop, the
kernels the tests call directly and the rigid-platform loop. Measured cold on an idle machine
(CPU): RK4 about 60 s, Dormand-Prince 5 s after it, estimators 4 s; Monte Carlo 43 s (it
compiles the RK4 loop again, inside the parallel one: in the same process after ``loops`` it
would wait for it), rigid 15 s.
``tests/conftest.py`` runs the two groups side by side in the pytest-xdist controller, so that
the workers (and the CLI subprocesses they start) load the compiled kernels instead of each
compiling them at the same time on a fresh clone.
"""

from __future__ import annotations

import sys

import numpy as np


def _loops() -> None:
    from cableid.estimators import make_estimator
    from cableid.estimators.base import use_engine
    from cableid.simulation import warm_up

    warm_up(integrator="rk4")
    warm_up(integrator="dopri")
    rng = np.random.default_rng(0)
    Phi, Z = rng.standard_normal((8, 3)), rng.standard_normal((8, 1))
    with use_engine("compiled"):
        for name in ("rls", "gradient", "kalman"):
            make_estimator(name).reset(np.zeros((3, 1))).fit(Phi, Z)


def _many() -> None:
    from cableid.model.robot import Cable, Robot
    from cableid.simulation import _kernel as K
    from cableid.simulation import _rigid_kernel as RK
    from cableid.simulation import monte_carlo
    from cableid.simulation.core import _setup
    from cableid.simulation.trajectories import Excitation

    cables = tuple(Cable(name=f"c{i + 1}", anchor=np.array(a), tension_min=10.0,
                         tension_max=1000.0)
                   for i, a in enumerate(([-1.0, -1.0], [1.0, -1.0], [0.0, 1.0])))
    robot = Robot(name="warm-up", dimension=2, mass=1.0, gravity=np.zeros(2), cables=cables)
    monte_carlo(robot, n_runs=2, duration=2e-3, threads=1)
    # the kernels the tests call directly (this process has the right-hand side compiled now)
    s = _setup(robot, robot, "pid", "none", target=(0.0, 0.0), duration=2e-3, integrator="dopri")
    K.deriv_only(0.0, s.X0, s.dt, *s.args)
    kind, tp, wp = Excitation().kernel_params(2)
    K.traj_many(np.linspace(0.0, 1.0, 3), kind, tp, wp, 2)
    K._static_friction(K.FR_COULOMB_VISCOUS, np.zeros(10), 0.1)
    K._dyn_friction(K.FR_LUGRE, np.ones(6), 0.1, 0.0)
    RK.run_rigid_rk4(*RK.compile_args_example())


GROUPS = {"loops": _loops, "many": _many}

if __name__ == "__main__":
    GROUPS[sys.argv[1]]()
