"""scanimate: animatable clothed avatars from raw 3D scans (SCANimate, CVPR 2021)."""

__version__ = "0.1.0"
