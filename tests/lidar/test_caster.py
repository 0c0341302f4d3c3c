"""The Warp caster against MuJoCo's own ray casting, and the physical behaviour a user relies on."""

import mujoco
import numpy as np
import pytest
import torch
import warp as wp

from agcp_mj import World, WorldCfg
from agcp_mj.lidar import (
    BLOCKER_DYNAMIC,
    BLOCKER_NONE,
    BLOCKER_STATIC,
    LidarCaster,
    ScanPattern,
    WorldLidar,
    get_pattern,
)
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.lidar.reference import multiray_scan
from agcp_mj.paths import asset_path
from tests.lidar.scenes import TYPES, caster_on, random_scene

wp.config.quiet = True

TEST_PATTERN = ScanPattern(
    name="test",
    elevation_deg=tuple(np.linspace(-70.0, 70.0, 48)),
    azimuth_steps=360,
    min_range_m=0.0,
    max_range_m=150.0,
)
GROUPS = (0, 1, 2)


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    pos = rng.uniform([-25.0, -25.0, 0.5], [25.0, 25.0, 7.0], size=(n, 3))
    quat = rng.normal(size=(n, 4))
    return np.concatenate([pos, quat / np.linalg.norm(quat, axis=1, keepdims=True)], axis=1)


@pytest.mark.parametrize("accel", ["sectors", "bvh"])
@pytest.mark.parametrize("seed", [0, 1])
def test_matches_mj_multiray_on_random_scenes_with_every_geom_type(accel, seed):
    rng = np.random.default_rng(seed)
    model = mujoco.MjModel.from_xml_string(random_scene(rng))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert set(TYPES) <= {mujoco.mjtGeom(t).name[7:].lower() for t in model.geom_type}
    poses = random_poses(rng, 5)
    caster = LidarCaster(model, LidarCfg(accel=accel, geom_groups=GROUPS), [TEST_PATTERN] * 5)
    caster.update_from_data([data])
    scan = caster.scan(poses[None])
    same = hits = total = 0
    hit_types = set()
    for s, pose in enumerate(poses):
        dist, geom = multiray_scan(model, data, TEST_PATTERN, pose[:3], pose[3:], GROUPS)
        wd, wg = scan.dist[0, s].numpy(), scan.geom[0, s].numpy()
        agree = (wg == geom) & ((geom < 0) | (np.abs(wd - dist) < 1e-3))
        same += agree.sum()
        total += len(dist)
        hits += (geom >= 0).sum()
        hit_types |= {int(model.geom_type[g]) for g in np.unique(wg[wg >= 0])}
        assert np.array_equal(wg < 0, geom < 0), "a miss in one is a hit in the other"
    assert same / total >= 0.999
    assert hits / total > 0.3
    assert {mujoco.mjtGeom(t).name for t in hit_types} >= {f"mjGEOM_{t.upper()}" for t in TYPES}
    names = {model.geom(int(g)).name for g in np.unique(scan.geom.numpy()) if g >= 0}
    assert not names & {"hidden_group", "hidden_alpha"}  # group 3 and transparent geoms are not seen


def test_full_sector_lists_stay_exact():
    """Lists that hold only the 2 nearest candidates of 8 wide sectors drop most geoms; the rays whose best
    hit lies beyond a dropped candidate are finished through the BVH, so the scan still equals mj_multiRay."""
    rng = np.random.default_rng(5)
    model = mujoco.MjModel.from_xml_string(random_scene(rng))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    poses = random_poses(rng, 3)
    cfg = LidarCfg(geom_groups=GROUPS, azimuth_sectors=8, sector_capacity=2)
    caster = LidarCaster(model, cfg, [TEST_PATTERN] * 3)
    caster.update_from_data([data])
    scan = caster.scan(poses[None])
    assert caster.sector_overflow_fraction() > 0.5
    for s, pose in enumerate(poses):
        dist, geom = multiray_scan(model, data, TEST_PATTERN, pose[:3], pose[3:], GROUPS)
        wd, wg = scan.dist[0, s].numpy(), scan.geom[0, s].numpy()
        assert np.array_equal(wg < 0, geom < 0)
        assert ((wg == geom) & ((geom < 0) | (np.abs(wd - dist) < 1e-3))).mean() >= 0.999


@pytest.mark.parametrize("accel", ["sectors", "bvh"])
def test_ray_tiles_change_the_thread_order_not_the_results(accel):
    rng = np.random.default_rng(6)
    model = mujoco.MjModel.from_xml_string(random_scene(rng))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    poses = random_poses(rng, 2)[None]
    scans = []
    for tile in ((1, 1), (4, 8), (3, 40), (2, 16)):  # 48 x 360 rays: (2, 16) does not divide, row order
        caster = LidarCaster(model, LidarCfg(geom_groups=GROUPS, accel=accel, ray_tile=tile), [TEST_PATTERN] * 2)
        caster.update_from_data([data])
        scans.append({k: v.clone() for k, v in vars(caster.scan(poses)).items()})
    for other in scans[1:]:
        for key, value in scans[0].items():
            assert torch.equal(value, other[key]), key


