"""Training, resuming, checkpoints, export and evaluation of a tiny detector on a tiny simulated dataset."""

import json
import math

import pytest
import torch

from agcp_mj.bench.config import PerceptionBenchCfg
from agcp_mj.bench.perception import run_perception_bench
from agcp_mj.perception.config import BevGridCfg, DatasetCfg, PerceptionCfg, PerceptionEvalCfg, PerceptionTrainCfg
from agcp_mj.perception.dataset import generate_dataset
from agcp_mj.perception.evaluate import evaluate, footprint_fraction, report_table, tau_for_mask_ratio
from agcp_mj.perception.runtime import export_model, load_model
from agcp_mj.perception.samples import boxes_in_level_frame, episode_paths, load_frames, relative_poses
from agcp_mj.perception.training import train
from tests.perception.test_dataset import small_cfg

GRID = BevGridCfg(x_range_m=(-48.0, 48.0), y_range_m=(-8.0, 8.0), pillar_m=0.5)
TINY = PerceptionCfg(grid=GRID, channels=8, widths=(8, 16, 16), depth=1, up_channels=8, features=8, heads=2)


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    cfg = small_cfg(tmp_path_factory.mktemp("tiny"), episodes=2, slots_per_episode=6, frame_every=2, grid=GRID)
    generate_dataset(cfg)
    return cfg.out


def train_cfg(data, out, **overrides) -> PerceptionTrainCfg:
    base = {
        "data": data,
        "out": out,
        "model": TINY,
        "device": "cpu",
        "pretrain_steps": 12,
        "coop_steps": 8,
        "batch_frames": 2,
        "checkpoint_every": 5,
        "log_every": 5,
        "progress": False,
    }
    return PerceptionTrainCfg(**(base | overrides))


def test_level_frames_put_the_road_under_a_car_at_its_lidar_height(tiny_data):
    frame = load_frames(episode_paths(tiny_data)[:1], heights="sensor")[0]
    height = float(frame.poses[0, 2])  # the ego's LiDAR above the road (z = 0)
    pts = frame.points[0]
    ahead = pts[(pts[:, 0] > 5) & (pts[:, 0] < 15) & (pts[:, 1].abs() < 1.0)]
    assert len(ahead) > 20
    assert float(ahead[:, 2].median()) == pytest.approx(-height, abs=0.05)
    own = boxes_in_level_frame(frame.boxes, frame.poses[0])[frame.own_vehicle[0]]
    assert abs(float(own[0])) < 2.5 and abs(float(own[1])) < 0.1 and abs(float(own[6])) < 0.05


def test_relative_poses_and_cooperative_targets(tiny_data):
    ego = torch.tensor([10.0, 5.0, 1.6, math.pi / 2], dtype=torch.float64)
    other = torch.tensor([[10.0, 15.0, 1.6, math.pi]], dtype=torch.float64)
    # 10 m along the ego's heading (+y world), turned a quarter to the left
    assert relative_poses(ego, other)[0].tolist() == pytest.approx([10.0, 0.0, math.pi / 2])
    frame = load_frames(episode_paths(tiny_data)[:1])[0]
    everyone = list(range(len(frame.types)))
    gt = frame.coop_targets(0, everyone, GRID)
    alone = frame.coop_targets(0, [0], GRID)
    assert len(alone) <= len(gt) and len(gt) > 0
    # the ego's own box is never a target (its centre is the origin of its level frame, up to the mount)
    assert bool((gt[:, :2].norm(dim=1) > 2.5).all())
    assert len(frame.coop_targets(0, [], GRID)) == 0  # nobody hit anything


def test_a_tiny_training_run_lowers_the_loss_and_writes_its_outputs(tiny_data, tmp_path):
    cfg = train_cfg(tiny_data, tmp_path / "run", pretrain_steps=30, coop_steps=10, lr=3e-3)
    path = train(cfg)
    assert path.name == "model.pt" and (cfg.out / "last.pt").exists()
    log = [json.loads(line) for line in (cfg.out / "metrics.jsonl").read_text().splitlines()]
    pre = [r["loss"] for r in log if r["phase"] == "pretrain"]
    assert len(pre) == 6 and pre[-1] < 0.6 * pre[0]
    assert {r["phase"] for r in log} == {"pretrain", "coop"}
    assert json.loads((cfg.out / "config.json").read_text())["pretrain_steps"] == 30


