"""The `.sgim` single-file container, version 4 (byte layout in docs/format.md).

A file is a fixed header, the rest package, then self-contained segments, then an end record::

    header | manifest member | rest members ... | REND | (SEGM | stream members ...)* | SEND

Every member record carries its name, section, size and two CRC-32s (record header, data). The
rest-end record ``REND`` holds the rest digest, a SHA-256 over every byte before it. Each segment
header ``SEGM`` gives the segment's number, first frame, frame count, member count and byte size,
and its digest: SHA-256 of the rest digest, the segment's bytes and its header fields, so a segment
is bound to its file's rest package and its place, and is verified on its own. The end record
``SEND`` counts the segments and holds a digest over the rest digest and every segment digest.

Integrity is per part, so a file cut off mid-way (the normal failure of a network) still serves
the segments before the cut: opening reads and verifies the rest package in full, then hops over
the segment headers (a few dozen bytes each, no segment data). A segment's bytes are read and
verified the first time one of its members is asked for (`segment(i)`), so the DT video's
demuxer, which seeks, only ever sees verified bytes and a reader of frames A:B touches only the
rest package and the segments it needs (`bytes_read` counts what the reader requested). A missing
tail is reported by `complete` / `tail_error` and by a FormatError when a segment past it is asked
for. Every failure is one `FormatError` naming the file. Container versions 1 and 2 (whole-file
digest, no segments) are refused with a message saying so.

Writing goes to a temporary file in the target folder (`skingim.outputs` naming, umask
permissions), renamed over `path` on a successful close; members can be written in pieces
(`add_stream`) so that a large video is never held twice.
"""

from __future__ import annotations

import hashlib
import io
import json
import lzma
import os
import struct
import tempfile
import zlib
from typing import BinaryIO

from skingim.errors import FormatError, SkingimError

__all__ = ["ContainerReader", "ContainerWriter", "Segment", "MAGIC", "VERSION"]

MAGIC = b"\x89SGIM\r\n\x1a"  # 8 bytes; the high bit and CR LF / ^Z catch text-mode transfers
VERSION = (4, 0)  # (major, minor): a reader accepts its own major and any minor, and major 3
# major 4: the manifest member is the manifest's JSON as one .xz stream (major 3: the JSON itself)
READS = (3, 4)
MANIFEST_VERSION = 1
SECTION_MANIFEST, SECTION_REST, SECTION_STREAM = 0, 1, 2
SECTIONS = {"rest": SECTION_REST, "stream": SECTION_STREAM}
def _xz(data: bytes) -> bytes:
    """The manifest's JSON as one .xz stream (lzma2, preset 9 extreme, CRC-64 check, as every lzma member)."""
    return lzma.compress(data, format=lzma.FORMAT_XZ, preset=9 | lzma.PRESET_EXTREME)


_SECTION_NAMES = {SECTION_MANIFEST: "manifest", SECTION_REST: "rest", SECTION_STREAM: "stream"}

_HEADER = struct.Struct("<8sHHI")  # magic, major, minor, flags; then crc32
_REC = struct.Struct("<4sBBHQ")  # tag, section, reserved, name length, data size; name; crc32
_END = struct.Struct("<4sIQ32s")  # tag, segment count, file size, digest of all digests; then crc32
_REND = struct.Struct("<4sI32s")  # tag, rest member count, rest digest; then crc32
_SEGM = struct.Struct("<4sIIIIQ32s")  # tag, index, first frame, frames, members, body size, digest; crc32
_SEG_FIELDS = struct.Struct("<IIIIQ")
_CRC = struct.Struct("<I")
HEADER_SIZE = _HEADER.size + 4
END_SIZE = _END.size + 4
REND_SIZE = _REND.size + 4
SEGM_SIZE = _SEGM.size + 4
REC_TAG, END_TAG, REND_TAG, SEGM_TAG = b"MEMB", b"SEND", b"REND", b"SEGM"
MAX_NAME = 255
MAX_MANIFEST = 64 << 20
MAX_MEMBERS = 4096
_CHUNK = 1 << 20
_KEEP = 16 << 20  # rest members up to this size are kept from the opening pass until first read


def _crc(data: bytes, value: int = 0) -> int:
    return zlib.crc32(data, value) & 0xFFFFFFFF


