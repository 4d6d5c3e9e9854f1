"""``pattern``: fill a gap with the movement of a donor marker (Vicon Nexus "Pattern fill", QTM
"Relational gap fill").

Definition: for a gap of point ``p`` over frames ``a..b-1``, observed at ``a-1`` and ``b``, and a
donor ``d`` seen on all of ``a-1..b``, the fill is the donor's trajectory plus an offset that moves
linearly from ``p - d`` at frame ``a-1`` to ``p - d`` at frame ``b``::

    p(t) = d(t) + o(a-1) + (o(b) - o(a-1)) * (t - (a-1)) / (b - (a-1)),   o = p - d

so the gap follows the donor's displacement (its shape) and meets both ends. A gap at the start
or end of the take has one anchor: the offset there is held constant.

Donors: option ``donors`` names point indices of the matrix (row // 3): a list of candidates for
every point, or a dict ``{target: donor or [candidates]}``. Among the candidates seen over the gap
and its anchors, the one whose distance to ``p`` varies least over the take (the one moving most
like ``p``) is used; without ``donors`` every point is a candidate. A gap that no candidate can
serve is left NaN (``info["n_unfilled"]`` counts its entries).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import register
from ._donors import Array, Gap, Rigidity, as_points, candidates, donor_table, gaps, ramp, to_matrix
from .result import CompletionResult, direct_result


def pattern_fill(pos: Array, gap: Gap, donor: int) -> Array:
    """The pattern fill of ``gap`` from ``donor`` (module docstring), ``(gap frames, 3)``."""
    d = pos[gap.start : gap.stop, donor]
    offsets = [pos[f, gap.point] - pos[f, donor] for f in gap.anchors]
    if len(offsets) == 1:
        return np.asarray(d + offsets[0], dtype=np.float64)
    w = ramp(gap)[:, None]
    return np.asarray(d + (1 - w) * offsets[0] + w * offsets[1], dtype=np.float64)


@register("pattern", options=["donors"])
def pattern(
    matrix: Array, mask: NDArray[np.bool_], *, donors: Any = None, **_: Any
) -> CompletionResult:
    """Pattern (relational) fill from a donor point; see the module docstring."""
    pos, seen = as_points(matrix, mask)
    table = donor_table(donors, pos.shape[1], "pattern")
    out = pos.copy()
    used: dict[str, int] = {}
    n_gaps = n_served = 0
    rigidity = Rigidity.shared(pos, seen)
    for gap in gaps(seen):
        n_gaps += 1
        pool = candidates(table, gap, seen)
        if not pool:
            continue
        best = pool[int(np.argmin(rigidity(gap.point, pool)))]
        out[gap.start : gap.stop, gap.point] = pattern_fill(pos, gap, best)
        used[f"{gap.point}:{gap.start}"] = best
        n_served += 1
    filled = np.where(mask, matrix, to_matrix(out))
    unfilled = int(np.isnan(filled).sum())
    return direct_result(
        filled,
        {"donors_used": used, "n_gaps": n_gaps, "n_unfilled": unfilled},
        f"pattern fill: {n_served} of {n_gaps} gaps from a donor"
        + (f"; {unfilled} entries left NaN (no donor seen over the gap)" if unfilled else ""),
        {"donors": donors},
    )
