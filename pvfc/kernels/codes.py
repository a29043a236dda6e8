"""The integer codes of the kernel programs and the compiled kernels, defined once.

Shared by :mod:`pvfc.kernels.programs`, :mod:`pvfc.kernels._fieldk` and
:mod:`pvfc.kernels._lawk`.

Numba freezes these module globals into the compiled code as constants.
"""

# field leaves
PAPER_CIRCLE = 1
IMPLICIT2D = 2
CONIC3D = 3
ATTRACTOR = 4
SPLINE = 5
ROTATION = 6
# IMPLICIT2D shapes
SHAPE_CIRCLE = 1
SHAPE_ELLIPSE = 2
SHAPE_SUPERELLIPSE = 3
SHAPE_CASSINI = 4
# estimators with a kernel update
EST_NONE = 0  # the estimator runs in Python between the kernels
EST_FILTER_IMPLICIT = 1
EST_FILTER_EULER = 2
EST_DIFFERENCE = 3
EST_DIRTY_DERIVATIVE = 4
