"""The same work in six implementations, side by side: sample-steps per second and ratios.

    python benchmarks/compare.py [--quick] [--batch B] [--T SECONDS] [--scipy-samples N]

Every entry runs the default preset, scenario A, on the same Monte Carlo batch (mass, inertia
and disturbance step amplitudes sampled per run, ``_common.monte_carlo_batch``), the same
fixed-step RK4 at dt = 1 ms over the same horizon:

* fast path (float32, float64): ``jq.simulate_batch`` (batch-minor, split over the cores);
* naive vmap (float32, float64): ``jax.vmap`` of the reference rollout
  (``jq.simulate_batch(..., backend="reference")``, jaxquad/sim/reference_rollout.py);
* NumPy, vectorised over the batch (float64): tests/numpy_spec.py, the independent implementation
  the tests compare with;
* diffrax (float64): ``diffrax.diffeqsolve`` with classical RK4 (its Butcher tableau in
  ``diffrax.AbstractERK``: diffrax ships no RK4) and a constant step on the
  batch's ``jq.derivative`` (vmapped); it saves |p - p_d| at every sample for the position
  metrics, does not clip the estimates after each step and accumulates no other metric;
* scipy (float64): ``scipy.integrate.solve_ivp`` one run at a time on numpy_spec's derivative,
  with ``RK45`` held to steps of dt (``first_step = max_step = dt``, loose tolerances), for
  ``--scipy-samples`` runs only: its rate is per sample-step taken and does not depend on
  the batch size, so it is extrapolated to the batch; RK45 makes 6 evaluations a step, not 4.

JAX entries report the compile time (first call minus the best later call) apart from the
run time (best of ``--repeats``). pos_rmse of each entry is compared with the fast path's
float64 value as a check that the work is the same (the maximum relative difference).
"""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parents[1] / "tests"))  # numpy_spec
import _common  # noqa: E402

HEADERS = [
    "implementation",
    "dtype",
    "batch",
    "compile (s)",
    "run (s)",
    "sample-steps/s",
    "vs fast f32",
    "pos_rmse diff",
]


def numpy_params(params) -> dict:
    """numpy_spec's parameter dict for a batch of ``_common.monte_carlo_batch`` (leading batch axis)."""
    import numpy as np
    import numpy_spec

    P = numpy_spec.params("default", "A")
    J = np.asarray(params.plant.J, float)
    P.update(m=np.asarray(params.plant.m, float), Jx=J[:, 0], Jy=J[:, 1], Jz=J[:, 2])
    P["dist_step"] = np.asarray(params.disturbance.step_amp, float)[:, :, 0]
    return P


def run_numpy(params, size: int, horizon) -> tuple[float, object]:
    import numpy_spec

    P = numpy_params(params)
    start = time.perf_counter()
    result = numpy_spec.simulate(P, B=size, T=horizon.T, dt=horizon.dt)
    return time.perf_counter() - start, result["pos_rmse"]


def run_scipy(params, samples: int, horizon) -> tuple[float, int, object]:
    """(wall time, steps taken, pos_rmse) of ``samples`` runs, one solve_ivp each."""
    import numpy as np
    import numpy_spec
    from scipy.integrate import solve_ivp

    P = numpy_params(params)
    grid = np.arange(horizon.n_steps + 1) * horizon.dt
    rmse, steps = [], 0
    start = time.perf_counter()
    for i in range(samples):
        Pi = {k: (v[i : i + 1] if isinstance(v, np.ndarray) and v.ndim and v.shape[0] == len(P["m"]) else v)
              for k, v in P.items()}  # fmt: skip
        Pi.update(m=float(Pi["m"][0]), Jx=float(Pi["Jx"][0]), Jy=float(Pi["Jy"][0]), Jz=float(Pi["Jz"][0]))
        x0 = numpy_spec.initial_state(Pi, 1)[0]

        def f(t, y, Pi=Pi):
            return numpy_spec.derivative(t, y[None], Pi)[0][0]

        sol = solve_ivp(f, (0.0, horizon.T), x0, method="RK45", t_eval=grid, first_step=horizon.dt,
                        max_step=horizon.dt, rtol=1e3, atol=1e3)  # fmt: skip
        steps += sol.t.size - 1
        p_d = np.stack([numpy_spec.reference(t, Pi, 1)[0][0] for t in sol.t])
        rmse.append(np.sqrt(np.mean(np.sum((sol.y[:3].T - p_d) ** 2, axis=1))))
    return time.perf_counter() - start, steps, np.asarray(rmse)


def diffrax_rk4():
    """Classical RK4 as a diffrax solver (diffrax ships no RK4; its Butcher tableau)."""
    import diffrax
    import numpy as np

    class RK4(diffrax.AbstractERK):
        tableau = diffrax.ButcherTableau(  # unannotated: a class attribute, not a field
            c=np.array([0.5, 0.5, 1.0]),
            b_sol=np.array([1.0, 2.0, 2.0, 1.0]) / 6.0,
            b_error=np.zeros(4),  # unused at a constant step
            a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
        )
        interpolation_cls = diffrax.ThirdOrderHermitePolynomialInterpolation.from_k

        def order(self, terms):
            return 4

    return RK4()