def test_sensor_above_a_plane_reads_its_height():
    model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type="plane" size="0 0 1"/></worldbody></mujoco>')
    elevations = (-90.0, -60.0, -30.0, -10.0)
    pattern = ScanPattern(name="down", elevation_deg=elevations, azimuth_steps=8, min_range_m=0.0, max_range_m=100.0)
    caster = LidarCaster(model, LidarCfg(), [pattern])
    scan = caster.scan(np.array([[[3.0, -4.0, 2.0, 1.0, 0.0, 0.0, 0.0]]]))
    dist = scan.dist[0, 0].view(4, 8).numpy()
    expected = 2.0 / np.sin(np.radians(-np.array(elevations)))
    assert dist == pytest.approx(np.broadcast_to(expected[:, None], (4, 8)), abs=1e-5)
    assert scan.points[0, 0, :8, 2].numpy() == pytest.approx(-2.0, abs=1e-5)  # sensor frame: 2 m below
    intensity = scan.points[0, 0, :, 3].view(4, 8).numpy()
    assert np.all(np.diff(intensity[:, 0]) < 0)  # grazing returns are weaker than the one straight down


def test_world_frame_points_lie_on_the_surfaces():
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom type="plane" size="0 0 1"/>'
        '<geom type="box" size="1 1 1" pos="6 0 1"/></worldbody></mujoco>'
    )
    pattern = ScanPattern(name="p", elevation_deg=(-20.0, -5.0, 5.0), azimuth_steps=90, min_range_m=0.0)
    sensor = np.array([[[0.0, 0.0, 1.5, 1.0, 0.0, 0.0, 0.0]]])
    world = LidarCaster(model, LidarCfg(frame="world"), [pattern]).scan(sensor)
    pts, valid, geom = world.points[0, 0, :, :3].numpy(), world.valid[0, 0].numpy(), world.geom[0, 0].numpy()
    on_ground = valid & (geom == 0)
    on_box = valid & (geom == 1)
    assert on_ground.any() and on_box.any()
    assert np.abs(pts[on_ground, 2]).max() < 1e-4
    box_excess = np.abs(pts[on_box] - [6.0, 0.0, 1.0]).max(axis=1) - 1.0
    assert np.abs(box_excess).max() < 1e-4  # on the box surface


def test_a_car_never_sees_itself():
    world = World.build(WorldCfg(seed=0))
    agents = world.agents()
    cfg = LidarCfg()
    # no blind zone: the sensor's own roof and housing are within the presets' minimum range
    pattern = ScanPattern(name="no_min", elevation_deg=tuple(np.linspace(-89.0, 30.0, 32)), min_range_m=0.0)
    caster = LidarCaster(world.model, cfg, [pattern] * len(agents))
    caster.update_from_data([world.data])
    poses = np.array([[a.pose for a in agents]])
    roots = caster.root_of([a.body_id for a in agents])
    scan = caster.scan(poses, roots[None])
    body = scan.body[0].numpy()
    for s, agent in enumerate(agents):
        own = world.model.body_rootid[np.maximum(body[s], 0)] == roots[s]
        assert not np.any(own & (body[s] >= 0)), f"{agent.name} sees its own body"
    blind = LidarCaster(world.model, cfg, [pattern]).scan(poses[:, :1])
    own_hits = world.model.body_rootid[np.maximum(blind.body[0, 0].numpy(), 0)] == roots[0]
    assert own_hits.any()  # without the exclusion the ego's lidar would see its own car


