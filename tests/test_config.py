"""Bad input gets one clear line naming the file and the dotted key."""

import subprocess
import sys
from pathlib import Path

import pytest

from mine_o3d.config import load_config
from mine_o3d.core.errors import ConfigError


def expect_error(write_cfg, data, pattern):
    p = write_cfg(data)
    with pytest.raises(ConfigError) as info:
        load_config(p)
    msg = str(info.value)
    assert str(p) in msg and "\n" not in msg
    assert pattern in msg, msg
    return msg


def test_bundled_trajectory_loads():
    cfg = load_config(Path(__file__).resolve().parents[1] / "trajectories" / "tunnel.yaml")
    assert {o.cls for o in cfg.objects} == {"pipe", "valve", "ladder", "induction_motor", "heat_exchanger",
                                            "centrifugal_pump", "transformer"}  # all six, and a class from assets/
    assert cfg.grid == (640, 480)


def test_unknown_key_names_the_dotted_path(tiny_dict, write_cfg):
    tiny_dict["objects"][2]["placement"] = {"sid": "left"}
    msg = expect_error(write_cfg, tiny_dict, "objects[2].placement.sid: unknown key")
    assert "side" in msg  # the allowed keys are listed


def test_wrong_enum_value(tiny_dict, write_cfg):
    tiny_dict["objects"][2]["placement"] = {"side": "up"}
    expect_error(write_cfg, tiny_dict, "objects[2].placement.side: input should be 'left', 'right' or 'either'; got "
                                       "'up'")


def test_wrong_type_and_out_of_range(tiny_dict, write_cfg):
    tiny_dict["camera"]["width"] = "wide"
    expect_error(write_cfg, tiny_dict, "camera.width: input should be a valid integer; got 'wide'")
    tiny_dict["camera"]["width"] = 96
    tiny_dict["camera"]["hfov_deg"] = 200
    expect_error(write_cfg, tiny_dict, "camera.hfov_deg: input should be less than or equal to 170")


def test_unknown_class(tiny_dict, write_cfg):
    tiny_dict["objects"][0]["class"] = "conveyor"
    expect_error(write_cfg, tiny_dict, "objects[0].class: unknown class 'conveyor'; use one of pipe")


def test_reversed_range(tiny_dict, write_cfg):
    tiny_dict["objects"][0]["size"] = {"diameter": [0.3, 0.1]}
    expect_error(write_cfg, tiny_dict, "objects[0].size.diameter: value error, range must be [min, max]")


def test_version_required_and_checked(tiny_dict, write_cfg):
    del tiny_dict["version"]
    expect_error(write_cfg, tiny_dict, "version: required key is missing")
    tiny_dict["version"] = 2
    expect_error(write_cfg, tiny_dict, "version: this mine_o3d reads version 1; got 2")


def test_depth_range_must_fit_uint16(tiny_dict, write_cfg):
    tiny_dict["camera"]["max_depth_m"] = 100
    expect_error(write_cfg, tiny_dict, "camera.max_depth_m: max_depth_m × depth_scale = 100000")


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "nope.yaml")
    p = tmp_path / "bad.yaml"
    p.write_text("version: 1\ncamera: [unclosed\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml:\d+:\d+: YAML syntax error"):
        load_config(p)


def test_yaml_cannot_run_code(tmp_path):
    p = tmp_path / "evil.yaml"
    p.write_text("version: 1\nseed: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(ConfigError, match="YAML syntax error"):
        load_config(p)


def test_cli_bad_config_exits_2_and_leaves_nothing(tiny_dict, write_cfg, tmp_path):
    tiny_dict["trajectory"]["speed"] = 3
    p = write_cfg(tiny_dict)
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "mine_o3d.walk", "--trajectory", str(p), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "trajectory.speed: unknown key" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()
    assert not [q for q in tmp_path.iterdir() if q.name.startswith(".out")]


def test_cli_walk_past_the_end_names_file_and_key(tmp_path):
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "mine_o3d.walk", "--trajectory", "trajectories/tunnel.yaml",
                        "--frames", "500", "--out", str(out), "--no-progress"], capture_output=True, text=True,
                       cwd=Path(__file__).resolve().parents[1])
    assert r.returncode == 2
    assert "trajectories/tunnel.yaml: trajectory.frames: 500 frames" in r.stderr and "use at most" in r.stderr
    assert not out.exists()


def test_the_readme_and_the_default_walk_say_how_many_classes_it_has():
    """The README's opening and the bundled walk's comment count the walk's equipment classes and name the ones it
    adds, so neither can drift from the file."""
    from mine_o3d.core.classes import BY_NAME, class_table

    root = Path(__file__).resolve().parents[1]
    walk = root / "trajectories" / "tunnel.yaml"
    things = class_table(load_config(walk)).thing_names
    added = [n for n in things if n not in BY_NAME]
    said = f"{['six', 'seven', 'eight'][len(things) - 6]} equipment classes"
    opening = (root / "README.md").read_text(encoding="utf-8").split("\n## ")[0]
    comment = " ".join(line.lstrip("# ") for line in walk.read_text(encoding="utf-8").splitlines()
                       if line.startswith("#"))
    assert said in " ".join(opening.split()) and said in " ".join(comment.split()), said
    assert added == ["transformer"] and all(f"`{n}`" in opening and n in comment for n in added)
