"""The ``uvdar-escape render-uv`` and ``scenarios`` commands: synthetic UV frames of a
rendering scenario and the built-in scenarios."""

from __future__ import annotations

import argparse
from pathlib import Path


def _render_uv(args: argparse.Namespace) -> int:
    from synth_data.io import render_dataset
    from synth_data.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    summary = render_dataset(scenario, args.out, seed=args.seed, fmt=args.format,
                             progress=not args.quiet)
    names = ", ".join(p.name for p in summary.files)
    print(f"rendered {summary.frames} frames x {len(summary.cameras)} cameras into "
          f"{summary.out_dir}: {names}")
    return 0


def _scenarios(args: argparse.Namespace) -> int:
    from synth_data.scenario import builtin_scenarios, load_scenario

    for name in builtin_scenarios():
        sc = load_scenario(name)
        print(f"{name:16s} {sc.duration:5.1f} s  {len(sc.scene.targets)} target(s)")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add this package's subcommands to the ``uvdar-escape`` parser (``sim.cli``)."""
    p = sub.add_parser("render-uv", help="render synthetic UV camera frames of a scenario",
                       description="Render lossless UV camera frames and truth.csv for a scenario.")
    p.add_argument("--scenario", required=True, help="built-in scenario name or YAML file")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--seed", type=int, default=None, help="noise seed (default: the scenario's)")
    p.add_argument("--format", choices=["mkv", "png"], default="mkv",
                   help="FFV1 video per camera (default) or a PNG folder per camera")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_render_uv)

    p = sub.add_parser("scenarios", help="list the built-in rendering scenarios",
                       description="List the built-in rendering scenarios.")
    p.set_defaults(func=_scenarios)