def test_batched_worlds_get_their_own_answers():
    xml = (
        '<mujoco><worldbody><geom type="plane" size="0 0 1"/><body name="b" pos="5 0 1"><freejoint/>'
        '<geom type="box" size="1 1 1"/></body><geom type="cylinder" size="1 2" pos="-5 3 2"/>'
        "</worldbody></mujoco>"
    )
    model = mujoco.MjModel.from_xml_string(xml)
    datas = []
    for x in (4.0, 8.0, 12.0):
        d = mujoco.MjData(model)
        d.qpos[:3] = [x, 0.0, 1.0]
        mujoco.mj_forward(model, d)
        datas.append(d)
    pattern = ScanPattern(name="3", elevation_deg=(-30.0, 0.0, 30.0), azimuth_steps=360, min_range_m=0.0)
    caster = LidarCaster(model, LidarCfg(), [pattern], nworld=3)
    caster.update_from_data(datas)
    poses = np.tile(np.array([0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0]), (3, 1, 1))
    scan = caster.scan(poses)
    for b, d in enumerate(datas):
        dist, geom = multiray_scan(model, d, pattern, poses[b, 0, :3], poses[b, 0, 3:], GROUPS)
        assert np.array_equal(scan.geom[b, 0].numpy(), geom)
        assert np.abs(scan.dist[b, 0].numpy() - dist).max() < 1e-3
    forward = scan.dist[:, 0, 360 + 90].numpy()  # horizontal channel, azimuth -90: towards -y, nothing changed
    ahead = scan.dist[:, 0, 360 + 180].numpy()  # azimuth 0: towards the box
    assert ahead == pytest.approx([3.0, 7.0, 11.0], abs=1e-4)
    assert np.ptp(forward) == 0  # behind the sensor nothing changed


def test_noise_and_dropout_are_seeded():
    model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type="plane" size="0 0 1"/></worldbody></mujoco>')
    pattern = ScanPattern(name="d", elevation_deg=(-90.0,), azimuth_steps=20000, min_range_m=0.0)
    cfg = LidarCfg(range_noise_std_m=0.05, dropout_prob=0.1)
    pose = np.array([[[0.0, 0.0, 10.0, 1.0, 0.0, 0.0, 0.0]]])
    a = LidarCaster(model, cfg, [pattern], seed=7)
    first = a.scan(pose).dist.clone()
    second = a.scan(pose).dist.clone()
    again = LidarCaster(model, cfg, [pattern], seed=7).scan(pose).dist.clone()
    assert torch.equal(first, again)  # same seed, same first scan
    assert not torch.equal(first, second)  # each scan draws fresh noise
    valid = first[first >= 0]
    assert 1 - len(valid) / first.numel() == pytest.approx(0.1, abs=0.01)
    assert float(valid.mean()) == pytest.approx(10.0, abs=0.005)
    assert float(valid.std()) == pytest.approx(0.05, rel=0.05)


def test_outputs_are_zero_copy_views_reused_between_scans():
    model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type="plane" size="0 0 1"/></worldbody></mujoco>')
    caster = LidarCaster(model, LidarCfg(), ["vlp32", "uav_down32"])
    pose = np.array([[[0, 0, 2.0, 1, 0, 0, 0], [0, 0, 50.0, 0, 1, 0, 0]]])  # the second looks down
    a = caster.scan(pose)
    ptr = a.points.data_ptr()
    b = caster.scan(pose)
    assert b.points.data_ptr() == ptr and a.points.shape == (1, 2, 32 * 1024, 4)
    assert b.valid[0, 1].all()  # pointing down from 50 m, every ray of the UAV pattern meets the ground
    assert float(b.dist[0, 1].max()) < 50.0 / np.sin(np.radians(30.0)) + 1e-3


def test_segment_queries_classify_blockers():
    xml = f"""<mujoco><include file="{asset_path("mjcf", "materials.xml")}"/><worldbody>
      <geom name="ground" type="plane" size="0 0 1"/>
      <geom name="building" type="box" size="5 5 10" pos="0 20 10"/>
      <body name="truck" pos="0 -20 2"><freejoint/><geom type="box" size="4 1.25 2"/></body>
      <body name="car_a" pos="-30 0 1"><freejoint/><geom type="box" size="2 1 0.7"/></body>
      <body name="car_b" pos="30 0 1"><freejoint/><geom type="box" size="2 1 0.7"/></body>
    </worldbody></mujoco>"""
    model, _, caster = caster_on(xml)
    a, b = model.body("car_a").id, model.body("car_b").id
    start = np.array([[[-30.0, 20.0, 1.5], [-30.0, -20.0, 1.5], [-30.0, 0.0, 1.5]]])
    end = np.array([[[30.0, 20.0, 1.5], [30.0, -20.0, 1.5], [30.0, 0.0, 1.5]]])
    hits = caster.segment_hits(start, end, np.array([[[a, b]] * 3]))
    assert hits.blocker[0].tolist() == [BLOCKER_STATIC, BLOCKER_DYNAMIC, BLOCKER_NONE]
    assert hits.dist[0, :2].numpy() == pytest.approx([25.0, 26.0], abs=1e-4)
    assert model.body(int(hits.body[0, 1])).name == "truck"
    # without excluding the end points' own cars, the clear link would be "blocked" by car_b
    assert caster.segment_hits(start, end).blocker[0, 2] == BLOCKER_DYNAMIC


