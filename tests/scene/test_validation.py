"""Broken scenes and bad configs are rejected with errors that name the problem and the element."""

import re

import numpy as np
import pytest

from agcp_mj import SceneError, World, WorldCfg, read_scene
from agcp_mj.cli import main
from agcp_mj.paths import asset_path
from agcp_mj.scene.builder import load_agent_asset
from agcp_mj.scene.config import PhysicsCfg, QuadControlCfg, RsuCfg, TrafficCfg, UavCfg, VehicleControlCfg
from tests.scene.factory import scene_xml, world_cfg, write_scene

LANE = {"main": (np.array([[0.0, 0.0], [300.0, 0.0]]), "")}
ROAD = '<geom name="road:0" type="box" size="160 4 0.01" pos="150 0 0.01" contype="0" conaffinity="0"/>'


def broken(tmp_path, **kwargs) -> str:
    """The error message for a scene built from ``scene_xml(**kwargs)``."""
    path = write_scene(tmp_path, scene_xml(**({"lanes": LANE, "road": ROAD} | kwargs)))
    with pytest.raises(SceneError) as info:
        World.from_mjcf(path, world_cfg(path))
    return str(info.value)


def test_a_good_small_scene_passes(tmp_path):
    path = write_scene(tmp_path, scene_xml(LANE, road=ROAD))
    info = read_scene(path)
    assert [lane.name for lane in info.lanes] == ["main"]
    World.from_mjcf(path, world_cfg(path))


def test_scene_without_lanes(tmp_path):
    assert "no lane" in broken(tmp_path, lanes={})


def test_lane_merging_into_a_missing_lane(tmp_path):
    lanes = LANE | {"ramp": (np.array([[0.0, -3.0], [100.0, -3.0]]), "merge_into=nowhere")}
    assert re.search(r"lane 'ramp' merges into missing lane 'nowhere'", broken(tmp_path, lanes=lanes))


def test_lane_off_the_road(tmp_path):
    lanes = LANE | {"stray": (np.array([[0.0, 0.0], [0.0, 50.0]]), "")}
    message = broken(tmp_path, lanes=lanes)
    assert "lane 'stray' leaves the road at (x, y) = (0.0, 6.0) m" in message  # first 2 m sample past y = 4


def test_unknown_agent_type_on_a_mount(tmp_path):
    message = broken(tmp_path, body='<site name="mount:blimp:0" pos="10 10 0"/>')
    assert "site 'mount:blimp:0': unknown agent type 'blimp'" in message


def test_hand_built_agent_without_lidar_site(tmp_path):
    body = '<body name="agent:rsu:gantry" pos="50 6 0"><geom type="box" size="0.2 0.2 3" pos="0 0 3"/></body>'
    assert "body 'agent:rsu:gantry': missing LiDAR site 'agent:rsu:gantry/lidar'" in broken(tmp_path, body=body)


def test_vehicle_spawned_inside_a_building(tmp_path):
    body = '<geom name="building:0" type="box" size="40 6 10" pos="20 0 10" contype="1" conaffinity="0"/>'
    message = broken(tmp_path, body=body)
    assert "spawn overlap: 'ego/car' starts inside 'building:0'" in message


def test_rsu_mount_inside_a_building(tmp_path):
    body = (
        '<geom name="building:1" type="box" size="10 10 10" pos="100 30 10" contype="1" conaffinity="0"/>'
        '<site name="mount:rsu:0" pos="100 30 0"/>'
    )
    path = write_scene(tmp_path, scene_xml(LANE, road=ROAD, body=body))
    with pytest.raises(SceneError, match="RSU on 'mount:rsu:0' stands inside 'building:1'"):
        World.from_mjcf(path, world_cfg(path, rsu={"num_rsus": 1}))


def test_bad_lane_data_and_meta(tmp_path):
    assert "numeric 'lane:odd': needs an even number" in broken(
        tmp_path, lanes=LANE, custom='<numeric name="lane:odd" data="0 0 1"/>'
    )
    assert "bad entry 'speed=3'" in broken(tmp_path, lanes={"main": (LANE["main"][0], "speed=3")})


def test_not_mjcf_and_missing_file(tmp_path):
    path = tmp_path / "bad.xml"
    path.write_text("<mujoco><worldbody><geom type='nonsense'/></worldbody></mujoco>")
    with pytest.raises(SceneError, match="not a valid MJCF file"):
        read_scene(path)
    with pytest.raises(SceneError, match="no such scene file"):
        read_scene(tmp_path / "missing.xml")


def test_agent_asset_without_lidar_site(tmp_path):
    text = asset_path("mjcf", "car.xml").read_text().replace('<site name="lidar"', '<site name="roof"')
    path = tmp_path / "car.xml"
    path.write_text(text)
    with pytest.raises(SceneError, match="agent asset has no LiDAR site 'lidar'"):
        load_agent_asset(str(path), "car")


