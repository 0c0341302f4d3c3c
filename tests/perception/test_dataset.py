"""Dataset generation: files, contents against a live scan, resume, and bad files."""

import numpy as np
import pytest
import torch

from agcp_mj.lidar.config import LidarCfg
from agcp_mj.perception.config import BevGridCfg, DatasetCfg
from agcp_mj.perception.dataset import generate_dataset, load_episode
from tests.scene.factory import scene_xml, world_cfg, write_scene

LANES = {"main": (np.array([[0.0, 0.0], [600.0, 0.0]]), ""), "side": (np.array([[0.0, 3.5], [600.0, 3.5]]), "")}
ROAD = '<geom name="road:0" type="box" size="310 6 0.01" pos="300 2 0.01" contype="0" conaffinity="0"/>'


def small_cfg(tmp_path, **overrides) -> DatasetCfg:
    scene = write_scene(tmp_path, scene_xml(LANES, road=ROAD))
    world = world_cfg(
        scene, traffic={"num_cavs": 2, "num_background": 3, "cav_window_m": 40.0, "ego_start_s_m": (60.0, 60.0)}
    )
    return DatasetCfg(
        **(
            {
                "out": tmp_path / "data",
                "episodes": 2,
                "slots_per_episode": 4,
                "frame_every": 2,
                "world": world,
                "grid": BevGridCfg(x_range_m=(-60.0, 60.0), y_range_m=(-20.0, 20.0)),
                "lidar": LidarCfg(),
                "progress": False,
            }
            | overrides
        )
    )


def test_generate_and_read_back(tmp_path):
    cfg = small_cfg(tmp_path)
    paths = generate_dataset(cfg)
    assert [p.name for p in paths] == ["episode_000000.npz", "episode_000001.npz"]
    ep = load_episode(paths[0])
    assert ep.num_frames == 2 and ep.num_agents == 2
    pts = ep.points(1, 0)
    assert len(pts) > 1000 and np.abs(pts[:, :3]).max() < 200.0 and 0 <= pts[:, 3].min() <= pts[:, 3].max() <= 1
    assert ep.data["boxes"].shape == (2, 5, 7) and ep.data["hits"].shape == (2, 2, 5)
    hits = ep.data["hits"][1]
    coop = ep.data["coop_gt"][1]
    assert not coop[0]  # the ego is never its own ground truth
    ego = ep.data["poses"][1, 0]
    near = (np.abs(ep.data["boxes"][1, :, 0] - ego[0]) < 60.0) & (np.abs(ep.data["boxes"][1, :, 1] - ego[1]) < 20.0)
    assert np.array_equal(coop[1:], (hits.sum(0) > 0)[1:] & near[1:])  # lanes run along x: the ego yaw is 0
    assert coop.any()
    assert hits[0, 0] == 0  # the ego's LiDAR never sees the ego
    other = load_episode(paths[1])
    assert not np.array_equal(ep.data["boxes"], other.data["boxes"])  # another seed, another world


def test_points_match_a_scan_of_the_same_world_to_a_centimetre(tmp_path):
    from agcp_mj import World
    from agcp_mj.lidar import WorldLidar

    cfg = small_cfg(tmp_path, episodes=1, slots_per_episode=2, frame_every=2)
    ep = load_episode(generate_dataset(cfg)[0])
    world = World.build(cfg.world.replace(seed=cfg.seed))
    for _ in range(2):
        world.step_slot()
    scan = WorldLidar(world, cfg.lidar).scan()
    live = scan.points[0, 1][scan.valid[0, 1]].numpy()
    assert np.abs(ep.points(0, 1)[:, :3] - live[:, :3]).max() <= 0.0051  # rounding to cm, float32


