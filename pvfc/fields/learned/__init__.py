"""Fields learned from demonstrations (``type: learned``), e.g. the LASA handwriting shapes.

Modules: :mod:`~pvfc.fields.learned.demos` (the LASA data and a user's CSV/NPY files),
:mod:`~pvfc.fields.learned.gmm` (the mixture regression), :mod:`~pvfc.fields.learned.clf`
(the stabilising Lyapunov correction), :mod:`~pvfc.fields.learned.model` (fit, fitted
files, evaluation), :mod:`~pvfc.fields.learned.field` (the registered field).
"""

from pvfc.fields.learned import field  # noqa: F401, E402  (registers ``learned``)
