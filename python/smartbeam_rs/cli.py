"""The ``smartbeam`` command line.

Subcommands
-----------
``reproduce``
    The paper end to end (see :mod:`smartbeam_rs.reproduce`).
``modes``
    Natural frequencies of the configured beam, with the analytical bare-beam values.
``design``
    Design the three controllers and print their certified closed-loop norms; with
    ``--out DIR`` run the whole pipeline for the configured beam (``--config FILE``) and
    write the same report as ``reproduce``.
``simulate``
    Simulate the open loop and each controller under the configured loads and
    print the free-end peak/RMS reductions and peak voltages.
``robustness``
    Design the controllers for the configured beam and analyse each under the parametric
    uncertainty of the ``[robustness]`` section (Monte Carlo, worst case, stability margin);
    write ``robustness.md``, ``robustness.json`` and the figures into ``--out DIR``.

Every subcommand accepts ``--config FILE`` (TOML overrides of the paper's case).
Errors in the input are reported in one line with exit status 2, failures of the
machine (a write error, memory exhausted) with status 1; Ctrl-C stops with exit status
130 and SIGTERM with 143, both leaving no partial output.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from .errors import InputError, NumericalError

#: Exit statuses of an interrupted run: 128 + the signal number, as a shell reports it.
EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143


#: Set when SIGTERM arrived (the KeyboardInterrupt it raises may be re-raised as a plain one).
_terminated = threading.Event()


def _on_sigterm(signum, frame):
    """SIGTERM raises KeyboardInterrupt, so that every Ctrl-C path (hifoo's early stop,
    the output folder's clean-up) handles it the same way."""
    _terminated.set()
    raise KeyboardInterrupt


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="smartbeam",
        description="Active vibration control of a piezoelectric smart cantilever beam.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, help_text: str) -> argparse.ArgumentParser:
        command = commands.add_parser(name, help=help_text, description=help_text)
        command.add_argument("--config", metavar="FILE", help="TOML file overriding the paper's case")
        command.add_argument("--quick", action="store_true", help="short run for a smoke test")
        return command

    reproduce = add("reproduce", "run the paper end to end and write figures, table and report")
    reproduce.add_argument("--out", metavar="DIR", default="reproduce-out", help="output folder")
    reproduce.add_argument("--force", action="store_true", help="replace a non-empty output folder")
    add("modes", "print the natural frequencies of the beam")
    design = add(
        "design",
        "design LQR + observer, full-order H∞ and fixed-order H∞ controllers; with --out, run the "
        "whole pipeline for the configured beam and write its report",
    )
    design.add_argument("--out", metavar="DIR", help="write the full report (figures, table, JSON) here")
    design.add_argument("--force", action="store_true", help="replace a non-empty output folder")
    add("simulate", "simulate the open and closed loops under the configured loads")
    robustness = add(
        "robustness",
        "design the controllers and analyse each under the configured parametric uncertainty "
        "(Monte Carlo, worst case, stability margin); write the report, its JSON and figures",
    )
    robustness.add_argument("--out", metavar="DIR", default="robustness-out", help="output folder")
    robustness.add_argument("--force", action="store_true", help="replace a non-empty output folder")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``smartbeam`` console script; returns the exit status."""
    args = _parser().parse_args(argv)
    from . import reproduce as pipeline
    from .config import load_config

    _terminated.clear()
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if in_main_thread else None
    try:
        config = load_config(args.config, quick=args.quick)
        if args.command == "reproduce":
            summary = pipeline.reproduce(args.out, config=config, force=args.force)
            print(summary["markdown"], end="")
            print(f"wrote {summary['out']}")
        elif args.command == "modes":
            print(pipeline.modes_table(config), end="")
        elif args.command == "design" and args.out is not None:
            title = f"smartbeam_rs — design report for {args.config or 'the paper beam'}"
            summary = pipeline.reproduce(args.out, config=config, force=args.force, title=title)
            print(summary["markdown"], end="")
            print(f"wrote {summary['out']}")
        elif args.command == "design":
            print(pipeline.design_table(config), end="")
        elif args.command == "robustness":
            title = f"smartbeam_rs — robustness report for {args.config or 'the paper beam'}"
            summary = pipeline.robustness_run(args.out, config=config, force=args.force, title=title)
            print(summary["markdown"], end="")
            print(f"wrote {summary['out']}")
        else:
            print(pipeline.simulation_table(config), end="")
    except (InputError, NumericalError) as exc:
        print(f"smartbeam {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print(
            f"smartbeam {args.command}: error: out of memory; shorten simulation.t_final, raise "
            "simulation.dt or use fewer beam.n_elements",
            file=sys.stderr,
        )
        return 1
    except OSError as exc:
        print(f"smartbeam {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        what = "terminated" if _terminated.is_set() else "interrupted"
        print(f"\nsmartbeam {args.command}: {what}; nothing was written", file=sys.stderr)
        return EXIT_TERMINATED if _terminated.is_set() else EXIT_INTERRUPTED
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)
    return 0


if __name__ == "__main__":
    sys.exit(main())
