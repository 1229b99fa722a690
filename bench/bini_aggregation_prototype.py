#!/usr/bin/env python3
"""Prototype (measurement only, not built or tested): CG iteration counts of the multigrid
preconditioner of integrate_bini (unsmoothed aggregation of 2×2 blocks, damped Jacobi, one sweep
before and after) against a variant whose blocks are split into their components of strong edges
(|a_ij| ≥ theta · max_j |a_ij|), i.e. aggregates that do not straddle the cuts the bilateral
weights make. On the system of the reference's own first and final weights, CG from 0.

    python3 bench/bini_aggregation_prototype.py /tmp/bini_numpy.py OUT

OUT: a folder written by bench/bini_reference.py (normals.npy, mask.npy, depth.npy). Needs the
reference script for its difference operators (see bench/bini_reference.py). Owl 512², 2026-12-20,
as printed: final weights, 2×2 blocks 73 CG iterations to 1e−3, split with theta 0.1 39, 0.25 36;
first weights (all ½) 31 in every variant. With a modified copy (not this file): to 1e−6, 119
against 73 (theta 0.1); splitting at level 1 only, 67 (106): the coarse levels straddle the cuts
too, so a split needs every level to be a general graph, not the dense grids of
bini_multigrid.cpp.
"""
import argparse
import os
import sys
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bini_reference as br  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("script")
ap.add_argument("out")
args = ap.parse_args()
ref = br.load_reference(args.script)
out = args.out
N = np.load(out + '/normals.npy'); mask = np.load(out + '/mask.npy')
z_final = np.load(out + '/depth.npy')[mask]
H, W = mask.shape
nx = N[mask, 1]; ny = N[mask, 0]; nz = -N[mask, 2]
A3, A4, A1, A2 = ref.generate_dx_dy(mask, nz_horizontal=nz, nz_vertical=nz)
A = sp.vstack((A1, A2, A3, A4)).tocsr()
bb = np.concatenate((-nx, -nx, -ny, -ny))
n = mask.sum(); k = 2.0
def system(z):
    wu = ref.sigmoid((A2 @ z) ** 2 - (A1 @ z) ** 2, k)
    wv = ref.sigmoid((A4 @ z) ** 2 - (A3 @ z) ** 2, k)
    Wd = sp.diags(np.concatenate((wu, 1 - wu, wv, 1 - wv)))
    return (A.T @ Wd @ A).tocsr(), A.T @ Wd @ bb
ys, xs = np.nonzero(mask)
def aggregates(M, cy, cx, h, w, theta):
    """2×2 blocks; with theta > 0 each block is split into its components of strong edges
    (|a_ij| ≥ theta · max |a_ij| in the row)."""
    blk = (cy // 2) * ((w + 1) // 2) + cx // 2
    if theta <= 0:
        return blk
    C = M.tocoo(); off = C.row != C.col
    r, c, v = C.row[off], C.col[off], -C.data[off]
    rowmax = np.zeros(M.shape[0]); np.maximum.at(rowmax, r, v)
    strong = (v >= theta * rowmax[r]) & (blk[r] == blk[c])
    G = sp.csr_matrix((np.ones(strong.sum()), (r[strong], c[strong])), shape=M.shape)
    _, lab = sp.csgraph.connected_components(G + G.T, directed=False)
    return lab  # components of strong in-block edges
def build(M0, theta):
    levels = []; M = M0; cy, cx, h, w = ys, xs, H, W
    while M.shape[0] > 64:
        agg = aggregates(M, cy, cx, h, w, theta)
        uniq, inv = np.unique(agg, return_inverse=True)
        P = sp.csr_matrix((np.ones(len(inv)), (np.arange(len(inv)), inv)), shape=(len(inv), len(uniq)))
        D = M.diagonal(); Dinv = np.where(D > 0, 1 / np.maximum(D, 1e-300), 0)
        levels.append(dict(A=M, P=P, Dinv=Dinv))
        # coarse coordinates: the first member's block position
        first = np.zeros(len(uniq), int); first[inv[::-1]] = np.arange(len(inv))[::-1]
        cy, cx = cy[first] // 2, cx[first] // 2; h, w = (h + 1) // 2, (w + 1) // 2
        M = (P.T @ M @ P).tocsr()
    ev, V = np.linalg.eigh(M.toarray()); ev = np.where(ev > 1e-9 * ev.max(), 1 / ev, 0)
    levels.append(dict(A=M, pinv=(V * ev) @ V.T)); return levels
def vcycle(L, l, b):
    Lv = L[l]
    if 'pinv' in Lv: return Lv['pinv'] @ b
    M, Dinv, P = Lv['A'], Lv['Dinv'], Lv['P']
    x = 0.8 * Dinv * b
    x = x + P @ vcycle(L, l + 1, P.T @ (b - M @ x))
    return x + 0.8 * Dinv * (b - M @ x)
def pcg(M, b, prec, tol=1e-3, maxit=400):
    x = np.zeros_like(b); r = b.copy(); bn = np.linalg.norm(b)
    z = prec(r); p = z.copy(); rz = r @ z
    for it in range(1, maxit + 1):
        q = M @ p; al = rz / (p @ q); x += al * p; r -= al * q
        if np.linalg.norm(r) <= tol * bn: return it
        z = prec(r); rzn = r @ z; p = z + (rzn / rz) * p; rz = rzn
    return maxit
for state, z in (('first (w = 1/2)', np.zeros(n)), ('final', z_final - z_final.mean())):
    M, b = system(z)
    if state.startswith('first'):
        W5 = sp.diags(np.full(4 * n, 0.5)); M = (A.T @ W5 @ A).tocsr(); b = A.T @ W5 @ bb
    for theta in (0.0, 0.1, 0.25):
        t = time.time(); L = build(M, theta)
        it = pcg(M, b, lambda r: vcycle(L, 0, r))
        print(f"{state:16s} theta {theta:4.2f}: level-1 aggregates {L[1]['A'].shape[0]:6d}, CG to 1e-3 from 0: {it:3d} ({time.time() - t:.0f} s)", flush=True)
