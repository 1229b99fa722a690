#!/usr/bin/env python3
"""Compares integrate_bini's depth with the numpy reference's on one map (bench/bini.cpp "ref").

    python3 bench/bini_compare.py REF_DIR [--k 2]

REF_DIR holds what bench/bini_reference.py wrote (depth.npy, normals.npy, mask.npy, summary.json)
and bench_bini ref wrote (e3d_depth.npy). Both depths are in pixel units. Prints, over the mask:
the depth ranges; the difference after removing the best offset (max and RMS, as fractions of the
reference's range), the same after the best scale and offset (and the scale), the sign of the
correlation; and the orthographic BiNI energy E(z) = Σ W(z)·(n_z·Δz − target)², with the weights
W(z) from z itself (the energy both solvers report), evaluated here on both depths with the normals
the reference was given, by this script's own numpy code (a third implementation of the energy).
The energy is also split into pixels that have all four neighbours and the rest (silhouette), and
given as the reference reports it (its empty rows of missing neighbours counted as w·target²).
"""

import argparse
import json
import os

import numpy as np


def energy(z, normals, mask, k):
    """E(z) in the reference's orthographic form, unnormalized normals as given; also per pixel."""
    nx, ny, nz = normals[..., 0], normals[..., 1], normals[..., 2]
    zz = np.where(mask, z, 0.0)
    h, w = mask.shape
    right = np.zeros_like(mask)
    right[:, :-1] = mask[:, :-1] & mask[:, 1:]
    down = np.zeros_like(mask)
    down[:-1, :] = mask[:-1, :] & mask[1:, :]
    left = np.zeros_like(mask)
    left[:, 1:] = right[:, :-1]
    up = np.zeros_like(mask)
    up[1:, :] = down[:-1, :]
    up_p = np.zeros_like(zz)  # u+ = z(r, c+1) − z(r, c)
    up_p[:, :-1] = zz[:, 1:] - zz[:, :-1]
    um = np.zeros_like(zz)  # u− = z(r, c) − z(r, c−1)
    um[:, 1:] = zz[:, 1:] - zz[:, :-1]
    vp = np.zeros_like(zz)  # v+ = z(r+1, c) − z(r, c)
    vp[:-1, :] = zz[1:, :] - zz[:-1, :]
    vm = np.zeros_like(zz)
    vm[1:, :] = zz[1:, :] - zz[:-1, :]
    up_p, um, vp, vm = up_p * right, um * left, vp * down, vm * up
    # z = depth; ∂z/∂c = n_x/n_z, ∂z/∂r = −n_y/n_z (geometry/bini.hpp, the reference's own).
    a_r = nz * up_p - nx
    a_l = nz * um - nx
    a_d = nz * vp + ny
    a_u = nz * vm + ny
    sig = lambda t: 0.5 * (1.0 + np.tanh(0.5 * t))
    wu = sig(k * ((nz * um) ** 2 - (nz * up_p) ** 2))
    wv = sig(k * ((nz * vm) ** 2 - (nz * vp) ** 2))
    e = (wu * a_r**2 * right + (1 - wu) * a_l**2 * left + wv * a_d**2 * down +
         (1 - wv) * a_u**2 * up)
    e = np.where(mask, e, 0.0)
    inner = right & left & up & down
    # The reference's (A z − b)ᵀ W (A z − b) also counts the empty rows of missing neighbours,
    # each as its weight times the target²: terms that the solution does not depend on (A has no
    # entry there) but the weights do.
    missing = (wu * nx**2 * ~right + (1 - wu) * nx**2 * ~left + wv * ny**2 * ~down +
               (1 - wv) * ny**2 * ~up)
    missing = np.where(mask, missing, 0.0)
    return e.sum(), e[inner].sum(), e[mask & ~inner].sum(), missing.sum()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("ref")
    ap.add_argument("--k", type=float, default=None)
    ap.add_argument("--diff", help="write |Δ| (offset removed) / range as an H×W .npy here")
    args = ap.parse_args()
    summary = json.load(open(os.path.join(args.ref, "summary.json")))
    k = args.k if args.k is not None else summary["k"]
    mask = np.load(os.path.join(args.ref, "mask.npy"))
    normals = np.load(os.path.join(args.ref, "normals.npy"))
    zr = np.load(os.path.join(args.ref, "depth.npy"))
    ze = np.load(os.path.join(args.ref, "e3d_depth.npy"))
    a, b = zr[mask], ze[mask]
    rng = np.ptp(a)
    print(f"pixels {mask.sum()}; depth range reference {rng:.6g}, e3d {np.ptp(b):.6g}; "
          f"correlation {np.corrcoef(a, b)[0, 1]:+.6f}")
    d = b - a
    d -= d.mean()
    print(f"offset only: max |Δ| {np.abs(d).max():.4g} ({np.abs(d).max() / rng:.3%} of range), "
          f"RMS {np.sqrt((d**2).mean()):.4g} ({np.sqrt((d**2).mean()) / rng:.3%}); "
          f"99th percentile {np.percentile(np.abs(d), 99) / rng:.3%}")
    ys, xs = np.nonzero(mask)
    big = np.abs(d) > 1e-3 * rng
    worst = np.argmax(np.abs(d))
    print(f"pixels off by more than 0.1% of the range: {big.sum()} ({big.mean():.2%}); worst at "
          f"(x {xs[worst]}, y {ys[worst]}), n_z there {normals[ys[worst], xs[worst], 2]:.3f}")
    nz = normals[..., 2][mask] / np.linalg.norm(normals[mask], axis=-1)
    for lo in (0.1, 0.3):
        sel = nz >= lo
        print(f"pixels with n_z ≥ {lo} ({sel.mean():.1%}): max |Δ| {np.abs(d[sel]).max() / rng:.3%},"
              f" RMS {np.sqrt((d[sel]**2).mean()) / rng:.3%}")
    s, o = np.polyfit(b, a, 1)
    d2 = s * b + o - a
    print(f"scale+offset: scale {s:.6f}, max |Δ| {np.abs(d2).max() / rng:.3%} of range, "
          f"RMS {np.sqrt((d2**2).mean()) / rng:.3%}")
    for name, z in (("reference", zr), ("e3d", ze)):
        t, inner, rim, missing = energy(z, normals, mask, k)
        print(f"energy of the {name} depth: {t:.9g} (interior {inner:.6g}, silhouette {rim:.6g});"
              f" with the reference's empty rows {t + missing:.9g}")
    if args.diff:
        out = np.full(mask.shape, np.nan)
        out[mask] = np.abs(d) / rng
        np.save(args.diff, out)
    print(f"reference's own final energy {summary['energy']:.9g}")


if __name__ == "__main__":
    main()
