"""`robotmover scene export`: the USD stage round-trips with the right prims, units and axis."""

from __future__ import annotations

import pytest

from robotmover.cli import main


def test_scene_export_round_trips(tmp_path):
    from pxr import Usd, UsdGeom, UsdPhysics

    from robotmover.usd import validate_stage

    out = tmp_path / "chair.usda"
    assert main(["scene", "export", "--object", "chair", "--out", str(out)]) == 0
    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(1.0)
    names = {p.GetName() for p in stage.Traverse()}
    for expected in ("body", "arm_link_wr1", "arm_link_fngr", "fl_lleg", "chair", "backrest", "ground"):
        assert expected in names, f"prim {expected} missing from the exported stage"
    bodies = [p for p in stage.Traverse() if p.HasAPI(UsdPhysics.RigidBodyAPI)]
    assert len(bodies) == 21  # 20 robot links + the chair
    assert validate_stage(stage) == []


def test_scene_export_takes_another_robot(tmp_path):
    from robotmover.scenes.robot import default_robot_path

    xml = default_robot_path().read_text().replace('body name="body"', 'body name="torso"')
    robot = tmp_path / "spot2.xml"
    robot.write_text(xml)
    out = tmp_path / "table.usdc"
    assert main(["scene", "export", "--object", "table", "--robot", str(robot), "--out", str(out)]) == 0
    from pxr import Usd

    assert Usd.Stage.Open(str(out)).GetPrimAtPath("/World/spot_arm/torso")


def test_scene_export_unknown_object_lists_the_known_ones(tmp_path, capsys):
    assert main(["scene", "export", "--object", "sofa", "--out", str(tmp_path / "x.usda")]) == 2
    err = capsys.readouterr().err
    assert "unknown object 'sofa'" in err and "trash_cart" in err
