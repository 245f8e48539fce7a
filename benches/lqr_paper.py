"""LQR + reduced-order observer on the paper's beam (§6): vibration reduction vs the open loop.

For the paper's three inputs — constant (step), sinusoidal and wind loads — with the §5
sensor noise and the ±500 V actuator limit, prints the free-end peak and RMS displacement
with and without control, their reduction, and the peak voltage.

Run: ``python benches/lqr_paper.py [--t-final 0.2] [--dt 1e-5]``
"""

from __future__ import annotations

import argparse

import numpy as np

import smartbeam_rs as sb


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=0.2, help="simulated time (s)")
    parser.add_argument("--dt", type=float, default=1e-5, help="time step (s)")
    args = parser.parse_args()

    fe = sb.Beam.paper().assemble()
    plant = fe.plant()
    lq = sb.lqr_design(plant)
    obs = sb.reduced_order_observer(plant)
    controller = sb.observer_controller(lq, obs)
    open_loop = sb.Controller.static(np.zeros((plant.n_inputs, plant.n_outputs)), "open loop")
    print(f"LQR: residual {lq.residual:.1e}, slowest closed-loop pole "
          f"{lq.closed_loop_poles.real.max():.2f}/s; observer order {obs.order}, "
          f"placement error {obs.placement_error:.1e}")

    loads = {"constant": sb.loads.step(fe), "sinusoidal": sb.loads.sine(fe),
             "wind": sb.loads.wind(fe)}
    noise = sb.Noise.paper()
    header = (f"{'load':<11}{'peak open':>12}{'peak LQR':>12}{'reduction':>11}"
              f"{'RMS open':>12}{'RMS LQR':>12}{'reduction':>11}{'max |V|':>10}")
    print(header)
    for name, load in loads.items():
        t_final = min(args.t_final, float(load.t[-1]))
        runs = {
            key: sb.simulate(plant, K, load, t_final, args.dt, noise=noise, v_max=500.0)
            for key, K in (("open", open_loop), ("lqr", controller))
        }
        tip = {key: np.asarray(run.displacement)[:, -1] for key, run in runs.items()}
        peak = {key: np.abs(x).max() for key, x in tip.items()}
        rms = {key: np.sqrt(np.mean(x**2)) for key, x in tip.items()}
        volts = np.abs(np.asarray(runs["lqr"].voltage)).max()
        print(f"{name:<11}{peak['open']:>12.3e}{peak['lqr']:>12.3e}"
              f"{100 * (1 - peak['lqr'] / peak['open']):>10.1f}%"
              f"{rms['open']:>12.3e}{rms['lqr']:>12.3e}"
              f"{100 * (1 - rms['lqr'] / rms['open']):>10.1f}%{volts:>9.1f}V")


if __name__ == "__main__":
    main()
