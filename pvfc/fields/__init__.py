from pvfc.fields.base import Field, Region
from pvfc.fields.registry import field_types, make, register
from pvfc.fields import paper_circle, contour2d  # noqa: F401
