"""The paper's published numbers (Tables III-V), printed next to ours by ``agcp rl reproduce``.

Each entry is (AP, end-to-end latency in ms, Tchebycheff distance); Table IV gives no distance (None). The
paper names its compression points by tau (0.9818 high, 0.981 medium, 0.01 low); this testbed names them by
the mask ratio they give (0.98, 0.78, 0), since tau depends on the detector. The tables are written as in
the paper, one row per method, and read by ``_rows``.
"""

from __future__ import annotations

Row = tuple[float, float, float | None]


def _rows(text: str, columns: int) -> dict[str, list[float]]:
    """{method: its numbers} of a table written one row per line: the method's name (may hold spaces),
    then ``columns`` numbers; lines starting with ``#`` are headings."""
    rows = {}
    for line in text.strip().splitlines():
        words = line.split()
        if words[0].startswith("#"):
            continue
        rows[" ".join(words[:-columns])] = [float(w) for w in words[-columns:]]
    return rows


def _by_mask_ratio(text: str) -> dict[float, dict[str, Row]]:
    """A table of (AP, latency, Tchebycheff) at mask ratio 0.98, then the same at 0.78."""
    rows = _rows(text, 6)
    return {0.98: {k: tuple(v[:3]) for k, v in rows.items()}, 0.78: {k: tuple(v[3:]) for k, v in rows.items()}}


TABLE_III: dict[float, dict[str, Row]] = _by_mask_ratio(
    """
    #                   mask ratio 0.98          mask ratio 0.78
    #                   AP     L (ms)  T         AP     L (ms)  T
    hdqn                0.2941   39.96 0.4966   0.3952  102.38 0.5499
    himpala             0.2851   51.00 0.5272   0.3860   98.47 0.5585
    hsac                0.2909   22.10 0.5075   0.3925   50.57 0.5343
    hddpg               0.2895   27.07 0.5121   0.3707   69.75 0.5790
    htd3                0.2822   55.07 0.5373   0.3795   59.75 0.5609
    hppo-at             0.2985   40.68 0.4821   0.4067   90.09 0.5249
    hppo-gru            0.2962   31.75 0.4895   0.4038   86.52 0.5322
    hppo                0.2971   33.32 0.4866   0.4011   94.00 0.5378
    frequent-random     0.2764   58.13 0.5569   0.3476   80.41 0.6286
    infrequent-random   0.2761   62.41 0.5590   0.3451   91.18 0.6359
    full-coop           0.2613   69.43 0.6087   0.3704  112.47 0.5895
    no-coop             0.2909   22.10 0.5075   0.2914   22.10 0.7409
    all-random          0.2776   58.69 0.5529   0.3710   88.78 0.5949
    """
)

TABLE_IV: dict[str, Row] = {
    k: (v[0], v[1], None)
    for k, v in _rows(
        """
    weights 5:1           0.4067   90.09
    weights 3:1           0.4029   92.04
    weights 1:1           0.3593   68.80
    weights 1:3           0.2914   22.10
    weights 1:5           0.2914   22.10
    partners cav          0.2989   40.68
    partners cav rsu      0.3033   39.68
    partners cav uav      0.4038   91.47
    partners cav rsu uav  0.4047   91.01
    mask ratio 0          0.6710  235.32
    mask ratio 0.78       0.4067   90.09
    mask ratio 0.98       0.2985   40.68
        """,
        2,
    ).items()
}

TABLE_V: dict[float, dict[str, Row]] = _by_mask_ratio(
    """
    hppo-at             0.2985   40.68 0.4821   0.4067   90.09 0.5249
    hppo                0.2971   33.32 0.4866   0.4011   94.00 0.5378
    nofusion-at         0.2882   40.68 0.5169   0.3798   90.09 0.5727
    fix-frequency       0.2941   41.87 0.4969   0.4025   89.97 0.5338
    fix-all             0.2618   69.75 0.6067   0.3707  112.47 0.5889
    """
)
