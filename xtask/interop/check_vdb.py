#!/usr/bin/env python3
"""Checks fireflake's OpenVDB files with OpenVDB's own reader (pyopenvdb).

Usage:
    check_vdb.py DIR [--cell-size H] [--temperature-threshold T] [--velocity-threshold V]

DIR is a run folder: every DIR/fields/frame_NNNNN.vdb is opened and compared with the
.npy arrays of the same frame beside it (frame_NNNNN_T.npy, _u.npy, _v.npy and, in 3D,
_w.npy; shapes (height, width) in 2D and (depth, height, width) in 3D, u with width + 1
columns, v with height + 1 rows, w with depth + 1 slabs).

For each file it asserts:
  - the grids are `temperature` (FloatGrid, class "fog volume") and `vel` (Vec3SGrid,
    vector type "contravariant relative"), in that order;
  - the voxel size is the cell size h on every axis, and voxel (0, 0, 0)'s centre is at
    world (h/2, h/2, h/2). h is the float32 1 / width (a fireflake domain is one unit
    wide), compared exactly, or --cell-size H, compared to a relative 1e-6;
  - every active temperature voxel holds exactly the .npy value, every active vel voxel
    exactly the face average 0.5 * (a + b) computed in float32, every voxel inside the
    domain that is not active holds the background 0, and no voxel outside the domain is
    active;
  - the activity rule of the writer's options (ff_export::vdb::VdbOptions, whose
    defaults are this script's): a temperature voxel is active exactly where the value is
    finite and above T; a vel voxel exactly where its components are finite and the
    temperature is active or the speed is above V (inf: the speed rule is off);
  - the temperature grid has at least one active voxel and fewer than the domain's cells
    (a flame fills only part of its domain), and the metadata `file_voxel_count` and the
    bounding box agree with the active voxels.

It prints one line per file and exits with status 1 and a message naming the file, the
grid and the voxel on the first mismatch (status 2 for a usage error).
"""

import argparse
import math
import pathlib
import re
import sys

import numpy as np
import pyopenvdb as vdb


class Mismatch(Exception):
    pass


def fail(msg):
    raise Mismatch(msg)


def active_mask(grid, dims):
    """A boolean (nx, ny, nz) array of the grid's active voxels; fails on any active value
    outside the domain or on an active tile (fireflake writes voxels only)."""
    mask = np.zeros(dims, dtype=bool)
    n = 0
    for item in grid.iterOnValues():
        lo, hi = item["min"], item["max"]
        if item["count"] != 1 or lo != hi:
            fail(f"{grid.name}: an active tile {lo}..{hi} (only voxels are written)")
        if not all(0 <= c < d for c, d in zip(lo, dims)):
            fail(f"{grid.name}: active voxel {lo} lies outside the domain {dims}")
        mask[lo] = True
        n += 1
    if n != grid.activeVoxelCount():
        fail(f"{grid.name}: iterated {n} active voxels, activeVoxelCount() says {grid.activeVoxelCount()}")
    return mask


def dense(grid, dims, components):
    shape = dims if components == 1 else (*dims, components)
    out = np.full(shape, np.nan, dtype=np.float32)
    grid.copyToArray(out, ijk=(0, 0, 0))
    return out


def first_index(bad):
    return tuple(int(c) for c in np.argwhere(bad)[0])