def test_config_needs_lanes_and_places_the_scene_has(tmp_path):
    path = write_scene(tmp_path, scene_xml(LANE, road=ROAD))
    with pytest.raises(ValueError, match=r"TrafficCfg.ego_lane: .* has no lane 'eb_1'"):
        World.from_mjcf(path, world_cfg(path, traffic={"ego_lane": "eb_1"}))
    with pytest.raises(ValueError, match=r"RsuCfg.num_rsus: .* has 0 RSU places, asked for 1"):
        World.from_mjcf(path, world_cfg(path, rsu={"num_rsus": 1}))
    with pytest.raises(ValueError, match=r"UavCfg.patrol_route: .* has no route 'patrol_0'"):
        World.from_mjcf(path, world_cfg(path, uav={"num_uavs": 1, "modes": ("patrol",)}))
    with pytest.raises(ValueError, match=r"TrafficCfg.num_background: could not place 500"):
        World.from_mjcf(path, world_cfg(path, traffic={"num_background": 500}))


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: TrafficCfg(num_cavs=0), "TrafficCfg.num_cavs"),
        (lambda: TrafficCfg(num_background=-3), "TrafficCfg.num_background"),
        (lambda: TrafficCfg(truck_fraction=1.5), "TrafficCfg.truck_fraction"),
        (lambda: TrafficCfg(car_speed_mps=(20.0, 10.0)), "TrafficCfg.car_speed_mps"),
        (lambda: UavCfg(num_uavs=-1), "UavCfg.num_uavs"),
        (lambda: UavCfg(modes=("blimp",)), "UavCfg.modes"),
        (lambda: UavCfg(escort_altitude_m=(2.0, 60.0)), "UavCfg.escort_altitude_m"),
        (lambda: RsuCfg(num_rsus=-1), "RsuCfg.num_rsus"),
        (lambda: RsuCfg(pole_height_m=12.0), "RsuCfg.pole_height_m"),
        (lambda: PhysicsCfg(timestep_s=0.01), "PhysicsCfg.timestep_s"),
        (lambda: PhysicsCfg(slot_s=0.2013), "PhysicsCfg.slot_s"),
        (lambda: VehicleControlCfg(idm_headway_s=0.0), "VehicleControlCfg.idm_headway_s"),
        (lambda: QuadControlCfg(max_tilt_rad=2.0), "QuadControlCfg.max_tilt_rad"),
        (lambda: WorldCfg(seed=-1), "WorldCfg.seed"),
    ],
)
def test_invalid_config_values_name_the_field(make, field):
    with pytest.raises(ValueError, match=re.escape(field)):
        make()


def test_validate_command(tmp_path, capsys):
    good = write_scene(tmp_path, scene_xml(LANE, road=ROAD), "good.xml")
    bad = write_scene(tmp_path, scene_xml({}, road=ROAD), "bad.xml")
    main(
        [
            "scene",
            "validate",
            str(good),
            "--world.traffic.ego-lane",
            "main",
            "--world.traffic.num-cavs",
            "1",
            "--world.traffic.num-background",
            "2",
            "--world.uav.num-uavs",
            "0",
            "--world.rsu.num-rsus",
            "0",
        ]
    )
    assert "OK: composed world with 3 vehicles" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_info:
        main(["scene", "validate", str(bad), "--no-build"])
    assert exit_info.value.code == 1
    assert "bad.xml: no lane" in capsys.readouterr().err
    main(["scene", "validate", str(asset_path("scenes", "expressway.xml"))])
    # a heightfield the LiDAR would have to scan: refused here, not by the first demo on it
    hill = '<geom name="hill" type="hfield" hfield="hill" pos="150 30 0" group="0"/>'
    xml = scene_xml(LANE, road=ROAD, body=hill).replace(
        "<worldbody>", '<asset><hfield name="hill" nrow="2" ncol="2" size="5 5 1 0.1"/></asset><worldbody>'
    )
    small = ["--world.traffic.ego-lane", "main", "--world.traffic.num-cavs", "1", "--world.traffic.num-background",
             "2", "--world.uav.num-uavs", "0", "--world.rsu.num-rsus", "0"]  # fmt: skip
    with pytest.raises(SystemExit) as exit_info:
        main(["scene", "validate", str(write_scene(tmp_path, xml, "hill.xml")), *small])
    assert exit_info.value.code == 1
    assert "heightfield geoms are not supported (geom 'hill')" in capsys.readouterr().err


