"""Issue 29: dead names deprecated for one version: each warns (DeprecationWarning) and still
answers its old value; no product code uses them."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

PVFC = Path(__file__).resolve().parents[1] / "pvfc"


def test_capabilities_floats2_warns_and_is_gone_from_all():
    import pvfc.capabilities as caps

    with pytest.warns(DeprecationWarning, match="FLOATS2 is deprecated"):
        assert caps.FLOATS2 == "floats2"
    assert "FLOATS2" not in caps.__all__
    with pytest.raises(AttributeError):
        caps.NO_SUCH_NAME  # noqa: B018
    from pvfc.estimators import PositionFilter
    from pvfc.fields.paper_circle import PaperCircleField

    assert "floats2" not in PositionFilter.capabilities | PaperCircleField.capabilities


@pytest.mark.parametrize("name, value", [
    ("FIELD_EVALUATIONS", ("velocity", "jacobian", "velocity_and_jacobian", "_eval")),
    ("ESTIMATOR_EVALUATIONS", ("update", "_update")),
])
def test_controller_evaluation_lists_warn_and_keep_their_old_values(name, value):
    import pvfc.controller as controller

    with pytest.warns(DeprecationWarning, match=f"controller.{name} is deprecated"):
        assert getattr(controller, name) == value
    with pytest.raises(AttributeError):
        controller.NO_SUCH_NAME  # noqa: B018


def test_learned_field_velocity_many_warns_and_equals_the_pointwise_velocity():
    from pvfc.fields.learned.field import LearnedField

    field = LearnedField(lasa="Angle")
    y = np.array([[0.25, -0.04], [0.27, -0.06]])
    with pytest.warns(DeprecationWarning, match="velocity_many is deprecated"):
        many = field.velocity_many(y)
    want = np.stack([field.velocity(p) for p in y])  # the public one-point evaluation
    np.testing.assert_allclose(many, want, rtol=1e-12, atol=1e-15)


def test_no_product_code_uses_the_deprecated_names():
    used = []
    for path in PVFC.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            name = node.attr if isinstance(node, ast.Attribute) else \
                node.id if isinstance(node, ast.Name) else None
            if isinstance(node, ast.ImportFrom):
                used += [f"{path.name}: import {a.name}" for a in node.names
                         if a.name in ("FLOATS2",) or (node.module == "pvfc.controller"
                                                       and a.name.endswith("_EVALUATIONS"))]
            elif name in ("FLOATS2", "velocity_many"):
                used.append(f"{path.name}:{node.lineno} {name}")
    assert not used
