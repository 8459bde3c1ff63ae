"""The ``uvdar-escape`` command: one entry point that assembles the packages' commands
(``uvdar.cli``, ``synth_data.cli``, ``detector.cli``) with the simulation's (``sim``,
``demo``), one thin function per subcommand.

Errors in inputs (files, flags, configs) end the command with exit status 2 and
one line on stderr that names the file and what is wrong.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import NoReturn

from detector import cli as detector_cli
from synth_data import cli as synth_cli
from uvdar import cli as uvdar_cli

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_USAGE)


def _demo(args: argparse.Namespace) -> int:
    from sim.demo import run_demo

    result = run_demo(Path(args.out), progress=not args.quiet)
    for line in result.lines:
        print(line)
    return 0


def _detector_data(args: argparse.Namespace) -> int:
    from sim.datasets import generate_predator_dataset

    out = generate_predator_dataset(args.out, args.split, args.count, args.seed, args.workers, args.scheduler,
                                    progress=not args.quiet)
    print(f"wrote {args.count} {args.split} frames into {out} (images/, labels.csv, coco.json)")
    return 0


def _detector_sprites(args: argparse.Namespace) -> int:
    from synth_data.randomise import SpriteBank

    if args.count < 1:
        raise ValueError(f"--count must be at least 1, got {args.count}")
    path = SpriteBank.render(args.count, args.seed, progress=not args.quiet).save(args.out)
    print(f"wrote {args.count} drone sprites to {path}")
    return 0


def _composites(banks: list[Path], crop: int):
    """The sampler of crops composited from sprite banks that ``detector train --sprites`` uses."""
    from synth_data.randomise import CompositeSampler

    return CompositeSampler(banks, crop)


def _detector_verifier(args: argparse.Namespace) -> int:
    """``detector verifier``: the second stage, trained on windows of composites (and of a
    rendered dataset's frames) around the first stage's proposals."""
    from detector.infer import Detector
    from detector.train import CropSampler, MixedSampler
    from detector.verify import PROPOSALS, VerifierTrainConfig, train_verifier
    from synth_data.randomise import CompositeSampler

    if not 0 <= args.randomised <= 1:
        raise ValueError(f"--randomised must lie in [0, 1], got {args.randomised}")
    if args.data is None and args.randomised < 1:
        raise ValueError("without a dataset folder the windows come from composites alone: --randomised 1")
    crop = 384  # px: room around the largest drones for their windows
    composites = CompositeSampler(args.sprites, crop)
    sampler = composites
    if args.data is not None and args.randomised < 1:
        rendered = CropSampler(args.data, crop, p_object=0.85, scale=(0.85, 1.5))
        sampler = MixedSampler([rendered, composites], [1 - args.randomised, args.randomised])
        sampler.source = f"{args.data} and {composites.source}, {args.randomised:g} composited"
    first = Detector(args.weights, verifier=False, threads=args.threads, max_detections=PROPOSALS)
    cfg = VerifierTrainConfig(frames=args.frames, epochs=args.epochs, seed=args.seed, threads=args.threads)

    def proposer(images):
        return [(d.boxes, d.scores) for d in first.detect(images, threshold=cfg.proposal_threshold)]

    path = train_verifier(sampler, proposer, args.out, cfg, progress=not args.quiet, resume=not args.restart)
    print(f"wrote {path}")
    return 0


def _detector_calibrate(args: argparse.Namespace) -> int:
    import numpy as np

    from detector.evaluate import calibrate_threshold
    from synth_data.predator import FrameOptions, PredatorFrameRenderer
    from synth_data.randomise import ComposeOptions, SpriteBank, compose

    if args.weights is None and args.verifier is None:
        raise ValueError("give the weights to calibrate (--weights) or a verifier (--verifier)")
    bank = SpriteBank.load_all(args.sprites)
    options = ComposeOptions(p_empty=1.0)
    rendered = PredatorFrameRenderer(options=FrameOptions(p_empty=1.0))  # the training backgrounds

    def frames(count: int, width: int, height: int):
        """Every other frame composited, the others rendered as the training frames are."""
        rng = np.random.default_rng(args.seed)
        for k in range(count):
            yield compose(rng, bank, height, width, options)[0] if k % 2 == 0 else \
                rendered.render(args.seed, k).image

    threshold = calibrate_threshold(args.weights, frames, args.frames, args.per_frame,
                                    progress=not args.quiet, verifier=args.verifier)
    print(f"operating threshold {threshold:.3f} ({args.per_frame:g} false detections per frame on "
          f"{args.frames} frames without a drone) written to {args.verifier or args.weights}")
    return 0


def _sim_run(args: argparse.Namespace) -> int:
    from sim.engine import Simulation
    from sim.metrics import compute
    from sim.report import write_outputs
    from sim.scenario import load_sim_scenario

    if args.video_speed <= 0:
        raise ValueError(f"--video-speed must be positive, got {args.video_speed}")
    scenario = load_sim_scenario(args.scenario)
    if args.sensing is not None:
        from sim.scenario import parse

        data = scenario.spec.model_dump()
        data["sensing"] = args.sensing
        scenario = parse(data, scenario.source)
    result = Simulation(scenario, seed=args.seed).run(progress=not args.quiet)
    metrics = compute(result)
    files = write_outputs(result, metrics, args.out, with_plots=not args.no_plots)
    if args.video:
        from sim.video import write_video

        files.append(write_video(result, Path(args.out) / "run.mp4", speed=args.video_speed,
                                 progress=not args.quiet))
    c = metrics["collisions"]

    def f(key: str) -> str:
        value = metrics[key]
        return "-" if value is None else f"{value:.2f}"

    print(f"{scenario.name} seed {result.seed}: t_s={f('t_s')} t_d={f('t_d')} t_e={f('t_e')} "
          f"t_r={f('t_r')} s; min distance to predator {f('min_dist_predator')} m, between MAVs "
          f"{f('min_dist_agents')} m, to obstacles {f('min_dist_obstacles')} m; collisions "
          f"MAV-MAV {c['mav_mav']}, MAV-predator {c['mav_predator']}, MAV-obstacle {c['mav_obstacle']}; "
          f"{f('real_time_factor')}x real time")
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


def _sim_sweep(args: argparse.Namespace) -> int:
    from sim.sweep import load_sweep, run_sweep

    tasks = load_sweep(args.sweep)
    results = run_sweep(tasks, args.out, scheduler=args.scheduler, workers=args.workers,
                        progress=not args.quiet)
    print(f"{len(results)} runs in {args.out}/results.parquet; summary in {args.out}/summary.csv")
    return 0


def _sim_tune(args: argparse.Namespace) -> int:
    from sim.tune import load_tune, run_tune

    tune = load_tune(args.spec)
    prog = run_tune(tune, args.out, scheduler=args.scheduler, workers=args.workers, progress=not args.quiet)
    last = prog.iloc[-1]
    print(f"{int(last['generation'])} generations of {tune.spec.population} candidates; best cost "
          f"{last['best_so_far']:.3f}; best candidate in {args.out}/best.yaml, progress in "
          f"{args.out}/progress.csv and progress.png")
    return 0


def _sim_list(args: argparse.Namespace) -> int:
    from sim.scenario import builtin_scenarios, load_sim_scenario

    for name in builtin_scenarios():
        sc = load_sim_scenario(name)
        print(f"{name:26s} {sc.spec.description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``uvdar-escape`` and its subcommands."""
    parser = _Parser(prog="uvdar-escape",
                     description="UVDAR swarm perception and escape behaviour toolkit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    # Each package's commands live next to it; this is where they meet.
    synth_cli.add_commands(sub)
    uvdar_cli.add_commands(sub)

    p = sub.add_parser("sim", help="closed-loop simulations",
                       description="Closed-loop swarm simulations with a predator.")
    simsub = p.add_subparsers(dest="sim_command", required=True, parser_class=_Parser)
    q = simsub.add_parser("run", help="run a scenario", description="Run a simulation scenario and "
                          "write metrics.json, log.parquet and plots into --out.")
    q.add_argument("scenario", help="built-in scenario name (see 'sim list') or YAML file")
    q.add_argument("--out", required=True, type=Path, help="output folder")
    q.add_argument("--seed", type=int, default=None, help="seed (default: the scenario's)")
    q.add_argument("--sensing", choices=["states", "model", "render"], default=None,
                   help="sensing fidelity: states sharing, the statistical UVDAR model, or "
                        "rendered and decoded UV frames")
    q.add_argument("--no-plots", action="store_true", help="skip the plots")
    q.add_argument("--video", action="store_true", help="also write a top-down video, DIR/run.mp4")
    q.add_argument("--video-speed", type=float, default=1.0, help="video playback speed, x real time")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_sim_run)
    q = simsub.add_parser("sweep", help="scenarios x seeds x parameter grids on Dask",
                          description="Run a sweep file on a local Dask cluster (or --scheduler), "
                                      "resumably; results.parquet and summary.csv in --out.")
    q.add_argument("sweep", help="sweep YAML (scenarios, seeds, grid)")
    q.add_argument("--out", required=True, type=Path, help="output folder (reused to resume)")
    q.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    q.add_argument("--workers", type=int, default=2, help="local cluster workers")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_sim_sweep)
    q = simsub.add_parser("tune", help="CMA-ES over controller parameters on Dask",
                          description="Tune controller parameters with CMA-ES, each candidate flown "
                                      "over the file's scenarios and seeds on a local Dask cluster (or "
                                      "--scheduler), resumably; best.yaml, progress.csv and "
                                      "progress.png in --out.")
    q.add_argument("spec", help="tune YAML (scenarios, seeds, parameters with ranges, budget)")
    q.add_argument("--out", required=True, type=Path, help="output folder (reused to resume)")
    q.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    q.add_argument("--workers", type=int, default=2, help="local cluster workers")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_sim_tune)
    q = simsub.add_parser("list", help="list the built-in scenarios",
                          description="List the built-in simulation scenarios.")
    q.set_defaults(func=_sim_list)

    dsub = detector_cli.add_commands(sub)
    q = dsub.add_parser("data", help="render a dataset split on Dask",
                        description="Render RGB predator frames with labels "
                                    "(images/, labels.csv, coco.json).")
    q.add_argument("--split", choices=["train", "test", "heldout", "unseen"], default="train")
    q.add_argument("--count", type=int, required=True, help="number of frames")
    q.add_argument("--out", required=True, type=Path, help="output folder (reused to resume)")
    q.add_argument("--seed", type=int, default=None, help="seed (default: the split's)")
    q.add_argument("--workers", type=int, default=2, help="local cluster workers")
    q.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_detector_data)
    q = dsub.add_parser("sprites", help="render a bank of domain-randomised drone sprites",
                        description="Render drones with random materials, translucent rotor discs "
                                    "and random light (pyrender) into a sprite bank (.npz) for "
                                    "'detector train --sprites'.")
    q.add_argument("--count", type=int, required=True, help="number of sprites")
    q.add_argument("--seed", type=int, default=100)
    q.add_argument("--out", required=True, type=Path, help="output .npz")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_detector_sprites)
    q = dsub.choices["train"]
    q.add_argument("--sprites", nargs="+", default=None, type=Path,
                   help="sprite banks: train on crops composited from them (domain randomisation)")
    q.add_argument("--randomised", type=float, default=None,
                   help="share of composited crops (default: 1 without a dataset, 0 without sprites)")
    q.set_defaults(composites=_composites)
    q = dsub.add_parser("calibrate", help="choose the weights' operating threshold",
                        description="Run the weights on frames without a drone (half composited "
                                    "from the sprites, half rendered over the training backgrounds) "
                                    "and write into them the lowest threshold that keeps false "
                                    "detections at --per-frame per frame ('detect' uses it by "
                                    "default).")
    q.add_argument("--weights", default=None, type=Path,
                   help="first-stage weights (.pt; default the bundled ones), updated in place "
                        "without --verifier")
    q.add_argument("--verifier", default=None, type=Path,
                   help="a verifier (.pt): the two stages' threshold, written into it")
    q.add_argument("--sprites", nargs="+", required=True, type=Path, help="sprite banks")
    q.add_argument("--frames", type=int, default=400, help="empty 752x480 frames")
    q.add_argument("--per-frame", type=float, default=0.02, help="false detections per frame allowed")
    q.add_argument("--seed", type=int, default=9_000_001)
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_detector_calibrate)
    q = dsub.add_parser("verifier", help="train the second stage (resumable)",
                        description="Train the verifier: a classifier of windows around the first "
                                    "stage's proposals (and jittered drone boxes) in composites "
                                    "from the sprites and crops of a rendered dataset; windows "
                                    "cached and model checkpointed in --out, which resumes.")
    q.add_argument("data", nargs="?", default=None, type=Path,
                   help="rendered dataset folder (from 'detector data')")
    q.add_argument("--sprites", nargs="+", required=True, type=Path, help="sprite banks")
    q.add_argument("--out", required=True, type=Path, help="output folder (reused to resume)")
    q.add_argument("--weights", default=None, help="first-stage weights (.pt); default the bundled ones")
    q.add_argument("--randomised", type=float, default=0.5, help="share of composited images")
    q.add_argument("--frames", type=int, default=6000, help="images the windows are taken from")
    q.add_argument("--epochs", type=int, default=12)
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--threads", type=int, default=2, help="PyTorch threads")
    q.add_argument("--restart", action="store_true", help="ignore an existing checkpoint")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_detector_verifier)

    p = sub.add_parser("demo", help="the main job on its embedded defaults",
                       description="Run the default scenario (four-uvdar-one-nocomm with render "
                                   "sensing: four MAVs see each other through rendered and decoded "
                                   "UV frames, one sees the predator, no communication) and write "
                                   "metrics.json, report.md and the plots.")
    p.add_argument("--out", default="demo-out", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_demo)
    return parser


class _WarningLine(logging.Handler):
    """The library's warnings (e.g. a saturated frame) as one line on stderr each."""

    def __init__(self, command: str) -> None:
        super().__init__(logging.WARNING)
        self.command = command

    def emit(self, record: logging.LogRecord) -> None:
        sys.stderr.write(f"uvdar-escape {self.command}: warning: {record.getMessage()}\n")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``uvdar-escape`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    root = logging.getLogger("uvdar")
    handler = _WarningLine(args.command)
    root.addHandler(handler)
    try:
        return int(args.func(args))
    except ValueError as exc:
        sys.stderr.write(f"uvdar-escape {args.command}: error: {exc}\n")
        return EXIT_USAGE
    finally:
        root.removeHandler(handler)


if __name__ == "__main__":
    raise SystemExit(main())
