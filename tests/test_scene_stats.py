"""Scene statistics: what the ego, the partners and the air see, counted on a scene with a known answer."""

import re

import numpy as np
import pytest

from agcp_mj import World
from agcp_mj.bench.config import ScenarioStatsCfg
from agcp_mj.lidar import WorldLidar
from agcp_mj.perception.config import BevGridCfg
from agcp_mj.scene_stats import frame_counts, part_is_current, summarize, world_digest
from tests.scene.factory import scene_xml, world_cfg, write_scene

ROADS = (
    '<geom name="road:main" type="box" size="160 4 0.01" pos="150 0 0.01" contype="0" conaffinity="0" group="2"/>'
    '<geom name="road:lot" type="box" size="20 3 0.01" pos="70 14 0.01" contype="0" conaffinity="0" group="2"/>'
)
WALL = '<geom name="building:wall" type="box" size="80 0.5 5" pos="80 8 5" contype="1" conaffinity="0"/>'


def test_cars_parked_behind_a_wall_are_hidden_from_the_ego_and_seen_from_the_air(tmp_path):
    """The ego drives along y = 0; a 10 m wall at y = 8 hides a parking row at y = 14 that a UAV patrols
    40 m above: both parked cars are in the ego's grid, hit only by the UAV."""
    lanes = {"main": (np.array([[0.0, 0.0], [300.0, 0.0]]), "speed_limit_mps=10")}
    custom = '<numeric name="parking:lot" data="55 14 85 14"/><numeric name="route:over" data="60 14 80 14"/>'
    path = write_scene(tmp_path, scene_xml(lanes, road=ROADS, body=WALL, custom=custom))
    cfg = world_cfg(
        path,
        traffic={"num_parked": 2, "parked_truck_fraction": 0.0, "cav_speed_mps": (1.0, 1.0)},
        uav={"num_uavs": 1, "modes": ("patrol",), "patrol_route": "over", "patrol_altitude_m": (40.0, 40.0)},
    )
    world = World.from_mjcf(path, cfg)
    world.step_slot()
    counts = frame_counts(world, WorldLidar(world), BevGridCfg())
    assert counts["in_grid"] == 2 and counts["coop_gt"] == 2
    assert counts["not_by_ego"] == 2 and counts["only_uav"] == 2 and counts["only_uav_or_rsu"] == 2
    assert counts["only_rsu"] == 0 and "links_los" not in counts  # no other CAV: no CAV-CAV link


def test_summary_pools_frames_per_seed_and_averages_seeds():
    def part(seed, not_by_ego, coop):
        frames = {"in_grid": [10.0, 10.0], "coop_gt": coop, "not_by_ego": not_by_ego, "only_uav_or_rsu": [0.0, 0.0],
                  "only_uav": [0.0, 0.0], "only_rsu": [0.0, 0.0]}  # fmt: skip
        return {"preset": "p", "seed": seed, "moving": 4, "parked": 0, "frames": frames, "step_s": [0.1, 0.3],
                "mean_speed_mps": [2.0, 4.0], "max_standing_s": 1.0, "red_crossings": 0, "warnings": {}}  # fmt: skip

    out = summarize([part(0, [1.0, 3.0], [4.0, 4.0]), part(1, [0.0, 0.0], [5.0, 5.0])])["p"]
    assert out["mean"]["share_not_by_ego"] == pytest.approx((0.5 + 0.0) / 2)  # 4 of 8 pooled, then 0 of 10
    assert out["mean"]["ms_per_slot"] == pytest.approx(200.0) and out["mean"]["ms_per_moving_vehicle_slot"] == 50.0
    assert out["std"]["share_not_by_ego"] == pytest.approx(0.25) and out["seeds"] == [0, 1]


def test_stats_config_refuses_unknown_presets():
    with pytest.raises(ValueError, match=re.escape("ScenarioStatsCfg.presets: unknown preset 'mars'")):
        ScenarioStatsCfg(presets=("mars",))


def test_a_rerun_redoes_parts_made_with_another_world_config(tmp_path):
    """Finished parts are skipped only while their preset still builds the same world."""
    part = tmp_path / "urban_seed0.json"
    assert not part_is_current(part, "urban", 0)
    part.write_text('{"world_digest": "0123456789abcdef"}')  # made before the preset changed
    assert not part_is_current(part, "urban", 0)
    part.write_text(f'{{"world_digest": "{world_digest("urban", 0)}"}}')
    assert part_is_current(part, "urban", 0)
    assert world_digest("urban", 0) != world_digest("urban", 1) != world_digest("expressway", 1)
