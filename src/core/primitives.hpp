#pragma once
// Procedural meshes with known geometry, for tests, benchmarks and examples.

#include "core/mesh.hpp"

namespace e3d {

// Icosphere of `radius` at the origin: the icosahedron subdivided `subdivisions` times, vertices
// projected to the sphere; 20·4^s faces. Exact unit normals (p / r), no UVs.
Mesh make_icosphere(int subdivisions, float radius = 0.5f);

// Axis-aligned cube of edge `size` centred at the origin: 12 faces, flat normals (one normal per
// face corner), per-face-corner UVs covering [0,1]² on every side.
Mesh make_cube(float size = 1.0f);

// Square in the plane z = 0 spanning [−half, half]², normal +Z, split into 2·n² triangles; UV
// (0,0) at the corner (−half, +half) and (1,1) at (+half, −half), so that seen from +Z with +Y up
// the texture appears upright (row 0 at the top).
Mesh make_quad(float half = 0.5f, int n = 1);

}  // namespace e3d
