"""Parameter files: ``SwarmParams`` to and from YAML (the controller itself does no I/O).

A file may name a ``preset`` (a thesis table) and override any field of it:

```yaml
preset: gazebo-4-uvdar
escape: {k_e: 6.0}
r_b: 12.0
```
"""

from __future__ import annotations

from pathlib import Path

import yaml

from controller.params import SwarmParams
from synth_data.spec import read_mapping


def load_swarm_params(path: str | Path) -> SwarmParams:
    """Read a parameter YAML; raises ValueError naming the file and the bad key or value."""
    p = Path(path)
    data = read_mapping(p, "parameter file")
    data = dict(data)
    try:
        base = SwarmParams.preset(data.pop("preset")) if "preset" in data else None
        return SwarmParams.from_dict(data, base=base)
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None


def save_swarm_params(params: SwarmParams, path: str | Path) -> None:
    """Write every field of ``params`` to a YAML file that ``load_swarm_params`` reads back."""
    Path(path).write_text(yaml.safe_dump(params.to_dict(), sort_keys=False))
