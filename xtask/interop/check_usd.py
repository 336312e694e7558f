#!/usr/bin/env python3
"""Checks fireflake's USD sparks stage with Pixar's own reader (usd-core).

Usage:
    check_usd.py DIR [--meters-per-unit M] [--fps F]

DIR is a run folder: DIR/sparks.usda (the stage), DIR/usd/ (the manifest and one layer
per frame, read through value clips), DIR/particles/frame_NNNNN.csv (the CSV of
ff_export::points::sparks_csv: `id,x,y,vx,vy,temperature,eta,radius,age,kind[,named...]`
in 2D, `id,x,y,z,vx,vy,vz,...` in 3D, kind spelled `near`/`dispersed`) and, when the
stage has a volume prim, DIR/fields/frame_NNNNN.vdb.

It opens the stage with `Usd.Stage.Open` and asserts:
  - the metadata: upAxis "Y"; metersPerUnit = M (--meters-per-unit, else a
    `meters_per_unit` key of DIR/run.json, else only finite and > 0);
    timeCodesPerSecond = framesPerSecond = F (--fps, else 1 / scene.fluid.dt of
    DIR/run.json to float32 precision, else only equal); startTimeCode and endTimeCode =
    the first and last frame of the CSVs, which are consecutive; defaultPrim /Sparks;
  - /Sparks is a UsdGeom.Points whose clips cover every frame, each clip layer an
    existing file; its primvars are exactly temperature, eta, age (float[]), kind (int[])
    and the CSV's named columns (float[]), all of vertex interpolation, as are widths;
  - at every frame k, at time code k: points, velocities (z = 0 in 2D), ids (int64),
    widths (= float32 2 * radius), the primvars (kind 0 = near, 1 = dispersed) equal the
    CSV of frame k exactly (the same float32 bits; NaN where the CSV has NaN; the CSV's
    text read as the float32 nearest to it, exactly, not through a double), with as
    many values as the CSV has rows (0 for an empty frame); the extent has two corners
    and holds every finite spark's sphere (position -/+ radius in float32); at time code
    k + 0.5 the ids are still frame k's (values are held between frames);
  - if a /Flame prim exists: a UsdVol.Volume whose field relationships name OpenVDBAsset
    prims, among them temperature and vel; at every frame k each field's filePath
    resolves to DIR/fields/frame_NNNNN.vdb of frame k, an existing file.

It prints a one-line summary and exits with status 1 and a message naming the frame and
the attribute on the first mismatch (status 2 for a usage error).
"""

import argparse
import csv
import json
import math
from fractions import Fraction
import os
import pathlib
import re
import sys

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdVol, Vt

BUILT_IN_FLOAT = ["temperature", "eta", "age"]
KINDS = {"near": 0, "dispersed": 1}
I64_MAX = 2**63 - 1


class Mismatch(Exception):
    pass


def fail(msg):
    raise Mismatch(msg)


def find_key(value, key):
    """The first value of `key` in a JSON document, depth first, in document order."""
    if isinstance(value, dict):
        if key in value:
            return value[key]
        for v in value.values():
            found = find_key(v, key)
            if found is not None:
                return found
    elif isinstance(value, list):
        for v in value:
            found = find_key(v, key)
            if found is not None:
                return found
    return None


def exact_f32(text):
    """The float32 nearest to the decimal `text` (ties to even), computed exactly."""
    d = float(text)
    f = np.float32(d)
    if not math.isfinite(d) or d == 0:
        return f
    q = Fraction(text)
    candidates = [f, np.nextafter(f, np.float32(np.inf)), np.nextafter(f, np.float32(-np.inf))]
    candidates = [c for c in candidates if np.isfinite(c)]
    return min(candidates, key=lambda c: (abs(Fraction(float(c)) - q), int(np.array(c).view(np.uint32)) & 1))


