import numpy as np
import pytest
import torch
from export_helpers import make_run
from matplotlib import image

from deltaloco.config import compose
from deltaloco.play import apply_overrides, play
from deltaloco.render import LegKinematics, VideoWriter, read_video

TINY = ["terrain.grid.stages=[1,10]", "terrain.resolution=0.05", "device=cpu"]


def test_play_writes_a_decodable_video_of_the_requested_length(tmp_path):
    run, _ = make_run(tmp_path, ["encoder=delta", *TINY])
    result = play(
        run, terrain_type="stairs", stage=10, seconds=0.2, fps=25, out=tmp_path / "v", overlay=True, width=320
    )
    count, fps, (h, w) = read_video(result.video)
    assert count == result.frames == 5
    assert fps == pytest.approx(25.0)
    assert w == 320 and h % 2 == 0 and h > 100
    sheet = image.imread(str(result.sheet))
    assert sheet.ndim == 3 and sheet.shape[0] > h // 2 and float(sheet.std()) > 0.01
    assert result.video.parent == tmp_path / "v" and result.video.stat().st_size > 1000


def test_leg_kinematics_reproduce_the_simulated_feet():
    from deltaloco.envs import make_env
    from deltaloco.sim import RobotSpec

    cfg = compose(TINY)
    env = make_env(cfg, "cpu", num_envs=2)
    torch.manual_seed(0)
    for _ in range(5):
        env.step(torch.randn(2, 12))
    robot = RobotSpec.from_config(cfg.robot)
    kin = LegKinematics(
        asset=robot.asset_path,
        base_body=robot.base_body,
        joint_names=robot.joint_names,
        foot_geoms=robot.foot_geoms,
    )
    points = kin.points(env.base_pos_w.numpy(), env.base_quat_w.numpy(), env.joint_pos.numpy())
    assert points.shape == (2, 4, 4, 3)
    np.testing.assert_allclose(points[:, :, 3], env.foot_pos_w.numpy(), atol=1e-4)
    # thigh and calf segments have the asset's 0.30 m length whatever the joint angles
    np.testing.assert_allclose(np.linalg.norm(points[:, :, 2] - points[:, :, 1], axis=-1), 0.30, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(points[:, :, 3] - points[:, :, 2], axis=-1), 0.30, atol=1e-6)


def test_video_writer_round_trip_pads_odd_sizes(tmp_path):
    path = tmp_path / "v.mp4"
    rng = np.random.default_rng(0)
    with VideoWriter(path, fps=10) as video:
        for _ in range(7):
            video.write(rng.integers(0, 255, (33, 45, 3), dtype=np.uint8))
    assert read_video(path) == (7, 10.0, (34, 46))
    with pytest.raises(ValueError, match="positive int"):
        VideoWriter(path, fps=0)


def test_overrides_and_bad_options(tmp_path):
    cfg = compose(TINY)
    out = apply_overrides(cfg, ["terrain.resolution=0.1", "terrain=fine"])
    assert float(cfg.terrain.resolution) == 0.05  # the input config is not mutated
    assert out.terrain.grid.columns.fine_stepping_stones > 0  # the group was swapped ...
    assert float(out.terrain.resolution) == 0.02  # ... after the earlier override, in order
    with pytest.raises(ValueError, match="no key"):
        apply_overrides(cfg, ["terrain.no_such_key=1"])
    with pytest.raises(ValueError, match="valid"):
        apply_overrides(cfg, ["terrain=nope"])
    run, _ = make_run(tmp_path, ["encoder=mlp", *TINY])
    with pytest.raises(ValueError, match="valid"):
        play(run, fps=30)
    with pytest.raises(ValueError, match="map"):
        play(run, overrides=["map.rows=20"], seconds=0.1)