def _check_name(name: str) -> bytes:
    if not isinstance(name, str):
        raise SkingimError(f"member name must be a str, got {type(name).__name__}")
    b = name.encode("utf-8")
    if not 1 <= len(b) <= MAX_NAME:
        raise SkingimError(f"member name {name!r}: 1..{MAX_NAME} UTF-8 bytes expected")
    return b


def _segment_digest(sha, index: int, first: int, frames: int, members: int, size: int) -> bytes:
    """Finish a segment's SHA-256 (started with the rest digest, fed the segment's bytes) with its
    header fields."""
    sha.update(_SEG_FIELDS.pack(index, first, frames, members, size))
    return sha.digest()


def _all_digest(rest: bytes, segments: list[bytes]) -> bytes:
    return hashlib.sha256(rest + b"".join(segments)).digest()


class Segment:
    """One segment of a file: its number, frames [first, first + frames), the byte range of its
    header and records (`start`, `size`), its member count and its digest."""

    __slots__ = ("index", "first", "frames", "members", "start", "size", "body", "digest")

    def __init__(self, index, first, frames, members, start, body, digest):
        self.index, self.first, self.frames, self.members = index, first, frames, members
        self.start, self.body, self.digest = start, body, digest
        self.size = SEGM_SIZE + body

    @property
    def stop(self) -> int:
        return self.first + self.frames


class _MemberWriter(io.RawIOBase):
    """Writable, seekable view of one member being written; the CRC is computed on close."""

    def __init__(self, owner: ContainerWriter, name: str, section: int):
        super().__init__()
        self._owner = owner
        self._name = name
        self._section = section
        fh = owner._fh
        nb = _check_name(name)
        self._rec_start = fh.tell()
        fh.write(_REC.pack(REC_TAG, section, 0, len(nb), 0) + nb + b"\0\0\0\0")  # patched on close
        self._data_start = fh.tell()
        self._end = 0  # bytes written (high-water mark, relative to data start)
        self._pos = 0

    def writable(self):
        return True

    def seekable(self):
        return True

    def readable(self):
        return False

    def tell(self):
        return self._pos

    def seek(self, offset, whence=io.SEEK_SET):
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self._pos, io.SEEK_END: self._end}[whence]
        pos = base + offset
        if pos < 0:
            raise ValueError("negative seek position")
        self._pos = pos
        return pos

    def write(self, b):
        if self.closed:
            raise ValueError("member already closed")
        b = bytes(b)
        fh = self._owner._fh
        if self._pos > self._end:  # writing past the end: zero-fill the gap
            fh.seek(self._data_start + self._end)
            fh.write(b"\0" * (self._pos - self._end))
        fh.seek(self._data_start + self._pos)
        fh.write(b)
        self._pos += len(b)
        self._end = max(self._end, self._pos)
        return len(b)

    def close(self):
        if self.closed:
            return
        fh = self._owner._fh
        fh.flush()
        # CRC over the member's bytes as they are in the file (the muxer may have seeked back); the
        # file digest takes the finished record, in file order (members are closed in order).
        nb = self._name.encode("utf-8")
        head = _REC.pack(REC_TAG, self._section, 0, len(nb), self._end) + nb
        head += _CRC.pack(_crc(head))
        sha = self._owner._sha
        sha.update(head)
        crc = 0
        fh.seek(self._data_start)
        left = self._end
        while left:
            chunk = fh.read(min(_CHUNK, left))
            if not chunk:
                raise SkingimError(f"{self._owner.path}: member {self._name!r} shrank while written")
            crc = _crc(chunk, crc)
            sha.update(chunk)
            left -= len(chunk)
        fh.seek(self._data_start + self._end)
        fh.write(_CRC.pack(crc))
        sha.update(_CRC.pack(crc))
        fh.seek(self._rec_start)
        fh.write(head)
        fh.seek(0, io.SEEK_END)
        self._owner._finish_member(self._name, self._section, self._end)
        super().close()