def f32(texts):
    """CSV floats as the float32 each text denotes. The CSV has Rust's shortest text, which
    reads back exactly only when rounded straight to float32: rounding to a double first
    (float() then astype, as usd-core does) misreads a few (7.038531e-26, the shortest text
    of bits 0x15ae43fd, becomes 0x15ae43fe). That happens only when the double lands on
    the midpoint of two float32s; those texts are read exactly, with fractions."""
    d = np.array([float(t) for t in texts], dtype=np.float64)
    f = d.astype(np.float32)
    with np.errstate(over="ignore", invalid="ignore"):
        fd = f.astype(np.float64)
        up = np.nextafter(f, np.float32(np.inf)).astype(np.float64)
        dn = np.nextafter(f, np.float32(-np.inf)).astype(np.float64)
        suspect = np.isfinite(d) & (d != 0) & (((fd + up) / 2 == d) | ((fd + dn) / 2 == d))
    for i in np.flatnonzero(suspect):
        f[i] = exact_f32(texts[i])
    return f


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        fail(f"{path}: empty (no header)")
    header, body = rows[0], rows[1:]
    three_d = header[:4] == ["id", "x", "y", "z"]
    builtin = (
        ["id", "x", "y", "z", "vx", "vy", "vz", "temperature", "eta", "radius", "age", "kind"]
        if three_d
        else ["id", "x", "y", "vx", "vy", "temperature", "eta", "radius", "age", "kind"]
    )
    if header[: len(builtin)] != builtin:
        fail(f"{path}: header {header} does not start with {builtin}")
    named = header[len(builtin) :]
    for i, row in enumerate(body):
        if len(row) != len(header):
            fail(f"{path}: row {i + 2} has {len(row)} fields, the header {len(header)}")
    cols = {name: [row[j] for row in body] for j, name in enumerate(header)}
    n = len(body)
    zero = np.zeros(n, dtype=np.float32)
    out = {
        "n": n,
        "three_d": three_d,
        "named": named,
        "ids": np.array([min(int(t), I64_MAX) for t in cols["id"]], dtype=np.int64),
        "points": np.stack([f32(cols["x"]), f32(cols["y"]), f32(cols["z"]) if three_d else zero], axis=1)
        if n
        else np.zeros((0, 3), dtype=np.float32),
        "velocities": np.stack([f32(cols["vx"]), f32(cols["vy"]), f32(cols["vz"]) if three_d else zero], axis=1)
        if n
        else np.zeros((0, 3), dtype=np.float32),
        "radius": f32(cols["radius"]),
    }
    for name in BUILT_IN_FLOAT + named:
        out[name] = f32(cols[name])
    try:
        out["kind"] = np.array([KINDS[t] for t in cols["kind"]], dtype=np.int32)
    except KeyError as e:
        fail(f"{path}: kind {e} is neither near nor dispersed")
    return out


def same_floats(a, b):
    """Element-wise: the same float32 bits, or both NaN (USD text has one NaN)."""
    a, b = np.asarray(a, dtype=np.float32), np.asarray(b, dtype=np.float32)
    return (a.view(np.uint32) == b.view(np.uint32)) | (np.isnan(a) & np.isnan(b))


def compare(frame, what, got, want):
    got = np.asarray(got)
    if got.shape != want.shape:
        fail(f"frame {frame}: {what} has shape {got.shape}, the CSV {want.shape}")
    ok = same_floats(got, want) if want.dtype == np.float32 else got == want
    if not ok.all():
        bad = tuple(np.argwhere(~ok)[0])
        row = int(bad[0])
        g, w = got[bad], want[bad]
        if want.dtype == np.float32:
            g, w = f"{g!r} (bits {int(np.float32(g).view(np.uint32)):#010x})", f"{w!r} (bits {int(w.view(np.uint32)):#010x})"
        fail(f"frame {frame}: {what} of spark {row} (CSV row {row + 2}) is {g}, the CSV has {w}")


def array(value, what, frame, dtype):
    if value is None:
        fail(f"frame {frame}: {what} has no value at time code {frame}")
    return np.array(value, dtype=dtype)


