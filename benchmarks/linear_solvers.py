"""The newton integrator's linear solve, measured: which solver for its reduced systems.

    python benchmarks/linear_solvers.py                          # resolutions 30 and 50
    python benchmarks/linear_solvers.py --resolutions 30 --out docs/bench/linear.md

The systems are the ones the integrator factors: the default scene (``one_pinch``) is run with
``newton`` to 0.3 s, and every reduced matrix it factors from 0.3 to 0.4 s (the tent rising) is kept:
the system less the pockets' and the fingertip's rank-one terms (applied by Woodbury around any of
these solvers), bending's second neighbours lumped onto the diagonal, as newton factors it to
precondition conjugate gradients on the whole system. Each
solver then solves each system to a relative residual of 1e-8 or better where it is direct, 1e-6 where
it is iterative, and the table gives the median cost. Solvers whose package is missing are listed as
such (``pip install cholespy pyamg`` adds two of them; PARDISO through ``pypardiso`` brings MKL, about
1.2 GB, and is left out).

The last rows answer whether a factor can be reused: how often two consecutive iterations solve over
the same coordinates (the only case where the previous factor can precondition conjugate gradients
directly), and how many such iterations that needs.
"""

from __future__ import annotations

import argparse
import os
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from wetcloth import Simulation  # noqa: E402
from wetcloth.bench.common import made_by_text, markdown_table  # noqa: E402
from wetcloth.files import atomic_write  # noqa: E402


def systems(resolution: int, t0_s: float = 0.3, t1_s: float = 0.4) -> tuple[list, int, int]:
    """The reduced matrices (CSC) and right-hand sides newton factored between t0_s and t1_s, and of
    its solves there, how many had the previous solve's coordinates."""
    sim = Simulation.from_scene("one_pinch", {"cloth.resolution": resolution, "solver.integrator": "newton"})
    solver = sim.solver
    sim.advance(t0_s, record=False)
    kept, seen = [], {"same": 0, "all": 0, "last": None}
    factorise, pcg = solver._factorise_and_solve, solver._pcg

    def keep(A_f, U, s_k, rhs, ndof, dof, frame):
        rowptr, cols, vals = A_f
        n = len(rowptr) - 1
        kept.append((sp.csc_matrix((vals.copy(), cols.copy(), rowptr.copy()), shape=(n, n)), rhs.copy()))
        return factorise(A_f, U, s_k, rhs, ndof, dof, frame)

    def count(A_f, U, s_k, rhs, f, ndof, dof, frame):
        seen["all"] += 1
        seen["same"] += int(f["n"] == len(A_f[0]) - 1 and np.array_equal(f["ndof"], ndof)
                            and np.array_equal(f["dof"], dof))
        return pcg(A_f, U, s_k, rhs, f, ndof, dof, frame)

    solver._factorise_and_solve, solver._pcg = keep, count
    sim.advance(t1_s - t0_s, record=False)
    return kept, seen["same"], seen["all"]