def test_resume_skips_finished_episodes_and_refuses_another_config(tmp_path):
    cfg = small_cfg(tmp_path, episodes=1)
    first = generate_dataset(cfg)[0]
    stamp = first.stat().st_mtime_ns
    more = generate_dataset(small_cfg(tmp_path, episodes=2))
    assert more[0].stat().st_mtime_ns == stamp and more[1].exists()
    with pytest.raises(ValueError, match=r"other settings \(config\.frame_every\)"):
        generate_dataset(small_cfg(tmp_path, frame_every=1))
    # a folder that was moved is still the same recording: it can be extended where it is now
    (tmp_path / "data").rename(tmp_path / "moved")
    again = generate_dataset(small_cfg(tmp_path, episodes=3, out=tmp_path / "moved"))
    assert again[0].stat().st_mtime_ns == stamp and [p.name for p in again][-1] == "episode_000002.npz"


def test_bad_files_are_rejected(tmp_path):
    np.savez(tmp_path / "x.npz", version=np.array(1))
    with pytest.raises(ValueError, match="not an agcp-mj dataset episode"):
        load_episode(tmp_path / "x.npz")
    ep = load_episode(generate_dataset(small_cfg(tmp_path, episodes=1, slots_per_episode=2))[0])
    data = dict(ep.data, version=np.array(99))
    np.savez(tmp_path / "y.npz", **data)
    with pytest.raises(ValueError, match="dataset version 99"):
        load_episode(tmp_path / "y.npz")
    with pytest.raises(ValueError, match=r"DatasetCfg\.frame_every"):
        DatasetCfg(frame_every=0)
    with pytest.raises(ValueError, match=r"an episode of 4 slots records no frame at one every 5"):
        DatasetCfg(slots_per_episode=4, frame_every=5)


def test_ground_heights_put_the_road_at_zero_for_every_agent(tmp_path):
    """``heights="ground"``: a UAV 30-80 m up, an RSU on its pole and a CAV all see the road at z = 0 and
    carry box heights above the road; x, y and yaw are unchanged."""
    from agcp_mj.perception.config import PerceptionCfg
    from agcp_mj.perception.model import GROUND_Z_RANGE_M, CoopDetector
    from agcp_mj.perception.samples import load_frames

    data = DatasetCfg(out=tmp_path, episodes=1, slots_per_episode=5, frame_every=5, seed=7, progress=False)
    paths = generate_dataset(data)
    sensor, ground = load_frames(paths, heights="sensor")[0], load_frames(paths)[0]  # ground: the default
    assert {"cav", "rsu", "uav"} <= set(sensor.types)
    assert torch.all(ground.poses[:, 2] == 0.0)
    assert torch.equal(ground.poses[:, [0, 1, 3]], sensor.poses[:, [0, 1, 3]])
    for s, t in enumerate(sensor.types):
        height = float(sensor.poses[s, 2])  # the LiDAR above the road
        assert height > {"cav": 1.0, "rsu": 4.0, "uav": 25.0}[t]
        low = lambda z: float(torch.quantile(z, 0.02))  # noqa: E731  the road: nothing lies below it
        assert low(sensor.points[s][:, 2]) == pytest.approx(-height, abs=0.1)
        assert low(ground.points[s][:, 2]) == pytest.approx(0.0, abs=0.1)
        assert torch.allclose(ground.points[s][:, :2], sensor.points[s][:, :2])
        boxes = ground.single_targets(s, data.grid)
        assert len(boxes) and torch.allclose(boxes[:, 2], sensor.single_targets(s, data.grid)[:, 2] + height)
        assert torch.all((boxes[:, 2] > 0.3) & (boxes[:, 2] < 2.5))  # box centres half a vehicle above the road
    cfg = PerceptionCfg(grid=data.grid, channels=8, widths=(8,), up_channels=8, heads=2, heights="ground")
    model = CoopDetector(cfg)
    assert {g.z_range_m for g in model.grids.values()} == {GROUND_Z_RANGE_M}
    with pytest.raises(ValueError, match="heights"):
        PerceptionCfg(heights="sea level")
    with pytest.raises(ValueError, match="heights"):
        load_frames(paths, heights="sea level")
