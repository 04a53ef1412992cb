// The statistics record: the paper's Table 1 plus dihedral-angle figures, per-label volume
// and the interface summary. One function computes it for the CLI, the engine's per-step
// callback, the server's event stream and the tests.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "nlohmann/json.hpp"
#include "core/mesh/adjacency.h"
#include "core/mesh/segmented_mesh.h"

namespace tetflow {

struct LabelStats {
  int64_t tets = 0;
  double volume = 0;  // signed: inverted tets subtract
};

struct QualityStats {
  int64_t vertices = 0;
  int64_t tets = 0;
  // Table 1: Liu-Joe Q.
  double q_min = 0, q_max = 0, q_avg = 0;
  std::array<int64_t, 5> q_bins{};  // [0,.2) [.2,.4) [.4,.6) [.6,.8) [.8,1]; Q < 0 in the first
  // Dihedral angles, degrees.
  double dihedral_min = 0, dihedral_max = 0;
  std::array<int64_t, 4> min_dihedral_below{};  // tets with min dihedral < 5, 10, 15, 20 deg
  int64_t max_dihedral_above_160 = 0, max_dihedral_above_170 = 0;
  std::vector<int64_t> dihedral_histogram;  // 180 bins of 1 degree, all six angles of every tet
  int64_t inverted = 0;                     // tets with signed volume <= 0
  double edge_length_mean = 0;              // mean over tet edges counted per tet (6 per tet)
  // Per label, ascending label.
  std::map<int32_t, LabelStats> per_label;
  // Interface summary (derived from tet labels; exterior = 0).
  int64_t labels = 0;
  int64_t patches = 0;            // distinct unordered label pairs with a common face
  int64_t exterior_patches = 0;   // of which (0, l)
  int64_t interface_triangles = 0;
  double interface_area = 0;      // between two labels >= 1
  double exterior_area = 0;       // between a label and the exterior
  double total_volume = 0;
};

inline constexpr std::array<double, 4> kDihedralThresholdsDeg = {5, 10, 15, 20};

// Computes the record. `neighbors` may be passed when already built; otherwise it is built
// here (the interface summary needs it). Deterministic whatever the thread count: partial sums
// are taken over fixed blocks of tets and added in block order.
QualityStats ComputeStats(const SegmentedMesh& mesh, const TetNeighbors* neighbors = nullptr);

// JSON with the key names meshq.py uses where the two share a figure.
nlohmann::json StatsToJson(const QualityStats& s, bool with_histogram = true);
// A human report of several lines.
std::string StatsToText(const QualityStats& s);
// One line for per-step progress output.
std::string StatsOneLine(const QualityStats& s);

}  // namespace tetflow
