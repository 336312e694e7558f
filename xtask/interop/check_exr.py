#!/usr/bin/env python3
"""Checks a run's OpenEXR frames with the OpenEXR library itself.

Usage: check_exr.py DIR... [--2d | --3d] [--classic] [--preview OUT]

Opens every DIR/frames/frame_NNNNN.exr with the `OpenEXR` Python package (the 3.3+
`OpenEXR.File` API where it exists, else, or with --classic, the classic
`OpenEXR.InputFile` one) and numpy,
and asserts, per frame:

- one part, with exactly the channels R, G, B, A, flame.R, flame.G, flame.B,
  sparks.R, sparks.G, sparks.B, sparks.A, and in 3D also flame.A and depth.Z;
- colour channels HALF, depth.Z FLOAT;
- the data and display windows start at (0, 0) and have the size of the PNG frame beside
  it (DIR/frames/frame_NNNNN.png, its size read from the PNG's IHDR), where there is one;
- no NaN or infinity in any channel, alphas in [0, 1], depth > 0;
- beauty = flame + sparks per channel, within half-float rounding, and
  A = 1 - (1 - flame.A)(1 - sparks.A) (2D: A = sparks.A);
- where the PNG is there, that it is the display transform of the beauty,
  round(255 (1 - exp(-beauty))), to within one 8-bit step;

and over the run, that the beauty is HDR: its largest value is above 1 in at least one
frame.

The dimension comes from --2d / --3d, else from DIR/run.json (`scene.fluid.nz` set: 3D).
--preview OUT writes, per frame, PNGs of the beauty, flame and sparks layers tone-mapped
with 1 - exp(-x), of the alpha, and in 3D of the depth (near white, far black), to look
at the layers as a compositor sees them.

Prints one summary line per run (per DIR); exits 1 with the first problem found, 2 on
bad usage.
"""

import json
import re
import struct
import sys
import zlib
from pathlib import Path

import numpy as np

try:
    import OpenEXR
except ImportError:  # pragma: no cover - the check needs the library
    sys.exit("check_exr: the OpenEXR Python package is not installed (pip install OpenEXR)")

COLOUR_2D = ["A", "B", "G", "R", "flame.B", "flame.G", "flame.R",
             "sparks.A", "sparks.B", "sparks.G", "sparks.R"]
COLOUR_3D = sorted(COLOUR_2D + ["flame.A"])
FRAME = re.compile(r"^frame_(\d{5})\.exr$")


class Mismatch(Exception):
    """A frame that is not what the frames must be."""


def png_size(path):
    """Width and height of a PNG, from its IHDR chunk."""
    data = path.read_bytes()[:24]
    if data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        raise Mismatch(f"{path}: not a PNG")
    return struct.unpack(">II", data[16:24])