def check(run, meters_per_unit=None, fps=None):
    run = pathlib.Path(run)
    stage_path = run / "sparks.usda"
    if not stage_path.is_file():
        fail(f"{stage_path}: no such file")
    csvs = sorted((run / "particles").glob("frame_*.csv"))
    frames = []
    for p in csvs:
        m = re.fullmatch(r"frame_(\d+)\.csv", p.name)
        if m:
            frames.append(int(m.group(1)))
    if not frames:
        fail(f"{run / 'particles'}: no frame_NNNNN.csv")
    frames.sort()
    if frames != list(range(frames[0], frames[-1] + 1)):
        missing = sorted(set(range(frames[0], frames[-1] + 1)) - set(frames))
        fail(f"{run / 'particles'}: frames {frames[0]}..{frames[-1]} lack {missing[:10]}")

    run_json = None
    if (run / "run.json").is_file():
        run_json = json.loads((run / "run.json").read_text())

    stage = Usd.Stage.Open(str(stage_path))
    if stage is None:
        fail(f"{stage_path}: usd-core could not open it")

    # Metadata.
    if UsdGeom.GetStageUpAxis(stage) != "Y":
        fail(f"upAxis is {UsdGeom.GetStageUpAxis(stage)!r}, not 'Y'")
    if not stage.HasAuthoredMetadata("metersPerUnit"):
        fail("metersPerUnit is not authored")
    mpu = UsdGeom.GetStageMetersPerUnit(stage)
    if meters_per_unit is None and run_json is not None:
        meters_per_unit = find_key(run_json, "meters_per_unit")
    if meters_per_unit is not None and mpu != float(meters_per_unit):
        fail(f"metersPerUnit is {mpu}, expected {meters_per_unit}")
    if not (math.isfinite(mpu) and mpu > 0):
        fail(f"metersPerUnit is {mpu}")
    tcps, fps_meta = stage.GetTimeCodesPerSecond(), stage.GetFramesPerSecond()
    if tcps != fps_meta:
        fail(f"timeCodesPerSecond {tcps} differs from framesPerSecond {fps_meta}")
    if fps is not None:
        if tcps != float(fps):
            fail(f"timeCodesPerSecond is {tcps}, expected {fps}")
    elif run_json is not None and find_key(run_json.get("scene", {}), "dt") is not None:
        dt = float(run_json["scene"]["fluid"]["dt"])
        # dt is a float32 of the scene: 1 / dt to its precision.
        if abs(tcps * dt - 1.0) > 1e-6:
            fail(f"timeCodesPerSecond is {tcps}, but run.json's scene.fluid.dt is {dt} (1 / dt = {1 / dt})")
    if stage.GetStartTimeCode() != frames[0] or stage.GetEndTimeCode() != frames[-1]:
        fail(
            f"startTimeCode..endTimeCode is {stage.GetStartTimeCode()}..{stage.GetEndTimeCode()}, "
            f"the CSV frames are {frames[0]}..{frames[-1]}"
        )
    default = stage.GetDefaultPrim()
    if not default or default.GetPath() != Sdf.Path("/Sparks"):
        fail(f"defaultPrim is {default.GetPath() if default else None}, not /Sparks")

    prim = stage.GetPrimAtPath("/Sparks")
    if not prim or not prim.IsA(UsdGeom.Points):
        fail(f"/Sparks is {'missing' if not prim else prim.GetTypeName()!r}, not a UsdGeom.Points")
    points = UsdGeom.Points(prim)

    # The clips: every frame's layer exists.
    clips = Usd.ClipsAPI(prim)
    clip_sets = clips.GetClipSets().GetAppliedItems() or list((clips.GetClips() or {}).keys())
    if not clip_sets:
        fail("/Sparks has no value clips")
    kind = "template" if clips.GetClipTemplateAssetPath() else "explicit"
    clip_paths = clips.ComputeClipAssetPaths()
    if len(clip_paths) != len(frames):
        fail(f"/Sparks has {len(clip_paths)} clips, the run {len(frames)} frames")
    for a in clip_paths:
        if not a.resolvedPath or not os.path.isfile(a.resolvedPath):
            fail(f"clip layer {a.path} does not resolve to an existing file")

    api = UsdGeom.PrimvarsAPI(prim)
    first = read_csv(run / "particles" / f"frame_{frames[0]:05}.csv")
    named = first["named"]
    expected_primvars = {n: Sdf.ValueTypeNames.FloatArray for n in BUILT_IN_FLOAT + named}
    expected_primvars["kind"] = Sdf.ValueTypeNames.IntArray
    got_primvars = {pv.GetPrimvarName(): pv for pv in api.GetAuthoredPrimvars()}
    if set(got_primvars) != set(expected_primvars):
        fail(f"/Sparks has primvars {sorted(got_primvars)}, expected {sorted(expected_primvars)}")
    for name, t in expected_primvars.items():
        pv = got_primvars[name]
        if pv.GetTypeName() != t:
            fail(f"primvars:{name} is {pv.GetTypeName()}, not {t}")
        if pv.GetInterpolation() != UsdGeom.Tokens.vertex:
            fail(f"primvars:{name} has interpolation {pv.GetInterpolation()!r}, not 'vertex'")
    if points.GetWidthsInterpolation() != UsdGeom.Tokens.vertex:
        fail(f"widths have interpolation {points.GetWidthsInterpolation()!r}, not 'vertex'")

    volume = stage.GetPrimAtPath("/Flame")
    fields = {}
    if volume:
        if not volume.IsA(UsdVol.Volume):
            fail(f"/Flame is a {volume.GetTypeName()!r}, not a UsdVol.Volume")
        for name, path in UsdVol.Volume(volume).GetFieldPaths().items():
            field = stage.GetPrimAtPath(path)
            if not field or not field.IsA(UsdVol.OpenVDBAsset):
                fail(f"/Flame field:{name} targets {path}, not an OpenVDBAsset")
            fields[name] = UsdVol.OpenVDBAsset(field)
        for need in ["temperature", "vel"]:
            if need not in fields:
                fail(f"/Flame has no field:{need} (its fields: {sorted(fields)})")
            got = fields[need].GetFieldNameAttr().Get()
            if got != need:
                fail(f"/Flame field:{need} has fieldName {got!r}")

    counts = []
    for k in frames:
        want = first if k == frames[0] else read_csv(run / "particles" / f"frame_{k:05}.csv")
        if want["named"] != named or want["three_d"] != first["three_d"]:
            fail(f"frame {k}: the CSV's columns differ from frame {frames[0]}'s")
        counts.append(want["n"])
        t = Usd.TimeCode(k)
        compare(k, "points", array(points.GetPointsAttr().Get(t), "points", k, np.float32).reshape(-1, 3), want["points"])
        compare(
            k,
            "velocities",
            array(points.GetVelocitiesAttr().Get(t), "velocities", k, np.float32).reshape(-1, 3),
            want["velocities"],
        )
        compare(k, "ids", array(points.GetIdsAttr().Get(t), "ids", k, np.int64), want["ids"])
        compare(k, "widths", array(points.GetWidthsAttr().Get(t), "widths", k, np.float32), np.float32(2) * want["radius"])
        for name in BUILT_IN_FLOAT + named:
            compare(k, f"primvars:{name}", array(got_primvars[name].Get(t), f"primvars:{name}", k, np.float32), want[name])
        compare(k, "primvars:kind", array(got_primvars["kind"].Get(t), "primvars:kind", k, np.int32), want["kind"])

        # Between frames the earlier frame's values are held, never a blend of two.
        held = points.GetIdsAttr().Get(Usd.TimeCode(k + 0.5))
        compare(k, "ids at time code k + 0.5", array(held, "ids", k, np.int64), want["ids"])

        extent = array(points.GetExtentAttr().Get(t), "extent", k, np.float32)
        if extent.shape != (2, 3):
            fail(f"frame {k}: extent has shape {extent.shape}, not (2, 3)")
        p, r = want["points"], want["radius"][:, None]
        lo, hi = p - r, p + r
        finite = np.isfinite(lo).all(axis=1) & np.isfinite(hi).all(axis=1)
        if not ((lo[finite] >= extent[0]).all() and (hi[finite] <= extent[1]).all()):
            fail(f"frame {k}: extent {extent.tolist()} does not hold every spark's sphere")

        for name, field in fields.items():
            asset = field.GetFilePathAttr().Get(t)
            if asset is None or not asset.resolvedPath:
                fail(f"frame {k}: /Flame field:{name} filePath {asset} does not resolve")
            want_path = run / "fields" / f"frame_{k:05}.vdb"
            if os.path.realpath(asset.resolvedPath) != os.path.realpath(want_path):
                fail(f"frame {k}: /Flame field:{name} is {asset.resolvedPath}, not {want_path}")
            if not os.path.isfile(asset.resolvedPath):
                fail(f"frame {k}: /Flame field:{name} names {asset.resolvedPath}, which does not exist")

    print(
        f"check_usd: {run}: OK, {len(frames)} frames ({frames[0]}..{frames[-1]}) at {tcps:g} frames/s, "
        f"{'3D' if first['three_d'] else '2D'}, {sum(counts)} sparks in all ({min(counts)}..{max(counts)} a frame), "
        f"metersPerUnit {mpu:g}, named columns {named or 'none'}, {kind} clips, "
        f"volume {'with fields ' + ', '.join(sorted(fields)) if volume else 'none'}"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", help="the run folder")
    ap.add_argument("--meters-per-unit", type=float, help="the expected metersPerUnit")
    ap.add_argument("--fps", type=float, help="the expected timeCodesPerSecond")
    args = ap.parse_args()
    try:
        check(args.dir, args.meters_per_unit, args.fps)
    except Mismatch as e:
        print(f"check_usd: {args.dir}: MISMATCH: {e}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