def test_a_run_started_again_after_a_kill_before_its_first_checkpoint_logs_each_step_once(tiny_data, tmp_path):
    cfg = train_cfg(tiny_data, tmp_path / "run", pretrain_steps=5, coop_steps=0, log_every=1, checkpoint_every=50)
    cfg.out.mkdir()
    (cfg.out / "metrics.jsonl").write_text('{"step": 1, "loss": -1.0}\n{"step": 2, "loss": -1.0}\n')  # a killed run's
    train(cfg)
    steps = [json.loads(line)["step"] for line in (cfg.out / "metrics.jsonl").read_text().splitlines()]
    assert steps == [1, 2, 3, 4, 5]
    assert all(json.loads(line)["loss"] > 0 for line in (cfg.out / "metrics.jsonl").read_text().splitlines())


@pytest.mark.parametrize("extra", [{}, {"turn_deg": 180.0, "balance_types": True}], ids=["plain", "turned"])
def test_resuming_is_bit_identical_to_an_uninterrupted_run(tiny_data, tmp_path, extra):
    whole = load_model(train(train_cfg(tiny_data, tmp_path / "whole", **extra)))
    stopped = train(train_cfg(tiny_data, tmp_path / "parts", stop_at_step=14, **extra))
    assert stopped.name == "last.pt" and torch.load(stopped, weights_only=True)["step"] == 14
    with (tmp_path / "parts" / "metrics.jsonl").open("a") as log:  # logged after the checkpoint, then killed
        log.write('{"step": 15, "loss": 9.9}\n{"step": 2')
    parts = load_model(train(train_cfg(tiny_data, tmp_path / "parts", **extra)))
    for (name, a), b in zip(whole.state_dict().items(), parts.state_dict().values(), strict=True):
        assert torch.equal(a, b), name

    def steps(run: str) -> list[tuple[int, float]]:
        rows = [json.loads(x) for x in (tmp_path / run / "metrics.jsonl").read_text().splitlines()]
        return [(r["step"], r["loss"]) for r in rows]

    assert steps("parts") == steps("whole")  # no row twice, none from before the resume


def test_checkpoints_round_trip_and_export_halves_the_file(tiny_data, tmp_path):
    path = train(train_cfg(tiny_data, tmp_path / "run"))
    model, again = load_model(path), load_model(tmp_path / "run" / "last.pt")
    frame = load_frames(episode_paths(tiny_data)[:1])[0]
    with torch.no_grad():
        a = model.encode(frame.points, frame.types).head
        b = again.encode(frame.points, frame.types).head
    assert torch.equal(a, b)
    small = export_model(path, tmp_path / "small.pt")
    assert small.stat().st_size < 0.75 * path.stat().st_size
    with torch.no_grad():
        c = load_model(small).encode(frame.points, frame.types).head
    assert torch.allclose(a, c, atol=0.05 * float(a.abs().max()))
    bad = torch.load(small, weights_only=True) | {"version": 99}
    torch.save(bad, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="checkpoint version 99"):
        load_model(tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="another model config"):
        train(train_cfg(tiny_data, tmp_path / "run", model=PerceptionCfg(**{**TINY.__dict__, "features": 16})))


