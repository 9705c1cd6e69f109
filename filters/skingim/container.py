"""The `.sgim` single-file container (byte layout in docs/format.md).

A file is a fixed header, then a sequence of named members, then an end record::

    header (20 B) | manifest member | rest members ... | stream members ... | end record (52 B)

Every member record carries its name, section (manifest / rest / stream), size and two CRC32s (one
over the record header, one over the data); the header and the end record carry a CRC32 too, so
every byte of a valid file is covered by a checksum and no byte is slack. The end record also holds
the file digest, a SHA-256 over every byte before it: members are bound to their file, so a member
copied from another file (with its own CRCs), a dropped member or an edited manifest is refused.

Integrity does not depend on how a member is read later: opening reads the whole file once in
chunks (constant memory) and checks every CRC and the digest before the manifest is trusted, so the
DT video's demuxer, which seeks, only ever sees verified bytes. Every failure is one `FormatError`
naming the file. Files of container version 1 (no digest) are refused with a message saying so.

Writing goes to a temporary file in the target folder (`skingim.outputs` naming, umask
permissions), renamed over `path` on a successful close; members can be written in pieces
(`add_stream`) so that a large video is never held twice.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import struct
import tempfile
import zlib
from typing import BinaryIO

from skingim.errors import FormatError, SkingimError

__all__ = ["ContainerReader", "ContainerWriter", "MAGIC", "VERSION"]

MAGIC = b"\x89SGIM\r\n\x1a"  # 8 bytes; the high bit and CR LF / ^Z catch text-mode transfers
VERSION = (2, 0)  # (major, minor): a reader accepts its own major and any minor
MANIFEST_VERSION = 1
SECTION_MANIFEST, SECTION_REST, SECTION_STREAM = 0, 1, 2
SECTIONS = {"rest": SECTION_REST, "stream": SECTION_STREAM}
_SECTION_NAMES = {SECTION_MANIFEST: "manifest", SECTION_REST: "rest", SECTION_STREAM: "stream"}

_HEADER = struct.Struct("<8sHHI")  # magic, major, minor, flags; then crc32
_REC = struct.Struct("<4sBBHQ")  # tag, section, reserved, name length, data size; name; crc32
_END = struct.Struct("<4sIQ32s")  # tag, member count, file size, file digest; then crc32
_CRC = struct.Struct("<I")
HEADER_SIZE = _HEADER.size + 4
END_SIZE = _END.size + 4
REC_TAG, END_TAG = b"MEMB", b"SEND"
MAX_NAME = 255
MAX_MANIFEST = 64 << 20
MAX_MEMBERS = 4096
_CHUNK = 1 << 20


def _crc(data: bytes, value: int = 0) -> int:
    return zlib.crc32(data, value) & 0xFFFFFFFF


def _check_name(name: str) -> bytes:
    if not isinstance(name, str):
        raise SkingimError(f"member name must be a str, got {type(name).__name__}")
    b = name.encode("utf-8")
    if not 1 <= len(b) <= MAX_NAME:
        raise SkingimError(f"member name {name!r}: 1..{MAX_NAME} UTF-8 bytes expected")
    return b


def _digest_tail(count: int, size: int) -> bytes:
    """The end-record fields the file digest covers after the records (tag, count, size)."""
    return struct.pack("<4sIQ", END_TAG, count, size)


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
    """Write a `.sgim` file: the manifest first, then rest-pose members, then stream members.

    Parameters
    ----------
    path : str or PathLike, the output file (replaced atomically on a successful `close`).
    manifest : dict, JSON-serializable. Recognised keys are documented in docs/format.md; a key
        "members" (list of names) makes `close` (and every reader) require those members. The key
        "manifest_version" is set to 1 if absent.

    Use as a context manager; on an exception inside the block nothing is written.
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
        self._stream_started = False
        head = _HEADER.pack(MAGIC, VERSION[0], VERSION[1], 0)
        head += _CRC.pack(_crc(head))
        self._fh.write(head)
        self._sha = hashlib.sha256(head)  # the file digest: every byte before the end record's digest
        m = _MemberWriter(self, "manifest", SECTION_MANIFEST)
        self._open_member = m
        m.write(text.encode("utf-8"))
        m.close()

    def _finish_member(self, name, section, size):
        self._open_member = None
        if section != SECTION_MANIFEST:
            self._names.append(name)
            self._sizes[name] = size

    def _begin(self, name: str, section: str) -> int:
        if self._fh is None:
            raise SkingimError(f"{self.path}: container already closed")
        if self._open_member is not None:
            raise SkingimError(f"{self.path}: member {self._open_member._name!r} is still open")
        if section not in SECTIONS:
            raise SkingimError(f"section must be 'rest' or 'stream', got {section!r}")
        _check_name(name)
        if name == "manifest" or name in self._sizes:
            raise SkingimError(f"{self.path}: duplicate member name {name!r}")
        sec = SECTIONS[section]
        if sec == SECTION_REST and self._stream_started:
            raise SkingimError(f"{self.path}: rest member {name!r} added after stream members")
        self._stream_started |= sec == SECTION_STREAM
        return sec

    def add(self, name: str, data: bytes, section: str = "rest") -> None:
        """Add a member holding `data` (bytes-like) to the "rest" package or the "stream"."""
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
        """Write the end record (with the file digest), check the promised members, and rename into
        place."""
        if self._fh is None:
            return
        try:
            if self._open_member is not None:
                self._open_member.close()
            missing = [n for n in self.manifest.get("members", []) if n not in self._sizes]
            if missing:
                raise SkingimError(f"{self.path}: manifest lists members never added: {missing}")
            if len(self._names) > MAX_MEMBERS:
                raise SkingimError(f"{self.path}: more than {MAX_MEMBERS} members")
            size = self._fh.tell() + END_SIZE
            self._sha.update(_digest_tail(len(self._names), size))
            end = _END.pack(END_TAG, len(self._names), size, self._sha.digest())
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
        fh = self._r._fh
        fh.seek(self._start + self._pos)
        data = fh.read(n)
        if len(data) != n:
            raise FormatError(f"{self._r.path}: member {self._name!r} truncated")
        b[:n] = data
        self._pos += n
        return n