def test_bad_inputs_are_rejected():
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom type="plane" size="0 0 1"/><geom type="box" size="1 1 1"/></worldbody></mujoco>'
    )
    caster = LidarCaster(model, LidarCfg(), ["vlp32"])
    with pytest.raises(ValueError, match=r"poses must be \[1, 1, 7\]"):
        caster.scan(np.zeros((1, 2, 7)))
    with pytest.raises(ValueError, match="unknown scan pattern 'vlp33'"):
        LidarCaster(model, LidarCfg(), ["vlp33"])
    with pytest.raises(ValueError, match=r"LidarCfg\.accel"):
        LidarCfg(accel="octree")
    with pytest.raises(ValueError, match=r"ScanPattern\.elevation_deg"):
        ScanPattern(name="x", elevation_deg=(100.0,))


@pytest.mark.gpu
def test_cuda_scan_matches_mj_multiray():
    """The same check as on the CPU, on a CUDA device, against MuJoCo's C ray casting (the GPU machine's Warp
    has no CPU compiler, so the reference is mj_multiRay, not a Warp CPU scan)."""
    if not wp.is_cuda_available():
        pytest.skip("no CUDA device")
    rng = np.random.default_rng(3)
    model = mujoco.MjModel.from_xml_string(random_scene(rng))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    poses = random_poses(rng, 4)
    for accel in ("sectors", "bvh"):
        caster = LidarCaster(model, LidarCfg(device="cuda:0", accel=accel, geom_groups=GROUPS), [TEST_PATTERN] * 4)
        caster.update_from_data([data])
        scan = caster.scan(poses[None])
        same = total = 0
        for s, pose in enumerate(poses):
            dist, geom = multiray_scan(model, data, TEST_PATTERN, pose[:3], pose[3:], GROUPS)
            wd, wg = scan.dist[0, s].cpu().numpy(), scan.geom[0, s].cpu().numpy()
            same += ((wg == geom) & ((geom < 0) | (np.abs(wd - dist) < 1e-3))).sum()
            total += len(dist)
            assert np.array_equal(wg < 0, geom < 0)
        assert same / total >= 0.999


def test_world_lidar_scans_every_agent_of_the_default_world():
    world = World.build(WorldCfg(seed=1))
    lidar = WorldLidar(world)
    first = lidar.scan().points[0, :, :, :3].clone()
    for _ in range(5):
        world.step_slot()
    scan = lidar.scan()
    assert scan.points.shape == (1, 8, 32 * 1024, 4)
    types = [a.type for a in lidar.agents]
    valid = scan.valid[0].float().mean(dim=1)
    assert all(valid[i] > 0.99 for i, t in enumerate(types) if t == "uav")  # looking down at the ground
    assert all(valid[i] > 0.6 for i, t in enumerate(types) if t != "uav")  # upper beams see the sky
    moved = (scan.points[0, :, :, :3] - first).abs().amax(dim=(1, 2))
    assert all(moved[i] > 0.5 for i, t in enumerate(types) if t != "rsu")  # moving agents see a new scene
    hit_bodies = {world.model.body(int(b)).name for b in scan.body[0, 0].unique() if b >= 0}
    assert any(name.startswith(("cav_", "bg_")) for name in hit_bodies)  # the ego sees other vehicles


def test_patterns_from_a_table_or_a_field_of_view():
    p = ScanPattern.from_fov("fov", 16, (-15.0, 15.0), azimuth_steps=900)
    assert p.num_rays == 16 * 900 and p.elevation_deg[0] == -15.0 and p.elevation_deg[-1] == 15.0
    d = p.directions()
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    assert np.degrees(np.arcsin(d[:, 2])).min() == pytest.approx(-15.0)
    vlp = get_pattern("vlp32")
    assert vlp.channels == 32 and min(vlp.elevation_deg) == -25.0 and max(vlp.elevation_deg) == 15.0


def test_static_only_segment_query_sees_the_building_behind_a_truck():
    xml = """<mujoco><worldbody><geom name="ground" type="plane" size="0 0 1"/>
      <body name="truck" pos="-10 0 2"><freejoint/><geom type="box" size="1.25 4 2"/></body>
      <geom name="building" type="box" size="5 5 10" pos="10 0 10"/>
    </worldbody></mujoco>"""
    _, _, caster = caster_on(xml)
    start, end = np.array([[[-30.0, 0.0, 1.5]]]), np.array([[[30.0, 0.0, 1.5]]])
    assert caster.segment_hits(start, end).blocker[0, 0] == BLOCKER_DYNAMIC  # the truck is first
    behind = caster.segment_hits(start, end, static_only=True)
    assert behind.blocker[0, 0] == BLOCKER_STATIC and float(behind.dist[0, 0]) == pytest.approx(35.0, abs=1e-4)
