import pytest

from deltaloco.assets import robot_asset_path
from deltaloco.config import compose, group_options
from deltaloco.sim import JOINT_ORDER, RobotSpec


def _cfg():
    return dict(compose().robot)


def test_config_builds_a_valid_spec():
    assert "raibo_like" in group_options("robot")
    spec = RobotSpec.from_config(compose(["robot=raibo_like"]).robot)
    assert spec.asset_path == robot_asset_path("raibo_like")
    assert [n.rsplit("_", 1)[0] for n in spec.joint_names] == list(JOINT_ORDER)
    assert (spec.kp, spec.kd, spec.torque_limit, spec.action_scale) == (100.0, 1.0, 71.5, 0.1)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("joint_names", ["a", "b"], "joint_names"),
        ("q_nom", [0.0] * 11, "q_nom"),
        ("foot_geoms", ["x", "x", "y", "z"], "foot_geoms"),
        ("kp", 0.0, "kp"),
        ("asset", "/nonexistent/robot.xml", "does not exist"),
        ("asset", "/tmp/robot.obj", "MJCF"),
    ],
)
def test_bad_fields_raise(key, value, message):
    cfg = _cfg()
    cfg[key] = value
    with pytest.raises(ValueError, match=message):
        RobotSpec.from_config(cfg)


def test_unknown_bundled_asset_lists_valid_names():
    with pytest.raises(ValueError, match="raibo_like"):
        robot_asset_path("no_such_robot")
