"""Partners' pose errors: the ego warps their features with the poses it knows; seeded per world and slot."""

import dataclasses

import pytest
import torch

from agcp_mj.env.config import EnvCfg
from agcp_mj.env.live import LiveSource
from tests.env.conftest import ENV, SMALL_WORLD

NOISY = dataclasses.replace(ENV, pose_error_m=2.0, pose_error_deg=5.0)


def _slots(shipped, cfg: EnvCfg, num_envs: int, seed: int, slots: int = 2) -> list[list]:
    model, taus = shipped
    source = LiveSource(cfg, model, taus, num_envs=num_envs, seed=seed, world=SMALL_WORLD, chunk=8)
    out = []
    for n in range(slots):  # per slot and env: the ego's features and the partners' warped into its grid
        out.append([(source.slots[e].messages[-1].ego, source.slots[e].messages[-1].warped) for e in range(num_envs)])
        if n + 1 < slots:
            source.advance(torch.ones(num_envs, dtype=torch.bool))
    return out


def test_pose_errors_move_the_partners_features_and_are_the_same_in_every_batching(shipped):
    exact = _slots(shipped, ENV, 1, seed=4)
    noisy = _slots(shipped, NOISY, 1, seed=4)
    for (ego, warped), (noisy_ego, noisy_warped) in ((a[0], b[0]) for a, b in zip(exact, noisy, strict=True)):
        assert torch.equal(ego, noisy_ego)  # the ego's own features do not move
        assert not torch.equal(warped, noisy_warped)  # every slot, the partners' land elsewhere
        assert torch.isclose(warped.sum(), noisy_warped.sum(), rtol=0.2)  # moved, not lost (mostly)
    batch = _slots(shipped, NOISY, 2, seed=3)  # the worlds of seeds 3 and 4 together: the same errors
    assert all(torch.equal(a[1][1], b[0][1]) for a, b in zip(batch, noisy, strict=True))


def test_a_negative_pose_error_is_refused():
    with pytest.raises(ValueError, match=r"EnvCfg\.pose_error_m: must be >= 0"):
        EnvCfg(pose_error_m=-0.1)
