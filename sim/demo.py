"""``uvdar-escape demo``: the main job on its embedded defaults.

Runs the default closed-loop scenario (``six-states-one-nocomm``: six MAVs with
states sharing, one of them sees the predator, no communication) and writes
metrics.json, log.parquet, report.md (beside the thesis' Table 5.4) and the plots.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sim.engine import Simulation
from sim.metrics import compute
from sim.report import report_markdown, write_outputs
from sim.scenario import load_sim_scenario

DEMO_SCENARIO = "six-states-one-nocomm"


@dataclass(frozen=True)
class DemoResult:
    """What the demo made, and the lines the command prints."""

    out_dir: Path
    report: Path
    lines: tuple[str, ...]


def run_demo(out_dir: Path, progress: bool = True) -> DemoResult:
    """Run the default scenario into ``out_dir``."""
    scenario = load_sim_scenario(DEMO_SCENARIO)
    result = Simulation(scenario).run(progress=progress)
    metrics = compute(result)
    files = write_outputs(result, metrics, out_dir)
    report = Path(out_dir) / "report.md"
    report.write_text(report_markdown(result, metrics, files))
    c = metrics["collisions"]
    lines = (
        f"scenario {scenario.name}: {scenario.spec.description}",
        f"t_s={metrics['t_s']} s, t_d={metrics['t_d']} s, t_e={metrics['t_e']} s, t_r={metrics['t_r']} s "
        "(thesis Table 5.4: 10.888, 10.918, 11.852, 0.934)",
        f"min distance to the predator {metrics['min_dist_predator']:.2f} m, between MAVs "
        f"{metrics['min_dist_agents']:.2f} m; collisions {c}",
        f"{metrics['duration']:.0f} s simulated in {metrics['wall_time']:.1f} s "
        f"({metrics['real_time_factor']:.0f}x real time)",
        f"report: {report}",
        f"files: {', '.join(str(f) for f in files)}",
    )
    return DemoResult(Path(out_dir), report, lines)