def test_evaluation_reports_ap_mask_ratios_and_timing(tiny_data, tmp_path):
    path = train(train_cfg(tiny_data, tmp_path / "run"))
    out = tmp_path / "eval.json"
    result = evaluate(
        PerceptionEvalCfg(model=path, data=tiny_data, out=out, device="cpu", timing_repeats=1, progress=False)
    )
    assert json.loads(out.read_text())["frames"] == result["frames"] == 6
    sets = result["partner_sets"]
    assert all(0.0 <= v <= 1.0 for ap in sets.values() for v in ap.values())
    assert sets["+RSU"] == sets["ego only"] == sets["+UAVs"]  # no RSU, no UAV in this scene: nobody joins
    rows = result["tau_sweep"]
    ratios = [r["mask_ratio"] for r in rows]
    assert ratios == sorted(ratios) and ratios[0] == 0.0
    bits = [r["payload_bits"] for r in rows]
    assert bits == sorted(bits, reverse=True)
    for target, tau in result["tau_for_mask_ratio"].items():  # no threshold of the sweep gets nearer
        achieved = next(r for r in rows if r["tau"] == tau)["mask_ratio"]
        assert all(abs(achieved - float(target)) <= abs(r["mask_ratio"] - float(target)) + 0.01 for r in rows)
    assert result["timing"]["encode_cav_ms"] > 0 and "| ego only |" in report_table(result)
    assert 0.0 < result["gt_footprint_fraction"] < 0.2 and "% of the grid" in report_table(result)
    timing = evaluate(PerceptionEvalCfg(model=path, data=tiny_data, device="cpu", timing_only=True, progress=False))
    assert set(timing) == {"model", "device", "timing"}
    single = evaluate(PerceptionEvalCfg(model=path, data=tiny_data, device="cpu", single_agent=True, progress=False))
    assert set(single["single_agent"]) == {"cav"} and single["single_agent"]["cav"]["gt"] > 0
    assert "| cav |" in report_table(single)


def test_a_model_with_ground_heights_trains_evaluates_and_keeps_its_setting(tiny_data, tmp_path):
    ground = PerceptionCfg(**{**TINY.__dict__, "heights": "ground"})
    cfg = train_cfg(tiny_data, tmp_path / "run", model=ground, pretrain_steps=30, coop_steps=4, lr=3e-3)
    path = train(cfg)
    log = [json.loads(line) for line in (cfg.out / "metrics.jsonl").read_text().splitlines()]
    pre = [r["loss"] for r in log if r["phase"] == "pretrain"]
    assert pre[-1] < 0.6 * pre[0]
    assert load_model(path).cfg.heights == load_model(export_model(path, tmp_path / "small.pt")).cfg.heights == "ground"
    sensor_cfg = PerceptionCfg(**{**TINY.__dict__, "heights": "sensor"})
    with pytest.raises(ValueError, match="trained with ground heights"):
        train(train_cfg(tiny_data, tmp_path / "coop", init=path, model=sensor_cfg, pretrain_steps=0, coop_steps=2))
    single = evaluate(PerceptionEvalCfg(model=path, data=tiny_data, device="cpu", single_agent=True, progress=False))
    sensor = load_frames(episode_paths(tiny_data), heights="sensor")
    assert single["single_agent"]["cav"]["gt"] == sum(len(f.single_targets(0, GRID)) + len(f.single_targets(1, GRID))
                                                      for f in sensor)  # fmt: skip


def test_the_perception_benchmark_times_every_agent_type_of_the_default_scene(tmp_path):
    out = tmp_path / "bench.json"
    result = run_perception_bench(PerceptionBenchCfg(arch=TINY, device="cpu", slots=1, repeats=1, out=out))
    assert set(result["points_per_agent"]) == {"cav", "uav", "rsu"}
    assert all(result["timing_ms"][f"encode_{t}_ms"] > 0 for t in ("cav", "uav", "rsu"))
    assert result["timing_ms"]["fuse_partners"] == 7 and json.loads(out.read_text())["timing_ms"]


def test_footprint_fraction_is_the_vehicles_share_of_the_grid_area():
    grid = BevGridCfg(x_range_m=(-5.0, 5.0), y_range_m=(-5.0, 5.0), pillar_m=0.5)  # 100 m2
    boxes = torch.tensor([[0.0, 0.0, 0.8, 4.0, 2.0, 1.5, 0.3], [3.0, -2.0, 0.8, 5.0, 2.0, 1.5, 1.0]])
    assert footprint_fraction(boxes, grid) == pytest.approx(18.0 / 100.0)  # yaw does not change an area
    assert footprint_fraction(boxes[:0], grid) == 0.0


