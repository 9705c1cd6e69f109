"""Convert TrueColor xwd screenshots (24 or 32 bits per pixel) to one PNG.

    xwd2png.py ROOT.xwd OUT.png [WINDOW.xwd X Y ...]
    xwd2png.py --field N DIALOG.xwd       # prints "x y" of the N-th text field (0 = first) of a dialog

ROOT.xwd is ``xwd -root``; every following triple is a window captured alone (``xwd -id``) and its
absolute position, pasted over the root image in the order given (bottom-most first). Under Xvfb,
MeshLab's menus and dialogs read back black from the root window while their own capture is right,
so gui_smoke.sh composes its screenshots this way.
"""

import struct
import sys

import cv2
import numpy as np


def read_xwd(path: str) -> np.ndarray:
    """Pixels of an xwd file as a (height, width, 3) uint8 BGR array."""
    with open(path, "rb") as fh:
        data = fh.read()
    h = struct.unpack(">25I", data[:100])
    header_size, width, height, byte_order = h[0], h[4], h[5], h[7]
    bpp, bpl, ncolors = h[11], h[12], h[19]
    if bpp not in (24, 32):
        raise SystemExit(f"{path}: {bpp} bits per pixel, only 24 and 32 are supported")
    c = bpp // 8
    start = header_size + 12 * ncolors
    px = np.frombuffer(data, dtype=np.uint8, count=height * bpl, offset=start).reshape(height, bpl)
    px = px[:, : c * width].reshape(height, width, c)
    # LSBFirst: B, G, R(, X) in memory; MSBFirst: (X,) R, G, B
    bgr = px[..., :3] if byte_order == 0 else px[..., c - 1 : c - 4 : -1]
    return np.ascontiguousarray(bgr)


def compose(root: np.ndarray, windows: list[tuple[np.ndarray, int, int]]) -> np.ndarray:
    """Paste each (image, x, y) over a copy of ``root``, clipped to the screen."""
    out = root.copy()
    H, W = out.shape[:2]
    for img, x, y in windows:
        h, w = img.shape[:2]
        x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, W), min(y + h, H)
        if x1 > x0 and y1 > y0:
            out[y0:y1, x0:x1] = img[y0 - y : y1 - y, x0 - x : x1 - x]
    return out


def text_fields(img: np.ndarray, min_white: int = 60) -> list[tuple[int, int]]:
    """Points (x, y) inside the white text boxes of a Qt dialog, top to bottom.

    A text box (QLineEdit, spin box) is a run of rows 15 to 40 pixels high with at least
    ``min_white`` pure white pixels each (its text does not take that many); the dialog's background,
    labels and buttons are not white. The point is 20 pixels into the box's left end (the first white
    stretch of 20 pixels or more), at its middle row. The parameter rows of a MeshLab filter dialog
    sit below its help text, at heights that depend on the text, so gui_smoke.sh finds them here
    instead of at fixed offsets.
    """
    white = np.all(img >= 250, axis=2)
    counts = white.sum(axis=1)
    out, y = [], 0
    while y < len(counts):
        if counts[y] < min_white:
            y += 1
            continue
        y0 = y
        while y < len(counts) and counts[y] >= min_white:
            y += 1
        if 15 <= y - y0 <= 40:
            ym = (y0 + y) // 2
            row = np.concatenate([[False], white[ym], [False]]).astype(np.int8)
            starts, ends = np.flatnonzero(np.diff(row) == 1), np.flatnonzero(np.diff(row) == -1)
            long = [a for a, b in zip(starts, ends, strict=True) if b - a >= 20]  # not the 1-pixel frame
            out.append((int(long[0]) + 20 if long else int(np.argmax(white[ym])) + 20, ym))
    return out


def main(argv: list[str]) -> None:
    if len(argv) == 3 and argv[0] == "--field":
        fields = text_fields(read_xwd(argv[2]))
        n = int(argv[1])
        if n >= len(fields):
            raise SystemExit(f"{argv[2]}: no text field {n} (found {len(fields)})")
        sys.stdout.write(f"{fields[n][0]} {fields[n][1]}\n")
        return
    if len(argv) < 2 or (len(argv) - 2) % 3:
        raise SystemExit(__doc__)
    root, dst, rest = argv[0], argv[1], argv[2:]
    windows = [(read_xwd(rest[i]), int(rest[i + 1]), int(rest[i + 2])) for i in range(0, len(rest), 3)]
    cv2.imwrite(dst, compose(read_xwd(root), windows), [cv2.IMWRITE_PNG_COMPRESSION, 9])


if __name__ == "__main__":
    main(sys.argv[1:])
