"""Plain unit tests of the extension's bpy-free mappings (phong_approx.blender.mapping)."""

import numpy as np
import pytest
from phong_approx.blender import mapping
from phong_approx.core import lights


def test_roughness_mapping_formula_and_clamps():
    for r in (0.2, 0.3, 0.5, 0.7):
        assert mapping.roughness_to_phong_size(r) == pytest.approx((1 / r**4 - 1) / 2)
    assert mapping.roughness_to_phong_size(0.5) == pytest.approx(7.5)
    assert mapping.roughness_to_phong_size(0.0) == mapping.PHONG_SIZE_MAX
    assert mapping.roughness_to_phong_size(0.01) == mapping.PHONG_SIZE_MAX
    assert mapping.roughness_to_phong_size(1.0) == mapping.PHONG_SIZE_MIN
    assert mapping.roughness_to_phong_size(-3) == mapping.PHONG_SIZE_MAX
    sizes = [mapping.roughness_to_phong_size(r) for r in np.linspace(0, 1, 101)]
    assert all(a >= b for a, b in zip(sizes, sizes[1:], strict=False))  # smoother → smaller n


def test_roughness_mapping_round_trips():
    for r in (0.1, 0.25, 0.5, 0.75):
        assert mapping.phong_size_to_roughness(mapping.roughness_to_phong_size(r)) == pytest.approx(r)


def test_light_intensity_contract():
    assert lights.TYPES["POINT"].colour((1, 0.5, 0.25), 1000) == pytest.approx((1, 0.5, 0.25))
    assert lights.TYPES["SUN"].colour((1, 0.5, 0.25), 2) == pytest.approx((2, 1, 0.5))
    assert lights.TYPES["SPOT"].colour((1, 1, 1), 1000) == pytest.approx((1, 1, 1))
    assert lights.TYPES["AREA"].colour((1, 1, 1), 1000) == pytest.approx((1, 1, 1))
    assert lights.get("HEMI") is None


def test_preview_values():
    assert [mapping.preview_value(m) for m in mapping.PREVIEW_MODES] == [0.0, 1.0, 2.0]
    assert [mapping.preview_mode(v) for v in (0, 1, 2, 7, -1)] == [
        "approximation", "exact", "heatmap", "heatmap", "approximation"]
    with pytest.raises(ValueError, match="unknown preview mode 'fancy'"):
        mapping.preview_value("fancy")
