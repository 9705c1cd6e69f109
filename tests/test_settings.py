"""`EncodeSettings`: every numeric option's range is checked, off values, the automatic width."""

from __future__ import annotations

import dataclasses

import pytest
from skingim.codec.settings import REFERENCE_VERTICES, REFERENCE_WIDTH, EncodeSettings, auto_width, options
from skingim.errors import SkingimError

NUMERIC = [(name, opt) for name, _, opt in options() if opt.kind in ("int", "float", "percent")]


def test_defaults_validate():
    assert EncodeSettings().validate() == EncodeSettings()


@pytest.mark.parametrize("name, opt", NUMERIC, ids=[n for n, _ in NUMERIC])
def test_every_numeric_option_is_range_checked(name, opt):
    for bad in ([opt.lo - 1] if opt.lo is not None else []) + ([opt.hi + 1] if opt.hi is not None else []):
        with pytest.raises(SkingimError, match=rf"^{name}: .* is out of range \["):
            EncodeSettings(**{name: bad}).validate()
    with pytest.raises(SkingimError, match=rf"^{name}: nan is not a finite number"):
        EncodeSettings(**{name: float("nan")}).validate()
    if opt.kind == "int":
        with pytest.raises(SkingimError, match=rf"^{name}: 12.5 is not an integer"):
            EncodeSettings(**{name: 12.5}).validate()
    with pytest.raises(SkingimError, match=rf"^{name}: 'x' is not a number"):
        EncodeSettings(**{name: "x"}).validate()


def test_every_numeric_option_has_a_range_label_and_help():
    for name, opt in NUMERIC:
        assert opt.lo is not None and opt.hi is not None and opt.lo < opt.hi, name
        assert opt.label and len(opt.help) > 20, name


def test_off_values_mean_none_and_enums_are_checked():
    s = EncodeSettings.from_options(width=0, quality=-1, max_texel_error=0, pin_above=0, skeleton="")
    assert (s.width, s.quality, s.max_texel_error, s.pin_above, s.skeleton) == (None, None, None, None, None)
    assert s.threshold_pct is None
    assert EncodeSettings.from_options(max_texel_error=0.5).max_texel_error == 0.5
    assert EncodeSettings(dt=False).dt == "off" and EncodeSettings(dt=True).use_dt is True
    assert EncodeSettings(target_error=0.2).threshold_pct == 0.2
    with pytest.raises(SkingimError, match="skinning: 'nope' is not one of auto, orcs, lbs, dqs"):
        EncodeSettings(skinning="nope").validate()
    with pytest.raises(SkingimError, match="either a quality or a target error"):
        EncodeSettings(quality=40, target_error=0.3).validate()
    with pytest.raises(dataclasses.FrozenInstanceError):
        EncodeSettings().width = 3


def test_auto_width_scales_with_the_square_root_of_the_vertex_count():
    assert auto_width(REFERENCE_VERTICES, "gim") == REFERENCE_WIDTH
    assert auto_width(REFERENCE_VERTICES, "original") == REFERENCE_WIDTH // 2
    assert auto_width(4 * REFERENCE_VERTICES, "gim") == 2 * REFERENCE_WIDTH
    assert auto_width(10, "gim") == 64 and auto_width(10**9, "gim") == 512  # clamped
    assert auto_width(2 * REFERENCE_VERTICES, "gim") % 16 == 0