def test_thresholds_for_wanted_mask_ratios():
    conf = torch.rand(10_000, generator=torch.Generator().manual_seed(0))
    for ratio in (0.25, 0.78, 0.98):
        tau = tau_for_mask_ratio(conf, ratio)
        assert float((conf <= tau).float().mean()) == pytest.approx(ratio, abs=1e-3)
    assert tau_for_mask_ratio(conf, 0.0) == 0.0
    tied = torch.cat([torch.full((700,), 0.01), torch.linspace(0.2, 0.9, 300)])  # 70 % of the cells alike
    assert tau_for_mask_ratio(tied, 0.6) == pytest.approx(0.01)  # 70 % is nearer to 60 % than 0 % is
    assert float((tied <= tau_for_mask_ratio(tied, 0.78)).float().mean()) == pytest.approx(0.78, abs=2e-3)


def test_bad_training_settings_name_the_field(tmp_path):
    with pytest.raises(ValueError, match=r"PerceptionTrainCfg\.batch_frames"):
        PerceptionTrainCfg(batch_frames=0)
    with pytest.raises(ValueError, match=r"PerceptionTrainCfg\.tau_max"):
        PerceptionTrainCfg(tau_max=1.5)
    with pytest.raises(FileNotFoundError, match="no episode_"):
        train(train_cfg(tmp_path / "nothing", tmp_path / "run"))


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_asking_for_cuda_without_it_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="CUDA is not available"):
        train(train_cfg(tmp_path, tmp_path / "run", device="cuda"))


SHIPPED_MODELS = [
    ("perception_attention", "attention", (352, 100), "sensor"),  # checkpoints from before the setting read as
    ("perception_max", "max", (352, 100), "sensor"),  # what they were trained with
    ("perception_mixed_axis_attention", "attention", (352, 100), "ground"),  # every preset, every heading
    ("perception_mixed_axis_max", "max", (352, 100), "ground"),
    # the paper's full config (GPU-trained); on the 2-core CPU 10 s and 6 s: in the slow run
    pytest.param("perception_full_attention", "attention", (704, 200), "ground", marks=pytest.mark.slow),
    pytest.param("perception_full_max", "max", (704, 200), "ground", marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("name", "fusion", "cells", "heights"), SHIPPED_MODELS)
def test_the_shipped_models_find_the_vehicles_of_an_unseen_live_frame(name, fusion, cells, heights, tmp_path):
    from agcp_mj.paths import asset_path
    from agcp_mj.perception.ap import match_frame
    from agcp_mj.perception.evaluate import fused_detections, partners_of

    path = asset_path("models", f"{name}.pt")
    assert path.stat().st_size <= 5e6  # the limit per shipped checkpoint
    model = load_model(path)
    assert model.cfg.fusion == fusion and model.cfg.features == 64 and (model.cfg.grid.nx, model.cfg.grid.ny) == cells
    assert model.cfg.heights == heights
    data = DatasetCfg(out=tmp_path, episodes=1, slots_per_episode=10, frame_every=10, seed=123_456, progress=False)
    frame = load_frames(generate_dataset(data), heights=model.cfg.heights)[0]  # a seed nobody trained on
    gt = frame.coop_targets(0, list(range(len(frame.types))), model.cfg.grid).float()
    with torch.no_grad():
        enc = model.encode(frame.points, frame.types)
        partners = partners_of(frame, ("cav", "rsu", "uav"))
        boxes, scores, msgs = fused_detections(model, frame, enc, partners, tau=0.1)  # >= 99 % of cells masked
    found = match_frame(boxes, scores, gt, 0.5)
    assert len(gt) >= 8 and float(found.sum()) >= 0.8 * len(gt)
    top = found[torch.argsort(scores, descending=True)[: len(gt)]]
    assert float(top.float().mean()) >= 0.8  # the |GT| best-scored detections are mostly right
    assert min(float(m.mask_ratio[0]) for m in msgs) > 0.95