def diffrax_solver(horizon, in_axes):
    """A jitted batch solve: params -> pos_rmse, by ``diffrax.diffeqsolve`` with fixed-step RK4."""
    import diffrax
    import jax
    import jax.numpy as jnp

    import jaxquad as jq
    from jaxquad.model import closed_loop

    @jax.jit
    def solve(params):
        def vector_field(t, y, args):
            return jax.vmap(lambda s, p: jq.derivative(t, s, p)[0], in_axes=(0, in_axes))(y, params)

        def position_error(t, y, args):
            ref = jax.vmap(lambda p: closed_loop.exogenous(t, p).ref.p, in_axes=(in_axes,))(params)
            return jnp.linalg.norm(y.plant.p - ref, axis=-1)

        y0 = jax.vmap(jq.init, in_axes=(in_axes,))(params)
        dtype = params.plant.m.dtype
        ts = jnp.arange(horizon.n_steps + 1, dtype=dtype) * horizon.dt
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(vector_field), diffrax_rk4(), 0.0, horizon.T, horizon.dt, y0,
            saveat=diffrax.SaveAt(ts=ts, fn=position_error), stepsize_controller=diffrax.ConstantStepSize(),
            max_steps=horizon.n_steps + 1,
        )  # fmt: skip
        return jnp.sqrt(jnp.mean(sol.ys**2, axis=0))

    return solve


def main() -> None:
    parser = _common.parser(
        __doc__, "batch 256, T = 0.5 s, 2 scipy runs of 0.2 s", smoke="batch 4, T = 0.05 s, 1 scipy run"
    )
    parser.add_argument("--batch", type=int, default=None, help="default 1024 (256 with --quick)")
    parser.add_argument("--T", type=float, default=None, help="horizon (s); default 2 (0.5 with --quick)")
    parser.add_argument("--scipy-samples", type=int, default=None, help="runs for solve_ivp (default 4, 2 quick)")
    args = parser.parse_args()
    _common.start(args)

    import numpy as np

    import jaxquad as jq

    size = args.batch or (4 if args.smoke else 256 if args.quick else 1024)
    horizon = jq.Horizon(args.T or (_common.SMOKE_T if args.smoke else 0.5 if args.quick else 2.0), 1e-3)
    scipy_samples = args.scipy_samples or (1 if args.smoke else 2 if args.quick else 4)
    scipy_horizon = jq.Horizon(min(horizon.T, 0.2 if args.quick else 0.5), horizon.dt)
    work = size * horizon.n_steps
    print(
        f"# default preset, scenario A, batch {size}, T = {horizon.T} s, dt = {horizon.dt} s ({work:.3g} sample-steps)"
    )
    batches = {dtype: _common.monte_carlo_batch(size, dtype) for dtype in ("float32", "float64")}
    entries = []  # (name, dtype, compile (s) or None, run (s), sample-steps/s, pos_rmse or None)
    for name, fn in (
        ("fast path (jq.simulate_batch)", jq.simulate_batch),
        ("naive vmap", lambda p, a, h: jq.simulate_batch(p, a, h, backend="reference")),
    ):
        for dtype in ("float32", "float64"):
            params, axes = batches[dtype]
            first, run, out = _common.timed(lambda p=params, a=axes, f=fn: f(p, a, horizon), args.repeats)
            entries.append((name, dtype, first - run, run, work / run, out.pos_rmse))
            print(f"# {name} {dtype}: {work / run:.3g} sample-steps/s", flush=True)
    params, axes = batches["float64"]
    if importlib.util.find_spec("diffrax") is None:
        print("# diffrax: not installed (the bench extra: pip install -e '.[dev,bench]'), skipped", flush=True)
    else:
        solve = diffrax_solver(horizon, axes)
        first, run, out = _common.timed(lambda: solve(params), args.repeats)
        entries.append(("diffrax diffeqsolve RK4", "float64", first - run, run, work / run, out))
        print(f"# diffrax: {work / run:.3g} sample-steps/s", flush=True)
    run, out = run_numpy(params, size, horizon)
    entries.append(("NumPy vectorised", "float64", None, run, work / run, out))
    print(f"# numpy: {work / run:.3g} sample-steps/s", flush=True)
    wall, steps, _ = run_scipy(params, scipy_samples, scipy_horizon)
    rate = steps / wall
    entries.append((f"scipy solve_ivp loop ({scipy_samples} runs of {scipy_horizon.T} s, extrapolated)", "float64",
                    None, work / rate, rate, None))  # fmt: skip
    print(f"# scipy: {rate:.3g} sample-steps/s", flush=True)

    reference = np.asarray(entries[1][5], float)  # the fast path in float64

    def diff(rmse) -> str:
        return "n/a" if rmse is None else f"{np.max(np.abs(np.asarray(rmse, float) - reference) / reference):.1e}"

    fast32 = entries[0][4]
    rows = [
        [
            name,
            dtype,
            size,
            "-" if c is None else f"{c:.2f}",
            f"{r:.3g}",
            f"{rate:.3g}",
            f"{rate / fast32:.3g}",
            diff(d),
        ]
        for name, dtype, c, r, rate, d in entries
    ]
    print()
    print(_common.table(HEADERS, rows))
    print()
    print("Speed-up of the fast path (its float32 and float64 rates over each entry's):")
    print(
        _common.table(
            ["implementation", "dtype", "fast f32 / it", "fast f64 / it"],
            [
                [name, dtype, f"{fast32 / rate:.3g}", f"{entries[1][4] / rate:.3g}"]
                for name, dtype, _, _, rate, _ in entries
            ],
        )
    )
    print()
    print("scipy's pos_rmse covers its shorter horizon, so it is not compared; diffrax's differs")
    print("by the post-step clip of the estimates that it lacks (when a clip acts).")


if __name__ == "__main__":
    main()
