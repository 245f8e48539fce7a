"""Closed-loop simulation: the Rust core vs scipy.signal.lsim and the NumPy twin.

The paper plant (16 states, 4 voltages, 8 nodal loads, 4 displacements) with a random
stable 36-state controller of the H∞ design's sizes (52 states in all; poles near
−3000 rad/s, DC gain 2·10⁵ V/m so the wind gives volts, not kilovolts), under a 1 ms
wind record at dt = 10 µs:

* linear (no saturation, no noise): ``sb.simulate`` vs ``scipy.signal.lsim`` of the
  same 52-state loop with ZOH inputs (``interp=False``), 10⁵ and 10⁶ steps;
* saturated (±1 V, paper noise): ``sb.simulate`` vs the NumPy twin
  (``smartbeam_rs.reference.sim``), timed on fewer steps and scaled per step.

Everything runs on one core (BLAS threads pinned to 1). Ratios are from the same run.

Run: ``python benches/bench_sim.py [--steps 100000 1000000] [--twin-steps 20000]``
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import scipy.signal  # noqa: E402

import smartbeam_rs as sb  # noqa: E402
from smartbeam_rs.reference import sim as twin  # noqa: E402

DT = 1e-5


def random_controller(order: int = 36, seed: int = 0) -> sb.Controller:
    rng = np.random.default_rng(seed)
    speed = 3000.0
    A = -speed * np.eye(order) + rng.standard_normal((order, order)) * speed / (2 * np.sqrt(order))
    B = rng.standard_normal((order, 4))
    C = rng.standard_normal((4, order))
    C *= 2e5 / np.linalg.norm(C @ np.linalg.solve(-A, B), 2)
    return sb.Controller(A, B, C, np.zeros((4, 4)), name=f"random {order}-state")


def once(function) -> tuple[float, object]:
    start = time.perf_counter()
    value = function()
    return time.perf_counter() - start, value


def continuous_loop(plant: sb.Plant, K: sb.Controller) -> scipy.signal.StateSpace:
    """d → y of the 52-state loop with u = C_K x_K + D_K y (no saturation)."""
    A = np.block([[plant.A + plant.B @ K.D @ plant.C, plant.B @ K.C], [K.B @ plant.C, K.A]])
    B = np.vstack([plant.G, np.zeros((K.order, plant.n_disturbances))])
    C = np.hstack([plant.C, np.zeros((plant.n_outputs, K.order))])
    return scipy.signal.StateSpace(A, B, C, np.zeros((plant.n_outputs, plant.n_disturbances)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--twin-steps", type=int, default=20_000)
    args = parser.parse_args()

    fe = sb.Beam.paper().assemble()
    plant = fe.plant()
    K = random_controller()
    duration = max(args.steps) * DT + 1e-3
    load = sb.loads.wind(fe, duration=duration, dt=1e-3, seed=0)
    print(f"plant {plant.n_states} states + controller {K.order} states ({K.name}), dt = {DT:g} s")

    print("\nlinear loop (no saturation, no noise)")
    print(f"{'steps':>9} {'Rust (s)':>10} {'lsim (s)':>10} {'ratio':>8} {'max |y| diff':>13}")
    system = continuous_loop(plant, K)
    for steps in args.steps:
        t_final = steps * DT
        rust, res = once(lambda t=t_final: sb.simulate(plant, K, load, t, DT, v_max=None))
        rust = min(rust, once(lambda t=t_final: sb.simulate(plant, K, load, t, DT, v_max=None))[0])
        U = load.at(res.t + 1e-6 * DT)
        base, (_, y, _) = once(lambda U=U, t=res.t: scipy.signal.lsim(system, U, t, interp=False))
        # lsim integrates the continuous loop (no hold on y); the difference is the sampling.
        diff = np.max(np.abs(res.y - y)) / np.max(np.abs(y))
        print(f"{steps:>9} {rust:>10.3f} {base:>10.3f} {base / rust:>7.1f}x {diff:>13.1e}")

    print("\nsaturated loop (±1 V, paper noise)")
    noise = sb.Noise.paper()
    v_max = 1.0
    n = args.twin_steps
    base, ref = once(lambda: twin.simulate(
        plant.A, plant.B, plant.G, plant.C, K.A, K.B, K.C, K.D, load.t, load.forces, n, DT,
        np.full(4, v_max), noise=(noise.relative, noise.absolute, noise.seed)))
    check = sb.simulate(plant, K, load, n * DT, DT, noise=noise, v_max=v_max)
    agreement = np.max(np.abs(check.voltage - ref["u"])) / np.max(np.abs(ref["u"]))
    print(f"NumPy twin: {n} steps in {base:.2f} s ({1e6 * base / n:.1f} µs/step); "
          f"voltages agree to {agreement:.1e}, {np.mean(np.abs(ref['u']) == v_max):.0%} saturated")
    print(f"{'steps':>9} {'Rust (s)':>10} {'twin (s)*':>10} {'ratio':>8}")
    for steps in args.steps:
        t_final = steps * DT
        rust = min(once(lambda t=t_final: sb.simulate(plant, K, load, t, DT, noise=noise,
                                                       v_max=v_max))[0] for _ in range(2))
        scaled = base / n * steps
        print(f"{steps:>9} {rust:>10.3f} {scaled:>10.1f} {scaled / rust:>7.0f}x")
    print("* twin time scaled per step from the run above")


if __name__ == "__main__":
    main()
