"""What each partner detects that the ego does not: the novelty summary q_i of a candidate (``EnvCfg.observe_novelty``).

A partner's value to the ego is the vehicles it sees and the ego misses (and the false boxes it would add).
The paper's confidence features g_i summarise a candidate's map in its own frame and cannot tell the two
apart. Here each candidate's own single-agent detections (its head on its whole map, which it computes to
make its mask anyway) are moved into the ego's frame through its pose as the ego knows it, cropped to the
ego's grid (``boxmerge.detections_in_ego``) and matched to the ego's own detections by centre distance.
Per candidate, D_n = 4 entries:

- ``novel``: boxes of score >= ``CONFIDENT`` with no ego box within ``MATCH_M``, / 10;
- ``novel_score``: the summed scores of every unmatched box, / 10;
- ``shared``: boxes of score >= ``CONFIDENT`` that match an ego box, / 10;
- ``novel_peak``: the highest score of an unmatched box (0 if none).

A partner would send them in a few bytes (a late-fusion box list is a few hundred), as the g_i; the ego
needs them before it chooses, so they are taken at the slot's scans, like every other entry of the state.
"""

from __future__ import annotations

import torch

from agcp_mj.perception.detector import Detections

NOVELTY_FEATURES = ("novel", "novel_score", "shared", "novel_peak")
"""The D_n = 4 entries of a candidate's novelty summary q_i."""
MATCH_M = 2.0
"""A partner's box and an ego box whose centres lie within this distance (m) are the same vehicle."""
CONFIDENT = 0.3
"""Score from which a box counts in ``novel`` and ``shared``."""


def novelty_features(ego: Detections, partners: list[Detections], match_m: float = MATCH_M) -> torch.Tensor:
    """q [K, D_n] (``NOVELTY_FEATURES``) of the partners' detections ``partners`` (ego frame) against the ego's
    own ``ego``."""
    rows = []
    for det in partners:
        scores = det.scores.float()
        if len(det.boxes) and len(ego.boxes):
            gap = torch.cdist(det.boxes[:, :2].float(), ego.boxes[:, :2].float())  # [P, E] centre distances
            matched = (gap <= match_m).any(1)
        else:
            matched = torch.zeros(len(det.boxes), dtype=torch.bool)
        novel, confident = ~matched, scores >= CONFIDENT
        rows.append(
            torch.stack([
                (novel & confident).sum().float() / 10.0,
                scores[novel].sum() / 10.0,
                (matched & confident).sum().float() / 10.0,
                scores[novel].max() if novel.any() else scores.new_zeros(()),
            ])
        )  # fmt: skip
    if not rows:
        return torch.zeros(0, len(NOVELTY_FEATURES))
    return torch.stack(rows)
