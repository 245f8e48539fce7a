"""The paper's results table (§6.1, §7.1–7.3): vibration reduction and peak voltage per load.

For the constant (step), sinusoidal (first natural frequency) and wind loads, with
``Noise.paper()`` (±1 % of the signal, floor ±5e-7 m) and the ±500 V actuator limit,
prints the free-end peak and RMS reduction against the open loop and the largest voltage
for LQR + reduced-order observer (the paper's Bryson weights), the full-order H∞
controller (``Weights.paper()``) and the order-2 fixed-order H∞ controller (``sb.hifoo``).

Run: ``python benches/paper_results.py [--t-final 0.2] [--dt 1e-5] [--hifoo-time 60]
[--literal-noise]`` (``--literal-noise``: the absolute ±5e-5 m reading of §5 instead).
"""

from __future__ import annotations

import argparse
import time

import smartbeam_rs as sb

V_MAX = 500.0


def designs(plant, hifoo_time: float):
    """``name -> (controller, note)`` for the three controllers of the paper."""
    lq = sb.lqr_design(plant)
    obs = sb.reduced_order_observer(plant)
    out = {"LQR + obs": (sb.observer_controller(lq, obs), f"observer order {obs.order}")}
    P = sb.generalized_plant(plant, sb.Weights.paper())
    full = sb.hinfsyn(P)
    out["H∞ full"] = (
        full.controller,
        f"order {full.order}, γ = {full.gamma:.4f}, certified "
        f"{full.closed_loop_norm:.4f}, {full.design_time:.2f} s",
    )
    if hifoo_time > 0:
        start = time.perf_counter()
        fixed = sb.hifoo(P, order=2, seed=0, init=full, max_time=hifoo_time)
        out["HIFOO 2"] = (
            sb.as_controller(fixed.controller),
            f"order 2, γ = {fixed.gamma:.4f}, certified "
            f"{fixed.closed_loop_norm:.4f}, {time.perf_counter() - start:.1f} s",
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=0.2, help="simulated time (s)")
    parser.add_argument("--dt", type=float, default=1e-5, help="time step (s)")
    parser.add_argument(
        "--hifoo-time", type=float, default=60.0, help="HIFOO wall-clock budget (s); 0 skips it"
    )
    parser.add_argument(
        "--literal-noise", action="store_true", help="absolute ±5e-5 m noise (the literal reading of §5)"
    )
    args = parser.parse_args()

    fe = sb.Beam.paper().assemble()
    plant = fe.plant()
    noise = (
        sb.Noise(relative=0.01, absolute=sb.noise.PAPER_NOISE_REFERENCE)
        if args.literal_noise
        else sb.Noise.paper()
    )
    controllers = designs(plant, args.hifoo_time)
    for name, (_, note) in controllers.items():
        print(f"{name:<10} {note}")
    print(f"noise: {noise}; {args.t_final:g} s at dt = {args.dt:g} s (ZOH), |V| <= {V_MAX:g} V")

    loads = {"constant": sb.loads.step(fe), "sinusoidal": sb.loads.sine(fe), "wind": sb.loads.wind(fe)}
    print(
        f"{'load':<11}{'controller':<11}{'peak open':>11}{'peak':>11}{'reduction':>10}"
        f"{'RMS open':>11}{'RMS':>11}{'reduction':>10}{'max |V|':>9}"
    )
    for lname, load in loads.items():
        t_final = min(args.t_final, float(load.t[-1]))
        opened = sb.simulate(plant, None, load, t_final, args.dt, noise=noise, v_max=V_MAX)
        for cname, (K, _) in controllers.items():
            closed = sb.simulate(plant, K, load, t_final, args.dt, noise=noise, v_max=V_MAX)
            print(
                f"{lname:<11}{cname:<11}{opened.peak():>11.3e}{closed.peak():>11.3e}"
                f"{sb.reduction(opened, closed, metric='peak'):>9.1f}%"
                f"{opened.rms():>11.3e}{closed.rms():>11.3e}"
                f"{sb.reduction(opened, closed, metric='rms'):>9.1f}%"
                f"{closed.peak(node=None, quantity='voltage'):>8.1f}V"
            )


if __name__ == "__main__":
    main()