def png_rgb(path):
    """The 8-bit RGB pixels of a PNG of colour type 2 (as the frames are), rows top first."""
    data = path.read_bytes()
    pos, idat, width, height = 8, [], 0, 0
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if (depth, colour, interlace) != (8, 2, 0):
                raise Mismatch(f"{path}: not an 8-bit RGB non-interlaced PNG")
        elif kind == b"IDAT":
            idat.append(body)
        pos += 12 + length
    raw = np.frombuffer(zlib.decompress(b"".join(idat)), dtype=np.uint8)
    stride = width * 3
    rows = raw.reshape(height, stride + 1)
    out = np.zeros((height, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.int32)
    for y in range(height):
        kind, line = rows[y, 0], rows[y, 1:].astype(np.int32)
        if kind == 0:
            cur = line
        elif kind == 1:  # Sub: each byte adds the one a pixel before, per channel
            cur = line.reshape(width, 3)
            cur = (np.cumsum(cur, axis=0) % 256).reshape(stride)
        elif kind == 2:  # Up
            cur = (line + prev) % 256
        elif kind in (3, 4):  # Average, Paeth: byte by byte
            cur = np.zeros(stride, dtype=np.int32)
            for i in range(stride):
                a = int(cur[i - 3]) if i >= 3 else 0
                b = int(prev[i])
                if kind == 3:
                    pred = (a + b) // 2
                else:
                    c = int(prev[i - 3]) if i >= 3 else 0
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[i] = (int(line[i]) + pred) % 256
        else:
            raise Mismatch(f"{path}: row {y} has an unknown filter {kind}")
        out[y] = cur
        prev = cur.astype(np.int32)
    return out.reshape(height, width, 3)


def write_png(path, rgb):
    """Writes an 8-bit RGB (h, w, 3) array as a PNG."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def read_new(path):
    """(channels {name: (type name, array)}, data window, display window) with OpenEXR.File."""
    with OpenEXR.File(str(path), separate_channels=True) as f:
        if len(f.parts) != 1:
            raise Mismatch(f"{path}: {len(f.parts)} parts, frames have one")
        header = f.parts[0].header
        channels = {}
        for name, c in f.parts[0].channels.items():
            kind = {np.dtype(np.float16): "HALF", np.dtype(np.float32): "FLOAT",
                    np.dtype(np.uint32): "UINT"}[c.pixels.dtype]
            channels[name] = (kind, np.array(c.pixels))
        box = lambda b: (tuple(int(v) for v in b[0]), tuple(int(v) for v in b[1]))  # noqa: E731
        return channels, box(header["dataWindow"]), box(header["displayWindow"])


def read_old(path):
    """As read_new, with the classic OpenEXR.InputFile API."""
    import Imath

    f = OpenEXR.InputFile(str(path))
    header = f.header()
    dw, disp = header["dataWindow"], header["displayWindow"]
    width, height = dw.max.x - dw.min.x + 1, dw.max.y - dw.min.y + 1
    channels = {}
    for name, c in header["channels"].items():
        kind = str(c.type)
        dtype = {"HALF": np.float16, "FLOAT": np.float32, "UINT": np.uint32}[kind]
        pixels = np.frombuffer(f.channel(name, c.type), dtype=dtype).reshape(height, width)
        channels[name] = (kind, pixels)
    f.close()
    del Imath
    box = lambda b: ((b.min.x, b.min.y), (b.max.x, b.max.y))  # noqa: E731
    return channels, box(dw), box(disp)


def tone(x):
    """8-bit display values of linear light: round(255 (1 - exp(-x)))."""
    return np.rint(np.clip(-np.expm1(-np.maximum(x, 0.0)), 0.0, 1.0) * 255.0).astype(np.int32)


def check_frame(path, three_d, read, preview):
    """Checks one frame; returns (width, height, max beauty, max beauty error, max PNG error)."""
    channels, data_window, display_window = read(path)
    want = COLOUR_3D + ["depth.Z"] if three_d else COLOUR_2D
    names = sorted(channels)
    if names != sorted(want):
        missing = sorted(set(want) - set(names))
        extra = sorted(set(names) - set(want))
        raise Mismatch(f"{path}: channels {names}: missing {missing}, unexpected {extra}"
                       f" ({'3D' if three_d else '2D'} frames)")
    for name, (kind, _) in channels.items():
        expected = "FLOAT" if name == "depth.Z" else "HALF"
        if kind != expected:
            raise Mismatch(f"{path}: channel {name} is {kind}, expected {expected}")
    (x0, y0), (x1, y1) = data_window
    width, height = x1 - x0 + 1, y1 - y0 + 1
    if (x0, y0) != (0, 0) or display_window != data_window:
        raise Mismatch(f"{path}: data window {data_window}, display window {display_window}")
    png = path.with_suffix(".png")
    if png.exists() and png_size(png) != (width, height):
        raise Mismatch(f"{path}: {width} x {height}, its PNG is {png_size(png)[0]} x {png_size(png)[1]}")
    v = {name: pixels.astype(np.float64) for name, (_, pixels) in channels.items()}
    for name, (_, pixels) in channels.items():
        if not np.all(np.isfinite(pixels)):
            raise Mismatch(f"{path}: channel {name} holds {np.count_nonzero(~np.isfinite(pixels))} NaN or infinite samples")
    for name in ("A", "sparks.A", "flame.A"):
        if name in v and (v[name].min() < 0.0 or v[name].max() > 1.0):
            raise Mismatch(f"{path}: {name} outside [0, 1]: {v[name].min()} .. {v[name].max()}")
    if three_d and not v["depth.Z"].min() > 0.0:
        raise Mismatch(f"{path}: depth.Z reaches {v['depth.Z'].min()}, depth is positive")
    # Each of beauty, flame and sparks is rounded to half once: 2^-11 relative each.
    worst = 0.0
    for c in "RGB":
        b, f, s = v[c], v[f"flame.{c}"], v[f"sparks.{c}"]
        err = np.abs(b - (f + s))
        tol = 2.0 ** -10 * np.maximum(np.abs(b), np.abs(f) + np.abs(s)) + 2.0 ** -24
        bad = err > tol
        if bad.any():
            y, x = np.argwhere(bad)[0]
            raise Mismatch(f"{path}: pixel ({x}, {y}) {c} = {b[y, x]}, flame + sparks = {f[y, x] + s[y, x]}")
        worst = max(worst, float((err / np.maximum(np.abs(b), 2.0 ** -14)).max()))
    flame_a = v["flame.A"] if three_d else 0.0
    alpha = 1.0 - (1.0 - flame_a) * (1.0 - v["sparks.A"])
    bad = np.abs(v["A"] - alpha) > 2.0 ** -10 + 2.0 ** -24
    if bad.any():
        y, x = np.argwhere(bad)[0]
        raise Mismatch(f"{path}: pixel ({x}, {y}) A = {v['A'][y, x]}, the flame's and sparks' give {alpha[y, x]}")
    beauty = np.stack([v["R"], v["G"], v["B"]], axis=-1)
    png_err = None
    if png.exists():
        shown = png_rgb(png).astype(np.int32)
        diff = np.abs(tone(beauty) - shown)
        png_err = int(diff.max())
        if png_err > 1:
            y, x, c = np.argwhere(diff == png_err)[0]
            raise Mismatch(f"{path}: pixel ({x}, {y}) channel {'RGB'[c]}: the PNG shows {shown[y, x, c]},"
                           f" 1 - exp(-beauty) gives {tone(beauty)[y, x, c]} (beauty {beauty[y, x, c]})")
    if preview is not None:
        stem = path.stem
        layer = lambda p: np.stack([v[f"{p}R"], v[f"{p}G"], v[f"{p}B"]], axis=-1)  # noqa: E731
        write_png(preview / f"{stem}_beauty.png", tone(beauty).astype(np.uint8))
        write_png(preview / f"{stem}_flame.png", tone(layer("flame.")).astype(np.uint8))
        write_png(preview / f"{stem}_sparks.png", tone(layer("sparks.")).astype(np.uint8))
        a = np.rint(v["A"] * 255.0).astype(np.uint8)
        write_png(preview / f"{stem}_alpha.png", np.stack([a, a, a], axis=-1))
        if three_d:
            z = v["depth.Z"]
            near = z < 1e9
            d = np.zeros_like(z)
            if near.any():
                lo, hi = z[near].min(), z[near].max()
                d[near] = 1.0 - 0.8 * (z[near] - lo) / max(hi - lo, 1e-6)
            g = np.rint(d * 255.0).astype(np.uint8)
            write_png(preview / f"{stem}_depth.png", np.stack([g, g, g], axis=-1))
    return width, height, float(beauty.max()), worst, png_err


def dimension(run, flag):
    """True for a 3D run: --3d / --2d, else run.json's scene.fluid.nz."""
    if flag is not None:
        return flag
    meta = run / "run.json"
    if not meta.exists():
        raise Mismatch(f"{run}: no run.json to tell 2D from 3D: pass --2d or --3d")
    scene = json.loads(meta.read_text()).get("scene", {})
    return scene.get("fluid", {}).get("nz") is not None


def check_run(run, flag, preview, classic=False):
    """Checks every frame of one run; returns its summary line."""
    frames = sorted(p for p in (run / "frames").glob("frame_*.exr") if FRAME.match(p.name))
    if not frames:
        raise Mismatch(f"{run}: no frames/frame_NNNNN.exr")
    three_d = dimension(run, flag)
    read = read_new if hasattr(OpenEXR, "File") and not classic else read_old
    if preview is not None:
        preview.mkdir(parents=True, exist_ok=True)
    results = [check_frame(p, three_d, read, preview) for p in frames]
    sizes = {(w, h) for w, h, *_ in results}
    if len(sizes) != 1:
        raise Mismatch(f"{run}: frames of several sizes {sorted(sizes)}")
    hottest = max(r[2] for r in results)
    if not hottest > 1.0:
        raise Mismatch(f"{run}: the beauty never exceeds 1 (max {hottest}): the frames are not HDR")
    (w, h), = sizes
    worst = max(r[3] for r in results)
    pngs = [r[4] for r in results if r[4] is not None]
    png = f", PNG = 1 - exp(-beauty) within {max(pngs)} step(s) in {len(pngs)}" if pngs else ", no PNG"
    api = "OpenEXR.File" if read is read_new else "OpenEXR.InputFile"
    return (f"check_exr: {run}: {len(frames)} frames {w}x{h} {'3D' if three_d else '2D'} ok ({api}): "
            f"channels R,G,B,A flame.* sparks.*{' depth.Z (float)' if three_d else ''}, half colour, "
            f"max beauty {hottest:.3g}, beauty = flame + sparks to {worst:.1e} relative{png}")


def main(argv):
    args, flag, preview, classic = [], None, None, False
    it = iter(argv)
    for a in it:
        if a == "--2d":
            flag = False
        elif a == "--3d":
            flag = True
        elif a == "--classic":
            classic = True
        elif a == "--preview":
            preview = Path(next(it, ""))
        elif a.startswith("-"):
            print(__doc__, file=sys.stderr)
            return 2
        else:
            args.append(a)
    if not args or preview == Path(""):
        print(__doc__, file=sys.stderr)
        return 2
    for run in args:
        try:
            out = None if preview is None else (preview / Path(run).name if len(args) > 1 else preview)
            print(check_run(Path(run), flag, out, classic), flush=True)
        except Mismatch as e:
            print(f"check_exr: FAILED: {e}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