def _junction_scene(tmp_path, lanes: dict, custom: str = "", body: str = ""):
    from tests.scene.factory import PLUS_ROADS

    return write_scene(tmp_path, scene_xml(lanes, road=PLUS_ROADS, custom=custom, body=body))


def _plus(**phases):
    from tests.scene.factory import plus_junction_lanes

    return plus_junction_lanes(phases={"e": 0, "w": 0, "n": 1, "s": 1} | phases)


def _with_meta(lanes: dict, name: str, meta: str) -> dict:
    return lanes | {name: (lanes[name][0], meta)}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda L: _with_meta(L, "in_e", "next=nowhere"), "lane 'in_e' continues into missing lane 'nowhere'"),
        (lambda L: _with_meta(L, "in_e", "next=out_w"), "lane 'in_e' continues into 'out_w', which starts"),
        (lambda L: _with_meta(L, "in_e", "next=j_e_s signal=j"), "signal='j' must be <junction>/<phase>"),
        (lambda L: _with_meta(L, "out_e", "signal=j/0"), "a signal's stop line must lead somewhere"),
        (lambda L: _with_meta(L, "in_e", "next=j_e_s merge_into=out_e"), "next= excludes closed=1 and merge_into="),
        (lambda L: _plus(n=2, s=2), "junction 'j': no lane has the signal of phase 1 (phases 0..2)"),
        (lambda L: _plus(n=0, s=0), "connectors 'j_e_s' and 'j_n_s' cross and get green together"),
    ],
)
def test_broken_junctions_are_named(tmp_path, change, message):
    path = _junction_scene(tmp_path, change(_plus()))
    with pytest.raises(SceneError) as info:
        read_scene(path)
    assert message in str(info.value)


def test_a_kinked_joint_is_refused(tmp_path):
    lanes = _plus()
    pts = lanes["j_e_s"][0]  # a straight connector; bent 45 degrees at its start:
    kinked = lanes | {"j_e_s": (np.array([pts[0], pts[0] + [5.0, 5.0], pts[-1]]), lanes["j_e_s"][1])}
    with pytest.raises(SceneError, match=r"lane 'in_e' continues into 'j_e_s' with a 4\d deg kink"):
        read_scene(_junction_scene(tmp_path, kinked))


def test_junction_text_without_signals_and_parking_off_road(tmp_path):
    with pytest.raises(SceneError, match="text 'junction:k' describes a junction no lane signals"):
        read_scene(_junction_scene(tmp_path, _plus(), custom='<text name="junction:k" data="offset_s=3"/>'))
    stray = '<numeric name="parking:p" data="30 30 60 30"/>'
    with pytest.raises(SceneError, match="parking row 'p' leaves the road at"):
        read_scene(_junction_scene(tmp_path, _plus(), custom=stray))


def test_parking_and_cav_settings_the_scene_cannot_meet(tmp_path):
    path = _junction_scene(tmp_path, _plus())
    with pytest.raises(ValueError, match=re.escape("TrafficCfg.num_parked: scene scene.xml has no parking row")):
        World.from_mjcf(path, world_cfg(path, traffic={"ego_lane": "in_e", "num_parked": 2}))
    with pytest.raises(ValueError, match=re.escape("TrafficCfg.ego_lane: scene scene.xml has no lane 'j_e_s' outside")):
        World.from_mjcf(path, world_cfg(path, traffic={"ego_lane": "j_e_s"}))
    with pytest.raises(ValueError, match=re.escape("TrafficCfg.cav_placement: must be one of window, network")):
        TrafficCfg(cav_placement="anywhere")
    with pytest.raises(ValueError, match=re.escape("TrafficCfg.cavs_on_ego_street: must be in [0, num_cavs - 1 = 4]")):
        TrafficCfg(cavs_on_ego_street=5)
    with pytest.raises(ValueError, match=re.escape("TrafficCfg.cavs_on_ego_street: needs cav_placement='network'")):
        TrafficCfg(cavs_on_ego_street=1)
    with pytest.raises(ValueError, match=re.escape("TrafficCfg.turn_weights: needs three weights > 0")):
        TrafficCfg(turn_weights=(1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match=re.escape("SignalCfg.offsets: must be one of scene, shifted, random")):
        from agcp_mj.scene.config import SignalCfg

        SignalCfg(offsets="later")
    with pytest.raises(ValueError, match=re.escape("WorldCfg.preset: unknown preset 'mars'")):
        WorldCfg(preset="mars")


def test_validate_summarizes_the_urban_scene(capsys):
    main(["scene", "validate", str(asset_path("scenes", "urban.xml")), "--no-build"])
    out = capsys.readouterr().out
    assert "160 lanes (" in out and "256 connectors through 16 junctions" in out
    assert "16 signalled junctions" in out and "16 RSU places" in out