class ContainerWriter:
    """Write a `.sgim` file: the manifest, the rest-pose members, then segments of stream members.

    Parameters
    ----------
    path : str or PathLike, the output file (replaced atomically on a successful `close`).
    manifest : dict, JSON-serializable. Recognised keys are documented in docs/format.md; a key
        "members" (list of rest member names) makes `close` (and every reader) require those
        members. The key "manifest_version" is set to 1 if absent.

    Stream members are written inside segments: `begin_segment(first, frames)`, the members,
    `end_segment()` (or the next `begin_segment` / `close`). Use as a context manager; on an
    exception inside the block nothing is written.
    """

    def __init__(self, path, manifest: dict):
        if not isinstance(manifest, dict):
            raise SkingimError("manifest must be a dict")
        manifest = dict(manifest)
        manifest.setdefault("manifest_version", MANIFEST_VERSION)
        try:
            text = json.dumps(manifest, sort_keys=True, separators=(",", ":"), allow_nan=False)
        except (TypeError, ValueError) as e:
            raise SkingimError(f"manifest is not JSON-serializable: {e}") from None
        self.path = os.fspath(path)
        self.manifest = manifest
        from skingim.outputs import temp_prefix

        folder = os.path.dirname(os.path.abspath(self.path))
        fd, self._tmp = tempfile.mkstemp(prefix=temp_prefix(os.path.basename(self.path)), suffix=".tmp",
                                         dir=folder)
        self._fh = os.fdopen(fd, "w+b")
        self._names: list[str] = []
        self._sizes: dict[str, int] = {}
        self._open_member: _MemberWriter | None = None
        self._rest_digest: bytes | None = None
        self._seg: dict | None = None  # the open segment
        self._seg_digests: list[bytes] = []
        self._frames = 0  # frames of the segments written so far
        head = _HEADER.pack(MAGIC, VERSION[0], VERSION[1], 0)
        head += _CRC.pack(_crc(head))
        self._fh.write(head)
        self._sha = hashlib.sha256(head)  # the rest digest, then each segment's
        m = _MemberWriter(self, "manifest", SECTION_MANIFEST)
        self._open_member = m
        m.write(_xz(text.encode("utf-8")))
        m.close()

    def _finish_member(self, name, section, size):
        self._open_member = None
        if section != SECTION_MANIFEST:
            self._names.append(name)
            self._sizes[name] = size
            if self._seg is not None:
                self._seg["members"] += 1

    def _close_member(self):
        if self._open_member is not None:
            self._open_member.close()

    def _end_rest(self):
        """Write the rest-end record (rest digest) once, before the first segment."""
        if self._rest_digest is not None:
            return
        self._close_member()
        rec = struct.pack("<4sI", REND_TAG, len(self._names))
        self._sha.update(rec)
        self._rest_digest = self._sha.digest()
        rec = _REND.pack(REND_TAG, len(self._names), self._rest_digest)
        self._fh.write(rec + _CRC.pack(_crc(rec)))

    def begin_segment(self, first: int, frames: int) -> None:
        """Start segment number len(segments) holding frames [first, first + frames); frames follow
        on from the previous segment."""
        self._check_open()
        expected = self._frames + (self._seg["frames"] if self._seg is not None else 0)
        if first != expected or frames < 1:
            raise SkingimError(f"{self.path}: segment frames {first}:{first + frames} do not follow "
                               f"frame {expected}")
        self.end_segment()
        self._end_rest()
        self._seg = {"index": len(self._seg_digests), "first": int(first), "frames": int(frames),
                     "members": 0, "start": self._fh.tell()}
        self._fh.write(b"\0" * SEGM_SIZE)  # patched by end_segment
        self._sha = hashlib.sha256(self._rest_digest)

    def end_segment(self) -> None:
        """Finish the open segment (if any): patch its header with its size and digest."""
        seg = self._seg
        if seg is None:
            return
        self._close_member()
        fh = self._fh
        body = fh.tell() - seg["start"] - SEGM_SIZE
        digest = _segment_digest(self._sha, seg["index"], seg["first"], seg["frames"], seg["members"], body)
        rec = _SEGM.pack(SEGM_TAG, seg["index"], seg["first"], seg["frames"], seg["members"], body, digest)
        fh.seek(seg["start"])
        fh.write(rec + _CRC.pack(_crc(rec)))
        fh.seek(0, io.SEEK_END)
        self._seg_digests.append(digest)
        self._frames += seg["frames"]
        self._seg = None

    def _check_open(self):
        if self._fh is None:
            raise SkingimError(f"{self.path}: container already closed")

    def _begin(self, name: str, section: str) -> int:
        self._check_open()
        if self._open_member is not None:
            raise SkingimError(f"{self.path}: member {self._open_member._name!r} is still open")
        if section not in SECTIONS:
            raise SkingimError(f"section must be 'rest' or 'stream', got {section!r}")
        _check_name(name)
        if name == "manifest" or name in self._sizes:
            raise SkingimError(f"{self.path}: duplicate member name {name!r}")
        sec = SECTIONS[section]
        if sec == SECTION_REST and self._rest_digest is not None:
            raise SkingimError(f"{self.path}: rest member {name!r} added after stream members")
        if sec == SECTION_STREAM and self._seg is None:
            raise SkingimError(f"{self.path}: stream member {name!r} outside a segment (begin_segment)")
        return sec

    def add(self, name: str, data: bytes, section: str = "rest") -> None:
        """Add a member holding `data` (bytes-like) to the "rest" package or the open segment."""
        m = self.add_stream(name, section)
        m.write(data)
        m.close()

    def add_stream(self, name: str, section: str = "stream") -> BinaryIO:
        """Open a member for writing in pieces; returns a seekable writable file object.

        Close it (or use it as a context manager) before adding the next member.
        """
        sec = self._begin(name, section)
        self._open_member = _MemberWriter(self, name, sec)
        return self._open_member

    def close(self) -> None:
        """Finish the last segment, write the end record, check the promised members, and rename
        into place."""
        if self._fh is None:
            return
        try:
            self.end_segment()
            self._end_rest()
            missing = [n for n in self.manifest.get("members", []) if n not in self._sizes]
            if missing:
                raise SkingimError(f"{self.path}: manifest lists members never added: {missing}")
            size = self._fh.tell() + END_SIZE
            end = _END.pack(END_TAG, len(self._seg_digests), size,
                            _all_digest(self._rest_digest, self._seg_digests))
            self._fh.write(end + _CRC.pack(_crc(end)))
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()
            self._fh = None
            from skingim.outputs import apply_umask

            apply_umask(self._tmp)
            os.replace(self._tmp, self.path)
        except BaseException:
            self.abort()
            raise

    def abort(self) -> None:
        """Discard everything written (the target file is left untouched)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        if os.path.exists(self._tmp):
            os.unlink(self._tmp)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False


class _MemberReader(io.RawIOBase):
    """Read-only, seekable view of one member whose data the reader has already verified."""

    def __init__(self, reader: ContainerReader, name: str, start: int, size: int):
        super().__init__()
        self._r, self._name, self._start, self._size = reader, name, start, size
        self._pos = 0

    def readable(self):
        return True

    def seekable(self):
        return True

    def tell(self):
        return self._pos

    def seek(self, offset, whence=io.SEEK_SET):
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self._pos, io.SEEK_END: self._size}.get(whence)
        if base is None:  # e.g. FFmpeg's AVSEEK_SIZE probe: not a position
            return self._pos
        # A seek before the start lands on the start: a demuxer probing a damaged stream may ask,
        # and an exception raised inside PyAV's I/O callback is printed to stderr, not raised.
        self._pos = max(0, base + offset)
        return self._pos

    def readinto(self, b):
        n = max(0, min(len(b), self._size - self._pos))
        if n == 0:
            return 0
        data = self._r._fetch(self._start + self._pos, n)
        if len(data) != n:
            raise FormatError(f"{self._r.path}: member {self._name!r} truncated")
        b[:n] = data
        self._pos += n
        return n


class ContainerReader:
    """Read a `.sgim` file (container version 4, or 3 whose manifest is plain JSON).

    Opening reads and verifies the rest package (header, manifest, rest members: every CRC-32 and
    the rest digest), then walks the segment headers without reading segment data. A segment is
    read and verified by `segment(i)` (its digest and every member's CRC-32) the first time it is
    needed; `read` / `open_stream` of its members then work. A file cut off inside the segments
    opens: `complete` is False, `tail_error` says where it ends, and `segments` lists the whole
    segments before the cut. Any other failure is a FormatError naming the file.

    Attributes
    ----------
    path : str
    version : (major, minor)
    manifest : dict (already verified)
    digest : hex SHA-256 of the rest package (identifies the animation's static part)
    segments : list of `Segment` (the whole ones, in order)
    complete : bool, the end record was found and matches the segments
    tail_error : str or None, why the segments end early
    bytes_read : bytes requested from the file so far (the rest package, segment headers, and the
        segments verified)
    """

    def __init__(self, path):
        self.path = os.fspath(path)
        try:
            self._fh = open(self.path, "rb")  # noqa: SIM115 - closed in close()
        except OSError as e:
            raise FormatError(f"{self.path}: cannot open ({e.strerror})") from None
        try:
            self._index: dict[str, tuple[int, int, int, int]] = {}  # name -> (section, start, size, crc)
            self._order: list[str] = []
            self._seg_names: dict[int, list[str]] = {}  # verified segments -> member names
            self._kept: dict[str, bytes] = {}  # rest members read on open, until first read
            self._cache: tuple[int, bytes] = (0, b"")  # (file offset, bytes) of the last segment read
            self.bytes_read = 0
            self._fsize = os.fstat(self._fh.fileno()).st_size
            self._scan_rest()
            self._scan_segments()
            self._read_manifest()
        except BaseException:
            self._fh.close()
            raise

    def _fail(self, msg: str):
        raise FormatError(f"{self.path}: {msg}")

    def _read_exact(self, n: int, what: str) -> bytes:
        b = self._fh.read(n)
        self.bytes_read += len(b)
        if len(b) != n:
            self._fail(f"truncated file (inside {what})")
        return b

    def _scan_rest(self):
        """Read the header and the rest package in one pass, checking every CRC and the rest digest."""
        fh = self._fh
        head = fh.read(HEADER_SIZE)
        self.bytes_read += len(head)
        if len(head) < 8 or head[:8] != MAGIC:
            self._fail("not an .sgim file (wrong magic)")
        if len(head) != HEADER_SIZE:
            self._fail("truncated file (inside the header)")
        magic, major, minor, flags = _HEADER.unpack(head[:-4])
        if _CRC.unpack(head[-4:])[0] != _crc(head[:-4]):
            self._fail("header fails its checksum (corrupted)")
        if major in (1, 2):
            self._fail(f"container version {major}.{minor} has no segments (this reader: "
                       f"{VERSION[0]}.x); encode the source again with this skingim")
        if major not in READS:
            self._fail(f"unsupported container version {major}.{minor} (this reader: "
                       f"{' and '.join(f'{v}.x' for v in READS)})")
        if flags != 0:
            self._fail(f"unknown header flags {flags:#x}")
        self.version = (major, minor)
        sha = hashlib.sha256(head)
        pos = HEADER_SIZE
        while True:
            tag = self._read_exact(4, f"the rest package at byte {pos}")
            if tag == REND_TAG:
                rec = tag + self._read_exact(REND_SIZE - 4, "the rest-end record")
                _, count, digest = _REND.unpack(rec[:-4])
                if _CRC.unpack(rec[-4:])[0] != _crc(rec[:-4]):
                    self._fail("rest-end record fails its checksum (corrupted)")
                if count != len(self._order):
                    self._fail(f"rest-end record counts {count} members, found {len(self._order)}")
                sha.update(rec[:8])
                if sha.digest() != digest:
                    self._fail("rest digest does not match (a member copied from another file, a "
                               "member dropped, or the manifest edited)")
                self._rest_digest, self.digest = digest, digest.hex()
                self._rest_end = pos + REND_SIZE
                break
            if tag != REC_TAG:
                self._fail(f"bad record tag {tag!r} at byte {pos} (corrupted)")
            name, section, start, size, _raw = self._record(tag, pos, sha)
            first = not self._order and "manifest" not in self._index
            if first != (section == SECTION_MANIFEST) or (first and name != "manifest"):
                self._fail("the first member must be the manifest, and only the first")
            if section == SECTION_STREAM:
                self._fail(f"member {name!r}: stream member before the rest-end record")
            if name in self._index:
                self._fail(f"duplicate member {name!r}")
            if len(self._order) >= MAX_MEMBERS:
                self._fail(f"more than {MAX_MEMBERS} members")
            if name == "manifest" and size > MAX_MANIFEST:
                self._fail("manifest larger than 64 MiB")
            c, left, parts = 0, size, []
            while left:
                chunk = self._read_exact(min(_CHUNK, left), f"member {name!r}")
                c = _crc(chunk, c)
                sha.update(chunk)
                left -= len(chunk)
                if size <= _KEEP:
                    parts.append(chunk)
            if size <= _KEEP:
                self._kept[name] = b"".join(parts)
            crc = self._read_exact(4, f"member {name!r}")
            sha.update(crc)
            if _CRC.unpack(crc)[0] != c:
                self._fail(f"member {name!r} fails its checksum (corrupted)")
            self._index[name] = (section, start, size, c)
            if section != SECTION_MANIFEST:
                self._order.append(name)
            pos = start + size + 4

    def _record(self, tag: bytes, pos: int, sha, buf: bytes | None = None):
        """Parse one member record header at `pos` (from the file, or from `buf` at offset 0)."""
        if buf is None:
            rest = self._read_exact(_REC.size - 4, f"the record header at byte {pos}")
        else:
            rest = buf[4:_REC.size]
        _, section, reserved, nlen, size = _REC.unpack(tag + rest)
        if nlen < 1 or nlen > MAX_NAME:
            self._fail(f"bad member name length {nlen} at byte {pos} (corrupted)")
        if buf is None:
            nb = self._read_exact(nlen, f"the record header at byte {pos}")
            ch = self._read_exact(4, f"the record header at byte {pos}")
        else:
            nb, ch = buf[_REC.size:_REC.size + nlen], buf[_REC.size + nlen:_REC.size + nlen + 4]
        raw = tag + rest + nb + ch
        if len(ch) != 4 or _CRC.unpack(ch)[0] != _crc(tag + rest + nb):
            self._fail(f"record header at byte {pos} fails its checksum (corrupted)")
        if reserved != 0 or section not in _SECTION_NAMES:
            self._fail(f"record at byte {pos}: bad section {section} / reserved {reserved}")
        try:
            name = nb.decode("utf-8")
        except UnicodeDecodeError:
            self._fail(f"record at byte {pos}: member name is not UTF-8")
        start = pos + _REC.size + nlen + 4
        if start + size + 4 > self._fsize:
            self._fail(f"truncated file (member {name!r} needs {size} bytes)")
        if sha is not None:
            sha.update(raw)
        return name, section, start, size, raw

    def _scan_segments(self):
        """Walk the segment headers (not their data) up to the end record or the cut."""
        fh, fsize = self._fh, self._fsize
        self.segments: list[Segment] = []
        self.complete, self.tail_error = False, None
        pos = self._rest_end
        while True:
            fh.seek(pos)
            tag = fh.read(4)
            self.bytes_read += len(tag)
            where = f"after segment {len(self.segments) - 1}" if self.segments else "after the rest package"
            if len(tag) < 4:
                self.tail_error = f"file ends {where} (truncated at byte {fsize}, no end record)"
                return
            if tag == END_TAG:
                end = fh.read(END_SIZE - 4)
                self.bytes_read += len(end)
                end = tag + end
                if len(end) != END_SIZE or _CRC.unpack(end[-4:])[0] != _crc(end[:-4]):
                    self.tail_error = f"end record {where} is cut off or corrupted"
                    return
                _, count, size, digest = _END.unpack(end[:-4])
                if size != fsize or pos + END_SIZE != fsize:
                    self._fail(f"file size {fsize} differs from the recorded {size} (padded or damaged)")
                if count != len(self.segments):
                    self._fail(f"end record counts {count} segments, found {len(self.segments)}")
                if digest != _all_digest(self._rest_digest, [s.digest for s in self.segments]):
                    self._fail("end digest does not match the segment digests (a segment from another "
                               "file or a dropped segment)")
                self.complete = True
                return
            if tag != SEGM_TAG:
                self.tail_error = f"bad record tag {tag!r} at byte {pos}, {where} (corrupted)"
                return
            rec = fh.read(SEGM_SIZE - 4)
            self.bytes_read += len(rec)
            rec = tag + rec
            if len(rec) != SEGM_SIZE:
                self.tail_error = f"file ends inside the header of segment {len(self.segments)}"
                return
            if _CRC.unpack(rec[-4:])[0] != _crc(rec[:-4]):
                self.tail_error = f"header of segment {len(self.segments)} fails its checksum (corrupted)"
                return
            _, index, first, frames, members, body, digest = _SEGM.unpack(rec[:-4])
            expected_first = self.segments[-1].stop if self.segments else 0
            if index != len(self.segments) or first != expected_first or frames < 1:
                self.tail_error = (f"segment header at byte {pos} is out of order (number {index}, "
                                   f"frames {first}:{first + frames})")
                return
            if pos + SEGM_SIZE + body > fsize:
                self.tail_error = (f"file ends inside segment {index} (frames {first}:{first + frames}; "
                                   f"truncated at byte {fsize})")
                return
            self.segments.append(Segment(index, first, frames, members, pos, body, digest))
            pos += SEGM_SIZE + body

    def segment(self, i: int) -> list[str]:
        """Read and verify segment `i` (once); returns its member names, in order."""
        if i in self._seg_names:
            return self._seg_names[i]  # verified before (its bytes are read again when needed)
        if not 0 <= i < len(self.segments):
            why = f": {self.tail_error}" if self.tail_error else ""
            self._fail(f"segment {i} is not in the file ({len(self.segments)} whole segments{why})")
        seg = self.segments[i]
        self._fh.seek(seg.start + SEGM_SIZE)
        body = self._read_exact(seg.body, f"segment {i}")
        sha = hashlib.sha256(self._rest_digest)
        sha.update(body)
        if _segment_digest(sha, seg.index, seg.first, seg.frames, seg.members, seg.body) != seg.digest:
            self._fail(f"segment {i} (frames {seg.first}:{seg.stop}) fails its digest (corrupted, or "
                       "copied from another file)")
        names, off = [], 0
        while off < len(body):
            pos = seg.start + SEGM_SIZE + off
            if body[off:off + 4] != REC_TAG:
                self._fail(f"bad record tag in segment {i} at byte {pos} (corrupted)")
            rec = body[off:off + _REC.size + MAX_NAME + 4]
            name, section, start, size, _raw = self._record(REC_TAG, pos, None, rec)
            if section != SECTION_STREAM or name in self._index or name == "manifest":
                self._fail(f"segment {i}: member {name!r} is not a new stream member")
            d0 = start - seg.start - SEGM_SIZE
            if d0 + size + 4 > len(body):
                self._fail(f"segment {i}: member {name!r} runs past the segment")
            c = _crc(body[d0:d0 + size])
            if _CRC.unpack(body[d0 + size:d0 + size + 4])[0] != c:
                self._fail(f"member {name!r} fails its checksum (corrupted)")
            self._index[name] = (section, start, size, c)
            names.append(name)
            off = d0 + size + 4
        if len(names) != seg.members:
            self._fail(f"segment {i} holds {len(names)} members, its header {seg.members}")
        self._seg_names[i] = names
        self._cache = (seg.start + SEGM_SIZE, body)
        return names

    def segment_of(self, frame: int) -> int:
        """The number of the segment holding `frame` (FormatError if it is past the whole segments)."""
        for s in self.segments:
            if s.first <= frame < s.stop:
                return s.index
        why = f": {self.tail_error}" if self.tail_error else ""
        self._fail(f"frame {frame} is not in the file's {len(self.segments)} whole segments "
                   f"(frames 0:{self.segments[-1].stop if self.segments else 0}){why}")

    def _read_manifest(self):
        raw = self._read_member("manifest")
        if self.version[0] >= 4:
            raw = self._unxz_manifest(raw)

        def no_constant(name):  # json.loads would take NaN / Infinity, which our writer never emits
            raise ValueError(f"{name} is not a JSON number")

        try:
            manifest = json.loads(raw.decode("utf-8"), parse_constant=no_constant)
        except (UnicodeDecodeError, ValueError) as e:
            self._fail(f"manifest is not valid JSON ({e})")
        if not isinstance(manifest, dict):
            self._fail("manifest is not a JSON object")
        mv = manifest.get("manifest_version")
        if mv != MANIFEST_VERSION:
            self._fail(f"unsupported manifest_version {mv!r} (this reader: {MANIFEST_VERSION})")
        members = manifest.get("members", [])
        if not isinstance(members, list):
            self._fail("manifest 'members' is not a list")
        missing = [n for n in members if not isinstance(n, str) or n not in self._index or n == "manifest"]
        if missing:
            self._fail(f"missing member(s) {missing} listed in the manifest")
        self.manifest = manifest

    def _unxz_manifest(self, raw: bytes) -> bytes:
        """The manifest member of container version 4: one .xz stream, at most MAX_MANIFEST bytes."""
        dec = lzma.LZMADecompressor(format=lzma.FORMAT_XZ)
        try:
            out = dec.decompress(raw, MAX_MANIFEST + 1)
        except lzma.LZMAError as e:
            self._fail(f"manifest is corrupt ({e})")
        if len(out) > MAX_MANIFEST:
            self._fail("manifest larger than 64 MiB")
        if not dec.eof or dec.unused_data:
            self._fail("manifest is corrupt (not one whole xz stream)")
        return out

    def _read_member(self, name: str) -> bytes:
        if name in self._kept:  # verified on open moments ago: not read twice
            return self._kept.pop(name)
        _, start, size, crc = self._index[name]
        data = self._fetch(start, size)
        if len(data) != size:
            self._fail(f"truncated file (inside member {name!r})")
        if _crc(data) != crc:  # verified before; a file changed since then is caught here
            self._fail(f"member {name!r} fails its checksum (corrupted, or the file changed)")
        return data

    def _fetch(self, start: int, n: int) -> bytes:
        """n bytes at file offset `start`: from the segment verified last when inside it (it was
        just read), else from the file."""
        c0, body = self._cache
        if c0 <= start and start + n <= c0 + len(body):
            return body[start - c0:start - c0 + n]
        self._fh.seek(start)
        data = self._fh.read(n)
        self.bytes_read += len(data)
        return data

    def _entry(self, name: str):
        if name not in self._index or name == "manifest":
            self._fail(f"missing member {name!r}")
        return self._index[name]

    def names(self, section: str | None = None) -> list[str]:
        """Member names in file order (the manifest excluded): the rest members and those of the
        segments verified so far; optionally of one section."""
        out = list(self._order) + [n for i in sorted(self._seg_names) for n in self._seg_names[i]]
        if section is None:
            return out
        return [n for n in out if self._index[n][0] == SECTIONS[section]]

    def section(self, name: str) -> str:
        """"rest" or "stream"."""
        return _SECTION_NAMES[self._entry(name)[0]]

    def size(self, name: str) -> int:
        """Data bytes of one member (FormatError if missing)."""
        return self._entry(name)[2]

    def read(self, name: str, max_size: int | None = None) -> bytes:
        """The member's bytes, verified (FormatError if missing, corrupted or larger than max_size)."""
        size = self._entry(name)[2]
        if max_size is not None and size > max_size:
            self._fail(f"member {name!r} holds {size} bytes, more than the {max_size} its manifest allows")
        return self._read_member(name)

    def open_stream(self, name: str) -> BinaryIO:
        """A seekable binary file object over one member, for large members (e.g. the DT video).

        Its bytes were verified (rest package on open, a segment by `segment`), so a demuxer that
        seeks sees verified data whatever its access pattern (the file must not be rewritten while
        it is read).
        """
        _, start, size, _c = self._entry(name)
        return io.BufferedReader(_MemberReader(self, name, start, size), buffer_size=_CHUNK)

    def verify(self) -> None:
        """Read the whole file again and check every checksum and digest; FormatError also when the
        file is incomplete."""
        self._fh.seek(0)
        self._index, self._order, self._seg_names, self._kept = {}, [], {}, {}
        self._scan_rest()
        self._scan_segments()
        for s in self.segments:
            self.segment(s.index)
        if not self.complete:
            self._fail(f"incomplete: {self.tail_error}")

    def sizes(self) -> dict[str, int]:
        """Data bytes per member known so far (the manifest included under "manifest")."""
        return {"manifest": self._index["manifest"][2], **{n: self._index[n][2] for n in self.names()}}

    def section_sizes(self) -> dict[str, int]:
        """File bytes per part, record overhead included: "rest" (header, manifest, rest members,
        rest-end and end records: what is sent once) and "stream" (the segments); they sum to
        "total"."""
        out = {"rest": self._rest_end + END_SIZE, "stream": sum(s.size for s in self.segments)}
        out["total"] = out["rest"] + out["stream"]
        return out

    def close(self) -> None:
        self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
