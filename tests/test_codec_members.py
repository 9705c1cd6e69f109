"""Every stream member pair of `skingim.codec`: golden bytes, round trip, and every truncation
refused with one FormatError (the member analogue of tests/test_container.py).

The inputs are small closed-form arrays (`make_golden.member_cases`); their encoded bytes are
tests/data/golden/members.json, written once by `make_golden.py --members`.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from skingim.codec.packing import byte_planes, from_byte_planes, pack, unpack, unzigzag, zigzag
from skingim.errors import FormatError

from tests.test_golden import GOLDEN, make_golden

CASES = make_golden.member_cases()
HEX = json.loads((GOLDEN / "members.json").read_text())


def test_every_member_pair_has_golden_bytes():
    assert set(HEX) == set(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_encoder_writes_the_golden_bytes(name):
    encode, _, _ = CASES[name]
    assert encode().hex() == HEX[name]


@pytest.mark.parametrize("name", sorted(CASES))
def test_decoder_reads_the_golden_bytes(name):
    _, decode, want = CASES[name]
    assert decode(bytes.fromhex(HEX[name])) == want


@pytest.mark.parametrize("name", sorted(CASES))
def test_every_truncation_raises_format_error(name):
    _, decode, _ = CASES[name]
    good = bytes.fromhex(HEX[name])
    for cut in range(len(good)):
        with pytest.raises(FormatError):
            decode(good[:cut])


def test_unpack_bounds_the_decompressed_size():
    data = pack(bytes(1000))
    assert unpack(data, "x", max_size=1000) == bytes(1000)
    with pytest.raises(FormatError, match="x decompresses to more than the 999 bytes"):
        unpack(data, "x", max_size=999)
    with pytest.raises(FormatError, match="y is corrupt"):
        unpack(b"not lzma at all", "y")


def test_zigzag_and_byte_planes_closed_form():
    x = np.array([0, -1, 1, -2, 2, 2**31 - 1, -(2**31)])
    z = zigzag(x)
    assert z.tolist() == [0, 1, 2, 3, 4, 2**32 - 2, 2**32 - 1]
    assert unzigzag(z).tolist() == x.tolist()
    planes = byte_planes(np.array([[0x01020304, 0xA0B0C0D0]], dtype=np.uint64))
    assert planes == bytes([0x01, 0xA0, 0x02, 0xB0, 0x03, 0xC0, 0x04, 0xD0])
    assert from_byte_planes(planes, 1, 2).tolist() == [[0x01020304, 0xA0B0C0D0]]
