"""pymdp (``pip install 'dpefe[bench]'``): its policy enumeration and sophisticated inference against ours on the
same model, the 11x11 stochastic maze (paper A, learned-shape B, C at the goal), one decision from a point belief.

pymdp's numpy API (``pymdp.legacy``, float64) is used; its ``G`` is the negative expected free energy, and at
``T = 1`` the line "agree" checks that ``-G`` equals our one-step EFE up to the constant pymdp's log-softmax of
``C`` adds.
"""

from __future__ import annotations

import numpy as np

from dpefe import caif_efe, paper_task, si_efe
from dpefe._src.maths import log_stable

from .common import ratio, seconds, table
from .planning import goal_preference, learned_shape


def peers(quick: bool) -> list[str]:
    try:
        from pymdp.legacy import control, utils
    except ImportError:
        return ["\n== pymdp: not installed (pip install 'dpefe[bench]' to compare with its planners)"]
    task = paper_task("maze-11x11", stochastic=True)
    S, U = task.num_states, task.num_actions
    A, B, C = task.likelihood(), learned_shape(task), goal_preference(S, task.goal)
    qs = np.eye(S)[0]
    objs = []
    for x in (A, B, log_stable(C), qs):
        o = utils.obj_array(1)
        o[0] = x
        objs.append(o)
    A_, B_, C_, qs_ = objs
    limit = 2.0 if quick else 20.0
    rows = []
    for T in range(1, 6 if quick else 8):
        policies = control.construct_policies([S], [U], T)

        def theirs(policies=policies):
            return control.update_posterior_policies_factorized(qs_, A_, B_, C_, [[0]], [[0]], policies, gamma=1.0)

        m_theirs = seconds(theirs, 1 if T > 4 else 3)
        m_ours = seconds(lambda T=T: caif_efe(A, B, C, qs, T), 1 if T > 4 else 3)
        note = ""
        if T == 1:
            _, G = theirs()
            ours = caif_efe(A, B, C, qs, 1).G
            shift = -G - ours
            note = f"agree to {np.ptp(shift):.1e}"
        rows.append(
            [
                "enumeration",
                T,
                f"{m_theirs.median * 1e3:,.2f}",
                f"{m_ours.median * 1e3:,.2f}",
                ratio(m_theirs.median, m_ours.median),
                note,
            ]
        )
        if m_theirs.median > limit:
            break
    one = control.construct_policies([S], [U], 1)
    for T in range(1, 4 if quick else 6):

        def theirs_si(T=T):
            return control.sophisticated_inference_search(
                qs_, one, A_, B_, C_, [[0]], [[0]], I=None, horizon=T,
                policy_prune_threshold=1 / 16, state_prune_threshold=1 / 16, prune_penalty=512, gamma=1.0,
            )  # fmt: skip

        m_theirs = seconds(theirs_si, 1 if T > 3 else 3)
        m_ours = seconds(lambda T=T: si_efe(A, B, C, qs, T), 1 if T > 3 else 3)
        rows.append(
            [
                "sophisticated",
                T,
                f"{m_theirs.median * 1e3:,.2f}",
                f"{m_ours.median * 1e3:,.2f}",
                ratio(m_theirs.median, m_ours.median),
                "",
            ]
        )
        if m_theirs.median > limit:
            break
    import importlib.metadata as md

    title = f"pymdp {md.version('inferactively-pymdp')} (numpy API) against dpefe, 11x11 maze, one decision, ms"
    return [table(title, ["planner", "T", "pymdp", "dpefe", "pymdp / dpefe", ""], rows)]
