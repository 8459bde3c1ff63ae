"""``uvdar-escape demo``: the main job on its embedded defaults.

Runs the default closed-loop scenario (``four-uvdar-one-nocomm`` with render sensing:
four MAVs localise each other and the predator through rendered and decoded UV frames;
one of them sees the predator, and without communication the others turn Passive on its
active-mode LED code) and writes metrics.json, log.parquet, report.md (beside the
thesis' Table 5.8) and the plots.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sim.engine import Simulation
from sim.metrics import compute
from sim.report import report_markdown, write_outputs
from sim.scenario import load_sim_scenario, parse

DEMO_SCENARIO = "four-uvdar-one-nocomm"
DEMO_SENSING = "render"


@dataclass(frozen=True)
class DemoResult:
    """What the demo made, and the lines the command prints."""

    out_dir: Path
    report: Path
    lines: tuple[str, ...]


def run_demo(out_dir: Path, progress: bool = True) -> DemoResult:
    """Run the default scenario into ``out_dir``."""
    base = load_sim_scenario(DEMO_SCENARIO)
    data = base.spec.model_dump()
    data["sensing"] = DEMO_SENSING
    scenario = parse(data, base.source)
    result = Simulation(scenario).run(progress=progress)
    metrics = compute(result)
    files = write_outputs(result, metrics, out_dir)
    report = Path(out_dir) / "report.md"
    report.write_text(report_markdown(result, metrics, files))
    c = metrics["collisions"]
    lines = (
        f"scenario {scenario.name} with {DEMO_SENSING} sensing: {scenario.spec.description}",
        f"t_s={metrics['t_s']} s, t_d={metrics['t_d']} s, t_e={metrics['t_e']} s, t_r={metrics['t_r']} s "
        "(thesis Table 5.8: 38.180, 48.316, 49.248, 0.932)",
        f"min distance to the predator {metrics['min_dist_predator']:.2f} m, between MAVs "
        f"{metrics['min_dist_agents']:.2f} m; collisions {c}",
        f"{metrics['duration']:.0f} s simulated in {metrics['wall_time']:.1f} s "
        f"({metrics['real_time_factor']:.1f}x real time)",
        f"report: {report}",
        f"files: {', '.join(str(f) for f in files)}",
    )
    return DemoResult(Path(out_dir), report, lines)
