"""agcp view: a short live episode recorded to .rrd and read back with rerun.chunk.RrdReader."""

import numpy as np
import pytest
import rerun as rr

from agcp_mj.viz.config import ViewCfg
from agcp_mj.viz.recorder import record_episode


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("view") / "episode.rrd"
    log: list = []
    record_episode(ViewCfg(out=out, slots=3, decimate=8), slot_log=log)
    return out, log


def _rows(store, entity: str, component: str) -> list:
    """The values of one component of one entity, in slot order."""
    rows = []
    for c in store.stream().filter(content=entity).to_chunks():
        batch = c.to_record_batch()
        if c.entity_path == entity and component in batch.schema.names:
            slots = batch.column("slot").to_pylist() if "slot" in batch.schema.names else [0] * batch.num_rows
            rows += zip(slots, batch.column(component).to_pylist(), strict=True)
    return [v for _, v in sorted(rows, key=lambda r: r[0])]


def test_the_recording_holds_every_view_per_slot(recording):
    from agcp_mj.scene import World
    from agcp_mj.scene.config import WorldCfg

    path, _ = recording
    reader = rr.chunk.RrdReader(str(path))
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1  # the default layout is stored
    store = reader.stream().collect()
    summary = store.summary()
    world = World.build(WorldCfg())
    agents = [a.name for a in world.agents()]
    assert "/world/scene rows=1 static=True" in summary  # the fixed boxes, once
    for a in agents:
        assert f"/world/points/{a} rows=3" in summary
    for a in agents[1:]:  # every partner's confidence map and mask
        assert f"/bev/{a}/confidence rows=3" in summary and f"/bev/{a}/mask rows=3" in summary
    for name in ("/world/vehicles", "/world/gt", "/world/detections", "/world/links", "/bev/fused", "/metrics/ap"):
        assert f"{name} rows=3" in summary, name
    assert len(_rows(store, "/log", "TextLog:text")) >= 1
    # a box per vehicle per slot, pure-yaw unit quaternions (xyzw)
    centers = _rows(store, "/world/vehicles", "Boxes3D:centers")
    assert [len(c) for c in centers] == [len(world.plan.vehicles)] * 3
    q = np.array(_rows(store, "/world/vehicles", "Boxes3D:quaternions")[0])
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0) and np.allclose(q[:, :2], 0.0)


def test_logged_metrics_equal_the_envs(recording):
    path, log = recording
    store = rr.chunk.RrdReader(str(path)).stream().collect()
    env_latency = [1e3 * float(e["latency_s"][0]) for e in log]
    env_ap = [float(e["ap"][0]) for e in log]
    logged = [v[0] for v in _rows(store, "/metrics/latency_ms/total", "Scalars:scalars")]
    assert logged == pytest.approx(env_latency) and len(logged) == 3
    assert [v[0] for v in _rows(store, "/metrics/ap", "Scalars:scalars")] == pytest.approx(env_ap)
    # one line per fused partner
    links = _rows(store, "/world/links", "LineStrips3D:strips")
    assert [len(x) for x in links] == [int(e["fused"][0].sum()) for e in log]


def test_a_trace_replay_records_agents_links_and_metrics(tmp_path):
    from agcp_mj.paths import asset_path

    log: list = []
    out = record_episode(ViewCfg(out=tmp_path / "trace.rrd", traces=asset_path("traces/attention"), slots=5),
                         slot_log=log)  # fmt: skip
    store = rr.chunk.RrdReader(str(out)).stream().collect()
    summary = store.summary()
    assert "/world/points" not in summary and "/bev" not in summary  # a trace holds no clouds or maps
    assert [len(c) for c in _rows(store, "/world/vehicles", "Boxes3D:centers")] == [5] * 5  # the 5 CAVs
    assert [len(c) for c in _rows(store, "/world/uavs", "Boxes3D:centers")] == [2] * 5
    logged = [v[0] for v in _rows(store, "/metrics/tchebycheff", "Scalars:scalars")]
    assert logged == pytest.approx([float(e["tchebycheff"][0]) for e in log]) and len(logged) == 5


def test_signal_lights_stand_over_the_stop_lines_and_change_with_the_phases(tmp_path):
    from agcp_mj import World
    from agcp_mj.scene.config import SignalCfg
    from agcp_mj.scene.junctions import GREEN, RED
    from agcp_mj.viz.recorder import signal_lights
    from tests.scene.factory import PLUS_ROADS, plus_junction_lanes, scene_xml, world_cfg, write_scene

    lanes = plus_junction_lanes(phases={"e": 0, "w": 0, "n": 1, "s": 1})
    path = write_scene(tmp_path, scene_xml(lanes, road=PLUS_ROADS))
    cfg = world_cfg(path, traffic={"ego_lane": "in_e"}, signals=SignalCfg(green_s=10.0, yellow_s=3.0, all_red_s=2.0))
    world = World.from_mjcf(path, cfg)
    pos, state = signal_lights(world)
    assert len(pos) == 4 and np.allclose(np.sort(np.abs(pos[:, :2]).max(1)), 20.0)  # 20 m from the centre
    east = [i for i, p in enumerate(pos) if p[0] < -19]  # the stop line of in_e
    north = [i for i, p in enumerate(pos) if p[1] < -19]  # of in_n (driving north)
    assert state[east[0]] == GREEN and state[north[0]] == RED
    for _ in range(80):  # 16 s: phase 1 is green
        world.step_slot()
    _, state = signal_lights(world)
    assert state[east[0]] == RED and state[north[0]] == GREEN
