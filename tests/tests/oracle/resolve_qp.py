"""Re-solves the QPs of a planner dump (`tita run --dump-qp`) with quadprog, an independent
Goldfarb-Idnani implementation, as a user with another QP solver would.

usage: resolve_qp.py DUMP.jsonl    prints one JSON object per record, then a summary line

Each record is: minimize 1/2 x'Px + q'x  s.t.  A_eq x = b_eq,  l <= C x <= u (null: unbounded).
quadprog solves min 1/2 x'Gx - a'x s.t. M'x >= b with the first meq rows equalities.
"""
import json
import sys

import numpy as np
import quadprog


def solve(rec):
    p = np.array(rec["P"], dtype=float)
    q = np.array(rec["q"], dtype=float)
    rows, rhs = [], []
    for a, b in zip(rec["A_eq"], rec["b_eq"]):
        if not any(a):
            # A zero row (a free axis of the whole arm's orientation task): 0 = b says
            # nothing when b is 0 and is infeasible otherwise; quadprog takes neither.
            if b != 0.0:
                return None, "zero equality row with a non-zero right-hand side"
            continue
        rows.append(a)
        rhs.append(b)
    meq = len(rows)
    for c, lo, hi in zip(rec["C"], rec["l"], rec["u"]):
        if lo is not None:
            rows.append(c)
            rhs.append(lo)
        if hi is not None:
            rows.append([-v for v in c])
            rhs.append(-hi)
    m = np.array(rows, dtype=float).T
    b = np.array(rhs, dtype=float)
    try:
        x = quadprog.solve_qp(p, -q, m, b, meq)[0]
    except ValueError as e:
        return None, str(e)
    return x, None


def cost(rec, x):
    p = np.array(rec["P"], dtype=float)
    q = np.array(rec["q"], dtype=float)
    return 0.5 * x @ p @ x + q @ x


def main(path):
    worst_dx, worst_dcost, n = 0.0, 0.0, 0
    with open(path) as f:
        for line in f:
            rec = json.loads(line)
            x, err = solve(rec)
            out = {"cycle": rec["cycle"], "kind": rec["kind"], "status": rec["status"],
                   "solver": rec["solver"]}
            if x is None:
                out["oracle"] = "infeasible"
                out["oracle_message"] = err
            else:
                xd = np.array(rec["x"], dtype=float)
                out["oracle"] = "solved"
                out["max_abs_dx"] = float(np.max(np.abs(x - xd)))
                out["x_scale"] = float(max(1.0, np.max(np.abs(x))))
                c0, c1 = cost(rec, x), cost(rec, xd)
                out["cost_gap"] = float(abs(c1 - c0) / max(1.0, abs(c0)))
            print(json.dumps(out))
            n += 1
    print(json.dumps({"summary": {"records": n}}))


if __name__ == "__main__":
    main(sys.argv[1])