class ContainerReader:
    """Read a `.sgim` file (container version 2).

    Opening validates the header, every record header and the end record, then reads the whole
    file once in chunks (constant memory): every member's CRC-32 and the file digest are checked
    before the manifest is trusted. Any failure is a FormatError naming the file.

    Attributes
    ----------
    path : str
    version : (major, minor)
    manifest : dict (already verified)
    digest : hex SHA-256 file digest (identifies the file's content)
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
            self._scan()
            self._verify_all()
            self._read_manifest()
        except BaseException:
            self._fh.close()
            raise

    def _fail(self, msg: str):
        raise FormatError(f"{self.path}: {msg}")

    def _read_exact(self, n: int, what: str) -> bytes:
        b = self._fh.read(n)
        if len(b) != n:
            self._fail(f"truncated file (inside {what})")
        return b

    def _scan(self):
        """Walk the record headers (not the data): layout, names, sizes, order, end record."""
        fh = self._fh
        fsize = os.fstat(fh.fileno()).st_size
        head = fh.read(HEADER_SIZE)
        if len(head) < 8 or head[:8] != MAGIC:
            self._fail("not an .sgim file (wrong magic)")
        if len(head) != HEADER_SIZE:
            self._fail("truncated file (inside the header)")
        magic, major, minor, flags = _HEADER.unpack(head[:-4])
        if _CRC.unpack(head[-4:])[0] != _crc(head[:-4]):
            self._fail("header fails its checksum (corrupted)")
        if major == 1:
            self._fail(f"container version {major}.{minor} has no file digest (this reader: "
                       f"{VERSION[0]}.x); encode the source again with this skingim")
        if major != VERSION[0]:
            self._fail(f"unsupported container version {major}.{minor} (this reader: {VERSION[0]}.x)")
        if flags != 0:
            self._fail(f"unknown header flags {flags:#x}")
        self.version = (major, minor)
        pos = HEADER_SIZE
        last_section = SECTION_MANIFEST
        while True:
            tag = self._read_exact(4, f"the record at byte {pos}")
            if tag == END_TAG:
                end = tag + self._read_exact(END_SIZE - 4, "the end record")
                _, count, size, digest = _END.unpack(end[:-4])
                if _CRC.unpack(end[-4:])[0] != _crc(end[:-4]):
                    self._fail("end record fails its checksum (corrupted)")
                if size != fsize or pos + END_SIZE != fsize:
                    self._fail(f"file size {fsize} differs from the recorded {size} (truncated or padded)")
                if count != len(self._order):
                    self._fail(f"end record counts {count} members, found {len(self._order)}")
                self._end_pos, self._digest = pos, digest
                break
            if tag != REC_TAG:
                self._fail(f"bad record tag {tag!r} at byte {pos} (corrupted)")
            rest = self._read_exact(_REC.size - 4, f"the record header at byte {pos}")
            _, section, reserved, nlen, size = _REC.unpack(tag + rest)
            if nlen < 1 or nlen > MAX_NAME:
                self._fail(f"bad member name length {nlen} at byte {pos} (corrupted)")
            nb = self._read_exact(nlen, f"the record header at byte {pos}")
            crc_h = _CRC.unpack(self._read_exact(4, f"the record header at byte {pos}"))[0]
            if crc_h != _crc(tag + rest + nb):
                self._fail(f"record header at byte {pos} fails its checksum (corrupted)")
            if reserved != 0 or section not in _SECTION_NAMES:
                self._fail(f"record at byte {pos}: bad section {section} / reserved {reserved}")
            try:
                name = nb.decode("utf-8")
            except UnicodeDecodeError:
                self._fail(f"record at byte {pos}: member name is not UTF-8")
            start = pos + _REC.size + nlen + 4
            if start + size + 4 + END_SIZE > fsize:
                self._fail(f"truncated file (member {name!r} needs {size} bytes)")
            first = not self._order and "manifest" not in self._index
            if first != (section == SECTION_MANIFEST) or (first and name != "manifest"):
                self._fail("the first member must be the manifest, and only the first")
            if section < last_section:
                self._fail(f"member {name!r}: rest member after stream members")
            last_section = section
            if name in self._index:
                self._fail(f"duplicate member {name!r}")
            if len(self._order) >= MAX_MEMBERS:
                self._fail(f"more than {MAX_MEMBERS} members")
            fh.seek(start + size)
            crc_d = _CRC.unpack(self._read_exact(4, f"member {name!r}"))[0]
            self._index[name] = (section, start, size, crc_d)
            if section != SECTION_MANIFEST:
                self._order.append(name)
            pos = start + size + 4
        if "manifest" not in self._index:
            self._fail("no manifest")
        if self._index["manifest"][2] > MAX_MANIFEST:
            self._fail("manifest larger than 64 MiB")

    def _verify_all(self):
        """One sequential pass over the file: each member's CRC-32 (which member is corrupted) and
        the SHA-256 file digest (a member from another file, a dropped member, an edited manifest)."""
        fh = self._fh
        fh.seek(0)
        sha = hashlib.sha256()
        order = sorted(self._index.items(), key=lambda kv: kv[1][1])
        pos = 0
        for name, (_sec, start, size, crc) in order:
            sha.update(self._read_exact(start - pos, f"the record header of {name!r}"))
            c, left = 0, size
            while left:
                chunk = self._read_exact(min(_CHUNK, left), f"member {name!r}")
                c = _crc(chunk, c)
                sha.update(chunk)
                left -= len(chunk)
            if c != crc:
                self._fail(f"member {name!r} fails its checksum (corrupted)")
            pos = start + size
        sha.update(self._read_exact(self._end_pos - pos, "the last record"))
        sha.update(_digest_tail(len(self._order), self._end_pos + END_SIZE))
        if sha.digest() != self._digest:
            self._fail("file digest does not match (a member copied from another file, a member "
                       "dropped, or the manifest edited)")
        self.digest = self._digest.hex()

    def _read_manifest(self):
        raw = self._read_member("manifest")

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

    def _read_member(self, name: str) -> bytes:
        _, start, size, crc = self._index[name]
        self._fh.seek(start)
        data = self._read_exact(size, f"member {name!r}")
        if _crc(data) != crc:  # verified on open; a file changed since then is caught here
            self._fail(f"member {name!r} fails its checksum (corrupted, or the file changed)")
        return data

    def _entry(self, name: str):
        if name not in self._index or name == "manifest":
            self._fail(f"missing member {name!r}")
        return self._index[name]

    def names(self, section: str | None = None) -> list[str]:
        """Member names in file order (the manifest excluded), optionally of one section."""
        if section is None:
            return list(self._order)
        return [n for n in self._order if self._index[n][0] == SECTIONS[section]]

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

        Its bytes were verified when the file was opened, so a demuxer that seeks sees verified
        data whatever its access pattern (the file must not be rewritten while it is read).
        """
        _, start, size, _c = self._entry(name)
        return io.BufferedReader(_MemberReader(self, name, start, size), buffer_size=_CHUNK)

    def verify(self) -> None:
        """Read the file again and check every checksum and the digest (e.g. after a long pause)."""
        self._verify_all()

    def sizes(self) -> dict[str, int]:
        """Data bytes per member (the manifest included under "manifest")."""
        return {"manifest": self._index["manifest"][2], **{n: self._index[n][2] for n in self._order}}

    def section_sizes(self) -> dict[str, int]:
        """File bytes per part, record overhead included: "rest" (header, manifest, rest members and
        end record: what is sent once) and "stream" (stream members); they sum to "total"."""
        out = {"rest": HEADER_SIZE + END_SIZE, "stream": 0}
        for name, (sec, _s, size, _c) in self._index.items():
            rec = _REC.size + len(name.encode("utf-8")) + 4 + size + 4
            out["stream" if sec == SECTION_STREAM else "rest"] += rec
        out["total"] = out["rest"] + out["stream"]
        return out

    def close(self) -> None:
        self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
