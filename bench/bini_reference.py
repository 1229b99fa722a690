#!/usr/bin/env python3
"""Runs Cao et al.'s numpy/scipy BiNI (the reference of bench/bini.cpp's "ref" mode) on one of
its published example folders and saves what bench_bini compares against.

Measurement only: the build and the tests never run this. Needs numpy and scipy (Debian:
python3-numpy, python3-scipy); the reference script itself is not part of this project:

    git show 8c6aa33:bilateral_normal_integration_numpy.py > /tmp/bini_numpy.py   # in a clone of
        # github.com/xucao-42/bilateral_normal_integration (GPL-3.0; commit 8c6aa33, 2023-11-07)
    python3 bench/bini_reference.py /tmp/bini_numpy.py DATA_DIR OUT_DIR [--k 2] [--tol 1e-4]
        [--normalize]

DATA_DIR holds normal_map.png and mask.png (e.g. data/Fig5_human). The map is decoded as the
reference's own __main__ does (cv2.imread, BGR → RGB, n = 2c/(2^bits − 1) − 1, not renormalized;
mask = nonzero); --normalize renormalizes every normal to unit length first, which is what
integrate_bini does by default (normalize_normals). The reference is imported with stand-ins for its display-only imports
(tqdm, pyvista): its function runs unchanged. Its CG iterations are counted by wrapping
scipy.sparse.linalg.cg with a callback. Writes OUT_DIR/{depth.npy (H×W float64, NaN off the mask),
energy.npy, normals.npy (H×W×3 float64, as passed), mask.npy} and prints one line:
seconds (the reference's own tic–toc), outer iterations, CG iterations, final energy.
"""

import argparse
import contextlib
import importlib.util
import io
import json
import os
import re
import struct
import sys
import time
import types
import zlib

import numpy as np
import scipy.sparse.linalg


