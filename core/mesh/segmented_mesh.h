// The segmented tetrahedral mesh: flat arrays of points, tets and one label per tet.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products everywhere

namespace tetflow {

using Vec3 = Eigen::Vector3d;
using Tet = std::array<int32_t, 4>;
using Tri = std::array<int32_t, 3>;

// Local numbering shared by every module (and by meshq.py): the six edges of a tet,
// and the four faces, face i opposite vertex i, outward for a positive tet.
inline constexpr std::array<std::array<int, 2>, 6> kTetEdges = {
    {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}}};
inline constexpr std::array<std::array<int, 3>, 4> kTetFaces = {
    {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}}};

// A tet mesh in which every tet carries a material label >= 1 (0 is the exterior).
// Vertex numbering is the file's (0-based here); the engine keeps it when the vertex
// count is kept, so users can map fields back by index.
struct SegmentedMesh {
  std::vector<Vec3> points;
  std::vector<Tet> tets;               // positively oriented after validation
  std::vector<int32_t> labels;         // one per tet

  // Optional boundary / interface triangles carried by the file (Medit Triangles, gmsh
  // triangles, ...), with their refs. The engine derives interfaces from tet labels; these
  // are kept so a convert round-trip loses nothing the user put there.
  std::vector<Tri> triangles;
  std::vector<int32_t> triangle_labels;

  // Physical names (gmsh $PhysicalNames, dimension 3 and 2), by tag.
  std::map<int32_t, std::string> volume_names;
  std::map<int32_t, std::string> surface_names;

  size_t num_points() const { return points.size(); }
  size_t num_tets() const { return tets.size(); }
  bool is_surface_only() const { return tets.empty() && !triangles.empty(); }
};

}  // namespace tetflow
