"""Mesh operations, one home each.

Modules:
  * :mod:`~scanimate.mesh.topology`: edges, adjacency, components, non-manifold clean-up;
  * :mod:`~scanimate.mesh.boundary`: boundary edges and vertices, hole loops, hole filling;
  * :mod:`~scanimate.mesh.normals`: face normals (unit or area-scaled), face areas, vertex
    normals;
  * :mod:`~scanimate.mesh.sampling`: area-weighted random points on a surface;
  * :mod:`~scanimate.mesh.curvature`: a discrete mean curvature and the concave regions;
  * :mod:`~scanimate.mesh.subdivide`, :mod:`~scanimate.mesh.smooth`: midpoint subdivision and
    umbrella smoothing;
  * :mod:`~scanimate.mesh.extract`, :mod:`~scanimate.mesh.distance`: surface extraction from an
    SDF and the signed distance to a mesh (libigl, on the host), with
    :mod:`~scanimate.mesh.distance_torch` its twin on the tensors' device (a GPU);
  * :mod:`~scanimate.mesh.nearest`: the nearest vertex of points (KD-tree on the host, brute
    force on a GPU).

Conventions: ``V`` vertices, ``F`` faces, ``E`` edges, ``N`` sample points; faces are (F, 3)
integer vertex indices, counter-clockwise seen from outside; positions in metres unless the
caller says otherwise. A function is numpy in and out unless it says otherwise (curvature is
torch only). Where an operation has both forms, the torch one carries the suffix ``_torch``:
the same formula on tensors, equal to the numpy form up to the tensors' dtype (tested in
``tests/mesh``). Torch is imported only inside torch functions.
"""