def check_file(path, args):
    stem = path.name[: -len(".vdb")]
    npy = lambda s: path.with_name(f"{stem}_{s}.npy")
    for s in ("T", "u", "v"):
        if not npy(s).exists():
            fail(f"{npy(s)} is missing")
    T = np.load(npy("T"))
    u, v = np.load(npy("u")), np.load(npy("v"))
    three_d = T.ndim == 3
    if not three_d:
        # 2D: one voxel deep, as a (1, height, width) stack.
        T, u, v = T[None], u[None], v[None]
        w = None
    else:
        if not npy("w").exists():
            fail(f"{npy('w')} is missing (a 3D frame)")
        w = np.load(npy("w"))
    nz, ny, nx = T.shape
    for name, a, want in (("u", u, (nz, ny, nx + 1)), ("v", v, (nz, ny + 1, nx))) + (
        (("w", w, (nz + 1, ny, nx)),) if three_d else ()
    ):
        if a.shape != want:
            fail(f"{npy(name)} has shape {a.shape}, expected {want} for T of shape {T.shape}")
    dims = (nx, ny, nz)
    # The .npy arrays are z, y, x; grids are indexed x, y, z.
    T = np.ascontiguousarray(T.transpose(2, 1, 0)).astype(np.float32)
    half = np.float32(0.5)
    vx = half * (u[:, :, :-1] + u[:, :, 1:])
    vy = half * (v[:, :-1, :] + v[:, 1:, :])
    vz = half * (w[:-1] + w[1:]) if three_d else np.zeros_like(vx)
    V = np.stack([a.transpose(2, 1, 0) for a in (vx, vy, vz)], axis=-1).astype(np.float32)

    try:
        grids, file_meta = vdb.readAll(str(path))
    except Exception as e:  # noqa: BLE001 - any reader error is the finding
        fail(f"OpenVDB cannot read it: {e}")
    names = [g.name for g in grids]
    if names != ["temperature", "vel"]:
        fail(f"grids are {names}, expected ['temperature', 'vel']")
    tg, vg = grids
    if type(tg).__name__ != "FloatGrid" or type(vg).__name__ != "Vec3SGrid":
        fail(f"grid types are {type(tg).__name__}, {type(vg).__name__}; expected FloatGrid, Vec3SGrid")
    if tg.gridClass != "fog volume":
        fail(f"temperature: class {tg.gridClass!r}, expected 'fog volume'")
    if vg.vectorType != "contravariant relative":
        fail(f"vel: vector type {vg.vectorType!r}, expected 'contravariant relative'")

    if args.cell_size is None:
        h, exact = float(np.float32(1.0) / np.float32(nx)), True
    else:
        h, exact = args.cell_size, False
    for g in grids:
        if g.saveFloatAsHalf:
            fail(f"{g.name}: saved as half floats")
        size = g.transform.voxelSize()
        centre = g.transform.indexToWorld((0, 0, 0))
        for what, got, want in (("voxel size", size, (h, h, h)), ("voxel (0,0,0) centre", centre, (h / 2,) * 3)):
            ok = got == want if exact else all(math.isclose(a, b, rel_tol=1e-6) for a, b in zip(got, want))
            if not ok:
                fail(f"{g.name}: {what} is {got}, expected {want}")
        if g.background != (0.0 if g is tg else (0.0, 0.0, 0.0)):
            fail(f"{g.name}: background {g.background}, expected 0")

    summary = []
    t_active = None
    for g, want, comps in ((tg, T, 1), (vg, V, 3)):
        mask = active_mask(g, dims)
        got = dense(g, dims, comps)
        per_voxel_mask = mask if comps == 1 else mask[..., None]
        # Active voxels: exactly the .npy values (bitwise, so -0.0 and NaN cannot slip by).
        bad = per_voxel_mask & (got.view(np.uint32) != want.view(np.uint32))
        if bad.any():
            at = first_index(bad)[:3]
            fail(f"{g.name}: active voxel {at} holds {got[at]}, the .npy gives {want[at]}")
        # Inactive voxels: the background.
        bad = ~per_voxel_mask & (got != 0)
        if bad.any():
            at = first_index(bad)[:3]
            fail(f"{g.name}: inactive voxel {at} holds {got[at]}, not the background 0")
        # The activity rule.
        if comps == 1:
            rule = np.isfinite(want) & (want > np.float32(args.temperature_threshold))
            t_active = rule
        else:
            finite = np.isfinite(want).all(axis=-1)
            speed = np.sqrt((want * want).sum(axis=-1, dtype=np.float32))
            rule = finite & (t_active | (speed > np.float32(args.velocity_threshold)))
        if (rule != mask).any():
            at = first_index(rule != mask)
            fail(
                f"{g.name}: voxel {at} is {'active' if mask[at] else 'inactive'}, the rule with "
                f"--temperature-threshold {args.temperature_threshold} --velocity-threshold "
                f"{args.velocity_threshold} makes it {'active' if rule[at] else 'inactive'} (value {want[at]})"
            )
        meta = g.metadata
        n = int(mask.sum())
        if meta.get("file_voxel_count") != n:
            fail(f"{g.name}: file_voxel_count {meta.get('file_voxel_count')} but {n} active voxels")
        if n:
            idx = np.argwhere(mask)
            lo, hi = tuple(int(c) for c in idx.min(axis=0)), tuple(int(c) for c in idx.max(axis=0))
            if (meta.get("file_bbox_min"), meta.get("file_bbox_max")) != (lo, hi):
                fail(f"{g.name}: file bbox {meta.get('file_bbox_min')}..{meta.get('file_bbox_max')}, active voxels span {lo}..{hi}")
        summary.append(f"{g.name} {n} active ({100.0 * n / T.size:.1f}%) in {g.leafCount()} leaves")

    n_t = int(t_active.sum())
    if not 0 < n_t < T.size:
        fail(f"temperature: {n_t} active voxels of {T.size}; expected a flame that fills part of the domain")
    size = path.stat().st_size
    print(f"{path.name}: {'3D' if three_d else '2D'} {nx}x{ny}x{nz}, h={h:.6g}, {size} bytes, " + ", ".join(summary))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("dir", type=pathlib.Path, help="run folder holding fields/frame_NNNNN.vdb")
    p.add_argument("--cell-size", type=float, help="expected voxel size (default: float32 1 / width)")
    p.add_argument("--temperature-threshold", type=float, default=1e-3, help="the writer's VdbOptions::temperature_threshold")
    p.add_argument("--velocity-threshold", type=float, default=math.inf, help="the writer's VdbOptions::velocity_threshold")
    args = p.parse_args()

    files = sorted(f for f in (args.dir / "fields").glob("frame_*.vdb") if re.fullmatch(r"frame_\d{5}\.vdb", f.name))
    if not files:
        print(f"check_vdb: no fields/frame_NNNNN.vdb in {args.dir}", file=sys.stderr)
        return 2
    vdb.setLoggingLevel(vdb.LoggingLevel.Error) if hasattr(vdb, "LoggingLevel") else None
    for f in files:
        try:
            check_file(f, args)
        except Mismatch as e:
            print(f"check_vdb: {f}: {e}", file=sys.stderr)
            return 1
    print(f"check_vdb: {len(files)} files match their .npy fields")
    return 0


if __name__ == "__main__":
    sys.exit(main())