def read_png(path):
    """Non-interlaced 8/16-bit greyscale or RGB PNG → H×W×C uint array (no colour management)."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path}: not a PNG")
    pos = 8
    idat = []
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        if kind == b"IHDR":
            width, height, bits, colour, _, _, interlace = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        pos += 12 + length
    channels = {0: 1, 2: 3, 4: 2, 6: 4}[colour]
    if interlace or bits not in (8, 16):
        raise ValueError(f"{path}: interlaced or {bits}-bit PNG not supported")
    bpp = channels * bits // 8
    stride = width * bpp
    raw = np.frombuffer(zlib.decompress(b"".join(idat)), np.uint8).reshape(height, stride + 1)
    out = np.zeros((height, stride), np.uint8)
    prev = np.zeros(stride, np.int32)
    for y in range(height):
        kind = raw[y, 0]
        line = raw[y, 1:].astype(np.int32)
        if kind == 0:
            cur = line
        elif kind == 2:
            cur = (line + prev) & 255
        elif kind == 1:  # Sub: a running sum per byte position within a pixel
            cur = line.reshape(width, bpp).cumsum(axis=0).reshape(-1) & 255
        else:  # Average, Paeth: sequential along the row
            cur = np.zeros(stride, np.int32)
            lst = line.tolist()
            up = prev.tolist()
            c = [0] * stride
            for i in range(stride):
                a = c[i - bpp] if i >= bpp else 0
                b = up[i]
                if kind == 3:
                    c[i] = (lst[i] + ((a + b) >> 1)) & 255
                else:
                    cc = up[i - bpp] if i >= bpp else 0
                    p = a + b - cc
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - cc)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else cc)
                    c[i] = (lst[i] + pred) & 255
            cur = np.array(c, np.int32)
        out[y] = cur
        prev = cur
    if bits == 16:
        img = out.reshape(height, width * channels, 2).astype(np.uint16)
        img = (img[..., 0] << 8) | img[..., 1]
    else:
        img = out
    return img.reshape(height, width, channels), bits


def load_reference(script):
    # Display-only imports of the reference: a progress bar and the mesh container.
    tqdm_auto = types.ModuleType("tqdm.auto")

    class Bar:
        def __init__(self, iterable):
            self.iterable = iterable

        def __iter__(self):
            return iter(self.iterable)

        def set_description(self, _):
            pass

    tqdm_auto.tqdm = Bar
    sys.modules.setdefault("tqdm", types.ModuleType("tqdm"))
    sys.modules["tqdm.auto"] = tqdm_auto
    pyvista = types.ModuleType("pyvista")
    pyvista.PolyData = lambda *args, **kwargs: None
    sys.modules["pyvista"] = pyvista
    spec = importlib.util.spec_from_file_location("bini_reference_module", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("script")
    ap.add_argument("data")
    ap.add_argument("out")
    ap.add_argument("--k", type=float, default=2.0)
    ap.add_argument("--tol", type=float, default=1e-4)
    ap.add_argument("--max-iter", type=int, default=150)
    ap.add_argument("--cg-tol", type=float, default=1e-3)
    ap.add_argument("--normalize", action="store_true")
    ap.add_argument("--min-nz", type=float, default=None,
                    help="normalize, then n_z = max(n_z, v): integrate_bini's min_normal_z")
    args = ap.parse_args()

    ref = load_reference(args.script)
    counts = []
    plain_cg = scipy.sparse.linalg.cg

    def counted_cg(*a, **kw):
        n = [0]

        def step(_):
            n[0] += 1

        result = plain_cg(*a, callback=step, **kw)
        counts.append(n[0])
        return result

    ref.cg = counted_cg

    img, bits = read_png(os.path.join(args.data, "normal_map.png"))
    normal_map = img[..., :3].astype(np.float64) / (2**bits - 1) * 2 - 1  # RGB order
    mask_img, _ = read_png(os.path.join(args.data, "mask.png"))
    mask = mask_img[..., 0].astype(bool)
    if args.normalize or args.min_nz is not None:
        normal_map = normal_map / np.maximum(np.linalg.norm(normal_map, axis=-1, keepdims=True),
                                             1e-12)
    if args.min_nz is not None:
        normal_map[..., 2] = np.maximum(normal_map[..., 2], args.min_nz)

    log = io.StringIO()
    t0 = time.process_time()
    w0 = time.time()
    with contextlib.redirect_stdout(log):
        depth, _, wu, wv, energy = ref.bilateral_normal_integration(
            normal_map=normal_map, normal_mask=mask, k=args.k, K=None, max_iter=args.max_iter,
            tol=args.tol, cg_tol=args.cg_tol)
    wall = time.time() - w0
    cpu = time.process_time() - t0
    m = re.search(r"Total time: ([0-9.]+) sec", log.getvalue())
    seconds = float(m.group(1)) if m else float("nan")

    os.makedirs(args.out, exist_ok=True)
    np.save(os.path.join(args.out, "depth.npy"), depth)
    np.save(os.path.join(args.out, "energy.npy"), np.array(energy))
    np.save(os.path.join(args.out, "normals.npy"), normal_map)
    np.save(os.path.join(args.out, "mask.npy"), mask)
    # The reference returns its horizontal weight as wv and vertical as wu (its comment):
    np.save(os.path.join(args.out, "w_horizontal.npy"), wv)
    np.save(os.path.join(args.out, "w_vertical.npy"), wu)
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump({"seconds": seconds, "wall": wall, "cpu": cpu, "outer": len(energy),
                   "cg": sum(counts), "energy": float(energy[-1]), "k": args.k, "tol": args.tol, "cg_tol": args.cg_tol,
                   "normalize": args.normalize, "min_nz": args.min_nz}, f)
    zr = depth[mask]
    print(f"reference {os.path.basename(os.path.normpath(args.data))} {mask.shape[0]}x{mask.shape[1]}"
          f" unknowns {int(mask.sum())} k {args.k:g} tol {args.tol:g} cg_tol {args.cg_tol:g}"
          f"{' normalized' if args.normalize else ''}"
          f"{f' min_nz {args.min_nz:g}' if args.min_nz is not None else ''}: {seconds:.3f} s (tic-toc; call wall"
          f" {wall:.3f} s, cpu {cpu:.3f} s), outer {len(energy)}, CG {sum(counts)}, final energy"
          f" {energy[-1]:.9g}, depth range {np.ptp(zr):.6g}")


if __name__ == "__main__":
    main()
