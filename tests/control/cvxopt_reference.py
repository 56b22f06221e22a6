#!/usr/bin/python3
"""Independent reference for the QP solver's tests: solves every QP of a folder (the `dynfly qp`
JSON format, docs/control.md) with cvxopt.solvers.qp at tolerances of 1e-9 (tighter ones
make cvxopt stop early on some LPs).

usage: cvxopt_reference.py QP_DIR OUT_JSON

cvxopt's form is min 1/2 x'Px + q'x s.t. Gx <= h, Ax = b (solvers.lp when P = 0): rows with l = u
become equalities, every finite bound of the other rows one inequality (a'x <= u, -a'x <= -l),
loose rows drop.
OUT_JSON maps each file name to {"status", "objective", "x", "gap", "primal_infeasibility",
"dual_infeasibility"}: cvxopt stops with "unknown" when it cannot improve further, often with a
gap of 1e-8 already; the test judges the accuracy from the last three.
"""
import json
import os
import sys

import cvxopt
import cvxopt.solvers


def bound(v, default):
    return default if v is None or abs(v) >= 1e20 else float(v)


def rows_of(value, rows, cols):
    if rows == 0:
        return []
    if value and isinstance(value[0], list):
        return [[float(c) for c in r] for r in value]
    return [[float(value[r * cols + c]) for c in range(cols)] for r in range(rows)]


def solve(problem):
    n, m = problem["n"], problem["m"]
    P = rows_of(problem["P"], n, n)
    q = [float(v) for v in problem["q"]]
    A = rows_of(problem.get("A", []), m, n)
    l = [bound(v, -float("inf")) for v in problem.get("l", [])]
    u = [bound(v, float("inf")) for v in problem.get("u", [])]
    G, h, E, b = [], [], [], []
    for a, lo, hi in zip(A, l, u):
        if lo == hi:
            E.append(a)
            b.append(lo)
            continue
        if hi != float("inf"):
            G.append(a)
            h.append(hi)
        if lo != -float("inf"):
            G.append([-c for c in a])
            h.append(-lo)
    # cvxopt.matrix takes columns: transpose the row lists.
    args = [cvxopt.matrix([list(c) for c in zip(*P)]) if n > 0 else None, cvxopt.matrix(q)]
    args.append(cvxopt.matrix([list(c) for c in zip(*G)]) if G else None)
    args.append(cvxopt.matrix(h) if G else None)
    args.append(cvxopt.matrix([list(c) for c in zip(*E)]) if E else None)
    args.append(cvxopt.matrix(b) if E else None)
    if not G:  # cvxopt needs G: a loose dummy row
        args[2] = cvxopt.matrix(0.0, (1, n))
        args[3] = cvxopt.matrix([1.0])
    if all(v == 0.0 for row in P for v in row):
        result = cvxopt.solvers.lp(*args[1:])  # an LP: cvxopt's LP solver is the more accurate one
    else:
        result = cvxopt.solvers.qp(*args)
    x = [float(v) for v in result["x"]] if result["x"] is not None else []

    def num(key):
        v = result.get(key)
        return float(v) if v is not None else None

    return {"status": result["status"], "objective": num("primal objective"), "x": x, "gap": num("gap"),
            "primal_infeasibility": num("primal infeasibility"), "dual_infeasibility": num("dual infeasibility")}


def main():
    if len(sys.argv) != 3:
        sys.stderr.write(__doc__)
        return 2
    folder, out_path = sys.argv[1], sys.argv[2]
    opts = cvxopt.solvers.options
    opts["show_progress"] = False
    opts["abstol"] = 1e-9
    opts["reltol"] = 1e-9
    opts["feastol"] = 1e-9
    opts["maxiters"] = 500
    results = {}
    for name in sorted(os.listdir(folder)):
        if not name.endswith(".json"):
            continue
        with open(os.path.join(folder, name)) as f:
            problem = json.load(f)
        try:
            results[name] = solve(problem)
        except (ValueError, ArithmeticError) as e:
            results[name] = {"status": "error: %s" % e, "objective": None, "x": [], "gap": None,
                             "primal_infeasibility": None, "dual_infeasibility": None}
    with open(out_path, "w") as f:
        json.dump(results, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
