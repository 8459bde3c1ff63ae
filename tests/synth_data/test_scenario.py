"""Scenario files: built-ins load, bad files fail with one line naming the file and key."""

from __future__ import annotations

import pytest
import yaml

from synth_data.scenario import BUILTIN_DIR, builtin_scenarios, load_scenario


def test_builtins_load():
    assert {"hover-3", "forest-pass"} <= set(builtin_scenarios())
    sc = load_scenario("hover-3")
    assert len(sc.scene.targets) == 3 and sc.fps == 60.0 and len(sc.frame_times) == 600
    assert [c.name for c in sc.scene.rig] == ["left", "right"]
    assert sc.scene.rig.cameras[0].model.width == 752  # the real UVDAR calibration


def write(tmp_path, change):
    data = yaml.safe_load((BUILTIN_DIR / "hover-3.yaml").read_text())
    change(data)
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda d: d.update(colour="red"), "unknown key 'colour'"),
        (lambda d: d["targets"][0].update(speed=3), "unknown key 'targets.0.speed'"),
        (lambda d: d["sensor"].update(exposure=-0.001) if "sensor" in d else d.update(
            sensor={"exposure": -0.001}), "'sensor.exposure'"),
        (lambda d: d.pop("observer"), "missing key 'observer'"),
        (lambda d: d["targets"][0].update(target=27), "reserved active-mode"),
        (lambda d: d.update(codes="nope.txt"), "codes 'nope.txt'"),
        (lambda d: d["targets"][1]["trajectory"].update(static={"position": [0, 0, 0]}),
         "exactly one of"),
    ],
)
def test_bad_scenarios_name_file_and_key(tmp_path, change, match):
    path = write(tmp_path, change)
    with pytest.raises(ValueError, match=match) as info:
        load_scenario(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_empty_code_file_is_an_error(tmp_path):
    (tmp_path / "empty.txt").write_text("\n")
    path = write(tmp_path, lambda d: d.update(codes="empty.txt"))
    with pytest.raises(ValueError, match="empty code file"):
        load_scenario(path)


def test_unknown_name():
    with pytest.raises(ValueError, match="neither a built-in scenario"):
        load_scenario("no-such-scenario")


def test_invalid_yaml(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("name: [unclosed\n")
    with pytest.raises(ValueError, match="invalid YAML"):
        load_scenario(p)
