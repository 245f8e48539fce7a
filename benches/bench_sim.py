"""Closed-loop simulation: the Rust core vs scipy.signal.lsim and the NumPy twin.

The paper plant (16 states, 4 voltages, 8 nodal loads, 4 displacements) with

* the full-order H∞ design ``sb.hinfsyn(sb.generalized_plant(plant, sb.Weights.paper()))``
  (36 states: 52 in all), and
* a random stable 36-state controller (poles near −3000 rad/s, DC gain 2·10⁵ V/m so the
  wind gives volts, not kilovolts),

under a 1 ms wind record at dt = 10 µs:

* linear (no saturation, no noise): ``sb.simulate`` vs ``scipy.signal.lsim`` of the
  same 52-state loop with ZOH inputs (``interp=False``), 10⁵ and 10⁶ steps;
* saturated (±10 V for the H∞ design, ±1 V for the random one; paper noise):
  ``sb.simulate`` vs the NumPy twin (``smartbeam_rs.reference.sim``), timed on fewer
  steps and scaled per step.

the H∞ design also with ``method="continuous"`` (plant and controller integrated as one
system: against lsim of the same loop, which it must equal, and against its NumPy twin), and
the two throughput goals of issue 20 §3 (``--goals`` runs only these):

* the 16-state open loop (``sb.simulate(plant, None, …)``, no saturation or noise, every sample
  kept) against ``scipy.signal.lsim`` of the plant ``d → y`` at 10⁵ steps (goal ≥ 30×);
* ``sb.simulate_batch`` of 10⁴ perturbed paper beams (±25 % on ``youngs_modulus``,
  ``density``, ``piezo_youngs_modulus``, ``piezo_density``, damping ratio 0.5–2 %) with the
  paper's order-2 controller (``sb.paper_controller``), closed and open loops, 0.5 s of wind
  at dt = 10 µs with the paper noise and ±500 V (goal ≤ 30 s on this 2-core machine),
  against one-by-one ``sb.simulate`` runs timed on a subset and scaled per sample (said so),
  whose reductions and peak voltages it must equal to 1e-12.

Both runs keep every sample (``decimate=1``). The Rust loop runs each subsystem in modal
coordinates when its eigenbasis is well conditioned (``step_form="auto"``, printed);
``--dense`` adds the forced dense path for comparison. Everything but the batch runs on one core
(BLAS threads pinned to 1); the batch uses every core. Ratios are from the same run.

Run: ``python benches/bench_sim.py [--goals] [--batch-samples 10000] [--subset 20]
[--steps 100000 1000000] [--twin-steps 20000] [--dense] [--repeat 3]`` (times are the best
of at least ``--repeat`` runs, and of as many as fit in 1.5 s for short ones, after three
warm-up runs, for Rust and lsim alike; the batch and its baseline are timed once).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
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


def best(
    function, repeats: int = 2, warmups: int = 3, min_seconds: float = 1.5, max_calls: int = 50
) -> tuple[float, object]:
    """Best time of at least ``repeats`` calls spread over at least ``min_seconds`` (at most
    ``max_calls``), after ``warmups`` untimed calls, and the last result.

    Earlier results are dropped before the next call, so no call pays for memory another
    one still holds. The warm-up calls put the allocator and the VM in the same state for
    every timed call of either side: a first touch of memory the process has not used
    yet costs far more here than a reused page, and whichever side runs first would pay
    for it. Short calls are repeated over a second and a half because this shared VM has
    slow spells of about a second: three 10 ms calls can all fall into one.
    """
    for _ in range(warmups):
        function()
    fastest, value, calls, start = np.inf, None, 0, time.perf_counter()
    while calls < repeats or (time.perf_counter() - start < min_seconds and calls < max_calls):
        value = None
        elapsed, value = once(function)
        fastest = min(fastest, elapsed)
        calls += 1
    return fastest, value


def continuous_loop(plant: sb.Plant, K: sb.Controller) -> scipy.signal.StateSpace:
    """d → y of the 52-state loop with u = C_K x_K + D_K y (no saturation)."""
    A = np.block([[plant.A + plant.B @ K.D @ plant.C, plant.B @ K.C], [K.B @ plant.C, K.A]])
    B = np.vstack([plant.G, np.zeros((K.order, plant.n_disturbances))])
    C = np.hstack([plant.C, np.zeros((plant.n_outputs, K.order))])
    return scipy.signal.StateSpace(A, B, C, np.zeros((plant.n_outputs, plant.n_disturbances)))


def bench_case(plant, K, load, v_max: float, args) -> None:
    forms = ["auto", "dense"] if args.dense else ["auto"]
    probe = sb.simulate(plant, K, load, 10 * DT, DT, v_max=None)
    print(
        f"\n== {K.name}: plant {plant.n_states} + controller {K.order} states, dt = {DT:g} s, "
        f"step form (plant, controller) = {probe.step_form}"
    )

    print("linear loop (no saturation, no noise)")
    print(f"{'steps':>9} {'form':>6} {'Rust (s)':>10} {'lsim (s)':>10} {'ratio':>8} {'max |y| diff':>13}")
    system = continuous_loop(plant, K)
    for steps in args.steps:
        t_final = steps * DT
        rust = {}
        for form in forms:
            rust[form], res = best(
                lambda t=t_final, f=form: sb.simulate(plant, K, load, t, DT, v_max=None, step_form=f),
                args.repeat,
            )
        U = load.at(res.t + 1e-6 * DT)
        base, (_, y, _) = best(
            lambda U=U, t=res.t: scipy.signal.lsim(system, U, t, interp=False), args.repeat
        )
        # lsim integrates the continuous loop (no hold on y); the difference is the sampling.
        diff = np.max(np.abs(res.y - y)) / np.max(np.abs(y))
        for form in forms:
            print(
                f"{steps:>9} {form:>6} {rust[form]:>10.3f} {base:>10.3f} "
                f"{base / rust[form]:>7.1f}x {diff:>13.1e}"
            )

    print(f"saturated loop (±{v_max:g} V, paper noise)")
    noise = sb.Noise.paper()
    n = args.twin_steps
    base, ref = once(
        lambda: twin.simulate(
            plant.A,
            plant.B,
            plant.G,
            plant.C,
            K.A,
            K.B,
            K.C,
            K.D,
            load.t,
            load.forces,
            n,
            DT,
            np.full(4, v_max),
            noise=(noise.relative, noise.absolute, noise.seed),
        )
    )
    check = sb.simulate(plant, K, load, n * DT, DT, noise=noise, v_max=v_max)
    agreement = np.max(np.abs(check.voltage - ref["u"])) / np.max(np.abs(ref["u"]))
    print(
        f"NumPy twin: {n} steps in {base:.2f} s ({1e6 * base / n:.1f} µs/step); "
        f"voltages agree to {agreement:.1e}, {np.mean(np.abs(ref['u']) == v_max):.0%} saturated"
    )
    print(f"{'steps':>9} {'form':>6} {'Rust (s)':>10} {'twin (s)*':>10} {'ratio':>8}")
    for steps in args.steps:
        t_final = steps * DT
        scaled = base / n * steps
        for form in forms:
            rust, _ = best(
                lambda t=t_final, f=form: sb.simulate(
                    plant, K, load, t, DT, noise=noise, v_max=v_max, step_form=f
                ),
                args.repeat,
            )
            print(f"{steps:>9} {form:>6} {rust:>10.3f} {scaled:>10.1f} {scaled / rust:>7.0f}x")
    print("* twin time scaled per step from the run above")


def open_loop_goal(fe, plant, args) -> None:
    """Goal (a): the 16-state open loop against lsim at 10⁵ steps."""
    steps = 100_000
    load = sb.loads.wind(fe, duration=steps * DT + 1e-3, dt=1e-3, seed=0)
    rust, res = best(lambda: sb.simulate(plant, None, load, steps * DT, DT, v_max=None), args.repeat)
    system = scipy.signal.StateSpace(plant.A, plant.G, plant.C, np.zeros((plant.ny, plant.nd)))
    U = load.at(res.t + 1e-6 * DT)
    base, (_, y, _) = best(lambda: scipy.signal.lsim(system, U, res.t, interp=False), args.repeat)
    diff = np.max(np.abs(res.y - y)) / np.max(np.abs(y))
    print(f"\n== goal (a): 16-state open loop, {steps} steps, every sample kept, step form {res.step_form}")
    print(
        f"Rust {rust:.4f} s ({1e6 * rust / steps:.3f} µs/step), lsim {base:.3f} s: "
        f"{base / rust:.1f}x (goal >= 30x); max |y| diff {diff:.1e}"
    )


def batch_goal(beam, args) -> None:
    """Goal (b): 10⁴ perturbed paper loops × 0.5 s of wind, closed and open, in one batch."""
    from smartbeam_rs.loop_stack import LoopStack

    n, t_final = args.batch_samples, 0.5
    fe = beam.assemble()
    nominal = fe.plant()
    K = sb.paper_controller()
    unc = sb.Uncertainty.paper()
    beams = unc.sample(beam, n, seed=0)
    start = time.perf_counter()
    stack = LoopStack.build(beam, K, None, "displacement", None)
    A, B, G = stack.plants(beams)
    plants = [dataclasses.replace(nominal, A=a, B=b, G=g) for a, b, g in zip(A, B, G, strict=True)]
    built = time.perf_counter() - start
    load = sb.loads.wind(fe, duration=t_final, dt=1e-3, seed=0)
    kwargs = {"t_final": t_final, "dt": DT, "noise": sb.Noise.paper(), "v_max": 500.0}
    steps = 2 * n * round(t_final / DT)
    print(
        f"\n== goal (b): {n} perturbed paper loops (±25 % moduli and densities, ζ 0.5–2 %), "
        f"{K.name}, {t_final:g} s of wind at dt = {DT:g} s, closed + open loops ({steps:.2e} steps)"
    )
    print(f"{n} plants stacked from the nominal model's parts in {built:.2f} s (not in the batch time)")
    cpu = time.process_time()
    batch_time, batch = once(lambda: sb.simulate_batch(plants, K, load, **kwargs))
    cpu = time.process_time() - cpu
    subset = list(range(0, n, max(1, n // args.subset)))[: args.subset]
    start = time.perf_counter()
    reductions, voltages, assembled = [], [], []
    for i in subset:
        open_loop = sb.simulate(plants[i], None, load, **kwargs)
        closed = sb.simulate(plants[i], K, load, **kwargs)
        reductions.append(sb.reduction(open_loop, closed, metric="rms"))
        voltages.append(np.max(np.abs(closed.voltage)))
    one_by_one = (time.perf_counter() - start) / len(subset) * n
    for i in subset:  # the beams' own plants, assembled (not timed)
        plant = beams[i].assemble().plant()
        open_loop = sb.simulate(plant, None, load, **kwargs)
        assembled.append(sb.reduction(open_loop, sb.simulate(plant, K, load, **kwargs), metric="rms"))
    rel = lambda a, b: np.max(np.abs(np.asarray(a) / np.asarray(b) - 1))  # noqa: E731
    print(
        f"batch {batch_time:.1f} s wall, {cpu:.1f} s CPU on {os.cpu_count()} cores "
        f"({1e9 * batch_time / steps:.0f} ns/step wall, {1e9 * cpu / steps:.0f} ns/step CPU) "
        f"(goal <= 30 s); one-by-one simulate {one_by_one:.1f} s* ({one_by_one / batch_time:.1f}x)"
    )
    print(
        f"on the {len(subset)} samples run one by one: reductions agree to "
        f"{rel(batch.reduction()[subset, 0], reductions):.1e}, max voltages to "
        f"{rel(batch.max_voltage[subset], voltages):.1e} (relative; goal 1e-12); with each beam's "
        f"assembled plant instead of the stacked one, reductions to {rel(assembled, reductions):.1e}"
    )
    print(
        f"reduction {np.min(batch.reduction()):.1f} to {np.max(batch.reduction()):.1f} %, "
        f"max |V| {np.max(batch.max_voltage):.3g} V"
    )
    print(f"* one-by-one time measured on {len(subset)} samples and scaled to {n}")


def continuous_case(plant, K, load, v_max: float, args) -> None:
    """``method="continuous"`` (plant and controller as one system, ``rust/src/sim/joint.rs``):
    linear, against lsim of the same continuous loop, which it must equal (both exact for the
    held load); saturated with the paper noise, against its NumPy twin."""
    print(f"\n== {K.name}, method='continuous' (the loop as one system, dense maps)")
    print(f"{'steps':>9} {'Rust (s)':>10} {'lsim (s)':>10} {'ratio':>8} {'max |y| diff':>13}")
    system = continuous_loop(plant, K)
    for steps in args.steps:
        rust, res = best(
            lambda t=steps * DT: sb.simulate(plant, K, load, t, DT, v_max=None, method="continuous"),
            args.repeat,
        )
        U = load.at(res.t + 1e-6 * DT)
        base, (_, y, _) = best(
            lambda U=U, t=res.t: scipy.signal.lsim(system, U, t, interp=False), args.repeat
        )
        diff = np.max(np.abs(res.y - y)) / np.max(np.abs(y))
        print(f"{steps:>9} {rust:>10.3f} {base:>10.3f} {base / rust:>7.1f}x {diff:>13.1e}")
    noise, n = sb.Noise.paper(), args.twin_steps
    levels = (noise.relative, noise.absolute, noise.seed)
    base, ref = once(
        lambda: twin.simulate_joint(
            plant.A, plant.B, plant.G, plant.C, K.A, K.B, K.C, K.D, load.t, load.forces, n, DT,
            np.full(plant.nu, v_max), noise=levels,
        )
    )  # fmt: skip
    rust, check = best(
        lambda: sb.simulate(plant, K, load, n * DT, DT, noise=noise, v_max=v_max, method="continuous"),
        args.repeat,
    )
    agreement = np.max(np.abs(check.voltage - ref["u"])) / np.max(np.abs(ref["u"]))
    saturated = np.mean(np.abs(ref["u"]) == v_max)
    print(
        f"saturated (±{v_max:g} V, paper noise), {n} steps: Rust {rust:.3f} s, NumPy twin {base:.2f} s "
        f"({base / rust:.0f}x); voltages agree to {agreement:.1e}, {saturated:.0%} saturated"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", action="store_true", help="run only the two throughput goals")
    parser.add_argument("--batch-samples", type=int, default=10_000)
    parser.add_argument("--subset", type=int, default=20, help="samples of the one-by-one baseline")
    parser.add_argument("--steps", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--twin-steps", type=int, default=20_000)
    parser.add_argument("--dense", action="store_true", help="also time step_form='dense'")
    parser.add_argument(
        "--repeat", type=int, default=3, help="best of this many runs, for the Rust core and for lsim alike"
    )
    args = parser.parse_args()

    beam = sb.Beam.paper()
    fe = beam.assemble()
    plant = fe.plant()
    open_loop_goal(fe, plant, args)
    batch_goal(beam, args)
    if args.goals:
        return
    design = sb.hinfsyn(sb.generalized_plant(plant, sb.Weights.paper()))
    hinf = sb.Controller(*design.controller_matrices, name="H∞ design (paper weights)")
    duration = max(args.steps) * DT + 1e-3
    load = sb.loads.wind(fe, duration=duration, dt=1e-3, seed=0)
    bench_case(plant, hinf, load, 10.0, args)  # its linear peak is ≈ 18 V
    continuous_case(plant, hinf, load, 10.0, args)
    bench_case(plant, random_controller(), load, 1.0, args)


if __name__ == "__main__":
    main()