def timed(fn, repeats: int = 3):
    best, out = float("inf"), None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def superlu(spec):
    def setup(A):
        return spla.splu(A, permc_spec=spec, diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    return setup, lambda f, b: f.solve(b)


def banded(A):
    """newton's own band factor (wetcloth.solvers.newton._BandedCholesky) in newton's numbering (the moving
    points' reverse Cuthill-McKee order), whatever the band's width."""
    from wetcloth.solvers import newton

    keep, newton.BAND_MAX_FLOP = newton.BAND_MAX_FLOP, float("inf")
    try:
        return newton._BandedCholesky.of(A.indptr, A.indices, A.data)  # symmetric: its CSC is its CSR
    finally:
        newton.BAND_MAX_FLOP = keep


def banded_solve(f, b):
    return f.solve(b)


def cholmod():
    from cholespy import CholeskySolverD, MatrixType

    def setup(A):
        C = A.tocoo()
        return CholeskySolverD(A.shape[0], C.row.astype(np.int32), C.col.astype(np.int32), C.data, MatrixType.COO)

    def solve(f, b):
        x = np.zeros_like(b)
        f.solve(b, x)
        return x
    return setup, solve


def amg_cg():
    import pyamg

    def setup(A):
        return pyamg.smoothed_aggregation_solver(A.tocsr(), symmetry="symmetric").aspreconditioner(cycle="V")

    def solve(M, b, A):
        it = [0]
        x, info = spla.cg(A, b, rtol=1e-6, M=M, maxiter=500, callback=lambda _: it.__setitem__(0, it[0] + 1))
        return x, it[0]
    return setup, solve


def jacobi_cg(A, b):
    d = A.diagonal()
    it = [0]
    x, _ = spla.cg(A, b, rtol=1e-6, M=sp.diags(1.0 / d), maxiter=5000,
                   callback=lambda _: it.__setitem__(0, it[0] + 1))
    return x, it[0]


def measure(kept) -> list[list]:
    rows = []
    dofs = statistics.median(A.shape[0] for A, _ in kept)
    nnz = statistics.median(A.nnz for A, _ in kept)

    def direct(name, setup, solve):
        s_t, v_t, res = [], [], []
        for A, b in kept:
            ts, f = timed(lambda: setup(A))
            tv, x = timed(lambda: solve(f, b))
            s_t.append(ts)
            v_t.append(tv)
            res.append(np.linalg.norm(A @ x - b) / np.linalg.norm(b))
        rows.append([name, dofs, nnz, 1e3 * statistics.median(s_t), 1e3 * statistics.median(v_t), "–", max(res)])

    direct("SciPy SuperLU, minimum degree on A + A^T (newton's where the band is wide)", *superlu("MMD_AT_PLUS_A"))
    direct("SciPy SuperLU, COLAMD", *superlu("COLAMD"))
    direct("banded Cholesky in the points' reverse Cuthill-McKee order (LAPACK dpbtrf; newton's where the band is "
           "narrow)", banded, banded_solve)
    try:
        direct("CHOLMOD (cholespy)", *cholmod())
    except ImportError:
        rows.append(["CHOLMOD (cholespy)", dofs, nnz, None, None, "not installed", None])
    A0, b0 = kept[len(kept) // 2]
    dense = A0.toarray()
    tf, c = timed(lambda: sla.cho_factor(dense))
    rows.append(["dense Cholesky (LAPACK), one system", A0.shape[0], A0.nnz, 1e3 * tf, None, "–", None])
    try:
        setup, solve = amg_cg()
        s_t, v_t, its, res = [], [], [], []
        for A, b in kept:
            tsu, M = timed(lambda: setup(A), 1)
            tv, (x, it) = timed(lambda: solve(M, b, A), 1)
            s_t.append(tsu)
            v_t.append(tv)
            its.append(it)
            res.append(np.linalg.norm(A @ x - b) / np.linalg.norm(b))
        rows.append(["CG, smoothed-aggregation multigrid (pyamg)", dofs, nnz, 1e3 * statistics.median(s_t),
                     1e3 * statistics.median(v_t), statistics.median(its), max(res)])
    except ImportError:
        rows.append(["CG, smoothed-aggregation multigrid (pyamg)", dofs, nnz, None, None, "not installed", None])
    v_t, its, res = [], [], []
    for A, b in kept:
        tv, (x, it) = timed(lambda: jacobi_cg(A, b), 1)
        v_t.append(tv)
        its.append(it)
        res.append(np.linalg.norm(A @ x - b) / np.linalg.norm(b))
    rows.append(["CG, Jacobi", dofs, nnz, 0.0, 1e3 * statistics.median(v_t), statistics.median(its), max(res)])
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--resolutions", type=int, nargs="+", default=[30, 50])
    ap.add_argument("--out", help="also write the tables (Markdown) to this file, whole or not at all")
    args = ap.parse_args(argv)
    header = ["solver", "unknowns", "non-zeros", "set-up or factorisation (ms)", "solve (ms)", "CG iterations",
              "worst relative residual"]
    text = []
    for n in args.resolutions:
        kept, same, total = systems(n)
        print(f"resolution {n}: {len(kept)} systems factored in 0.3 to 0.4 s; {same} of {total} solves had the "
              "previous solve's coordinates", file=sys.stderr, flush=True)
        rows = measure(kept)
        title = (f"The newton integrator's reduced systems at {n * n} points (`one_pinch`, 0.3 to 0.4 s: {len(kept)} "
                 f"systems, medians; the best of three timings each). Of the solves there, {same} of {total} had the "
                 "previous solve's coordinates: only then can the previous factor precondition conjugate gradients")
        table = f"{title}\n\n{markdown_table(header, rows)}\n"
        print(table, flush=True)
        text.append(table)
    if args.out:
        command = "python benchmarks/linear_solvers.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
        atomic_write(Path(args.out), "\n".join(text) + f"\n{made_by_text([(command, os.cpu_count())])}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
