"""Fruit measurement from 3D points: centres and diameters.

Issue 5 adds 003's ellipse-pole method and the pinhole method; this package starts with the
least-squares sphere fit that they are compared against.
"""

from __future__ import annotations

from pomona.measure.sphere import SphereFit, fit_sphere, fit_sphere_robust

__all__ = ["SphereFit", "fit_sphere", "fit_sphere_robust"]
