#include "core/io/vtk_cells.h"

#include <cmath>
#include <map>

#include "absl/strings/str_cat.h"

namespace tetflow::io {

int PickLabelArray(const std::vector<std::string>& names) {
  static const char* kNames[] = {"label", "material", "medit:ref", "gmsh:physical",
                                 "CellEntityIds"};
  for (const char* want : kNames)
    for (size_t i = 0; i < names.size(); ++i)
      if (names[i] == want) return static_cast<int>(i);
  return -1;
}

absl::Status AssembleVtkCells(const VtkCells& c,
                              const std::function<absl::Status(size_t, const std::string&)>& error,
                              ParsedMesh* out) {
  const size_t n = c.types.size();
  if (c.offsets.size() != n)
    return error(0, absl::StrCat(c.offsets.size(), " cell offsets for ", n, " cell types"));
  if (!c.labels.empty() && c.labels.size() != n)
    return error(0, absl::StrCat("label array '", c.label_name, "' has ", c.labels.size(),
                                 " values for ", n, " cells"));
  SegmentedMesh& m = out->mesh;
  size_t ntets = 0, ntris = 0;
  for (int64_t t : c.types) {
    ntets += t == kVtkTet;
    ntris += t == kVtkTriangle;
  }
  m.tets.reserve(m.tets.size() + ntets);
  m.labels.reserve(m.labels.size() + ntets);
  m.triangles.reserve(m.triangles.size() + ntris);
  m.triangle_labels.reserve(m.triangle_labels.size() + ntris);
  // Where: the caller's per-cell location (tet_where holds one per cell on entry), remapped to
  // tets and triangles; else the one location given, or 0.
  const bool per_cell = out->tet_where.size() == n;
  const std::vector<uint64_t> cell_where = std::move(out->tet_where);  // as given
  const uint64_t w0 = per_cell || cell_where.empty() ? 0 : cell_where[0];
  out->tet_where.clear();
  out->tri_where.clear();
  out->tet_where.reserve(ntets);
  out->tri_where.reserve(ntris);
  auto fail = [&](size_t i, const std::string& what) {
    // The error callback reads the per-cell locations from tet_where.
    out->tet_where = cell_where;
    return error(i, what);
  };
  std::map<int64_t, int64_t> skipped;
  int64_t prev = 0;
  const int64_t nv = static_cast<int64_t>(m.points.size());
  for (size_t i = 0; i < n; ++i) {
    const int64_t end = c.offsets[i];
    if (end < prev || end > static_cast<int64_t>(c.connectivity.size()))
      return fail(i, absl::StrCat("cell ", i, ": offset ", end, " is out of order or past the ",
                                  c.connectivity.size(), " connectivity entries"));
    const int64_t k = end - prev;
    const int64_t type = c.types[i];
    const bool tet = type == kVtkTet, tri = type == kVtkTriangle;
    if ((tet && k != 4) || (tri && k != 3))
      return fail(i, absl::StrCat("cell ", i, " of type ", type, " has ", k, " points"));
    if (tet || tri) {
      int32_t v[4];
      for (int j = 0; j < k; ++j) {
        const int64_t x = c.connectivity[prev + j];
        if (x < 0 || x >= nv)
          return fail(i, absl::StrCat("cell ", i, ": point index ", x, " is out of range 0..",
                                      nv - 1));
        v[j] = static_cast<int32_t>(x);
      }
      int32_t label = 1;
      if (!c.labels.empty()) {
        const double l = c.labels[i];
        if (l != std::floor(l) || l < INT32_MIN || l > INT32_MAX)
          return fail(i, absl::StrCat("cell ", i, ": label ", l, " is not a 32-bit integer"));
        label = static_cast<int32_t>(l);
      }
      const uint64_t w = per_cell ? cell_where[i] : w0;
      if (tet) {
        m.tets.push_back({v[0], v[1], v[2], v[3]});
        m.labels.push_back(label);
        out->tet_where.push_back(w);
      } else {
        m.triangles.push_back({v[0], v[1], v[2]});
        m.triangle_labels.push_back(label);
        out->tri_where.push_back(w);
      }
    } else {
      ++skipped[type];
    }
    prev = end;
  }
  for (const auto& [type, count] : skipped)
    out->ignored.push_back(absl::StrCat(count, " cells of VTK type ", type,
                                        " ignored; only tets (10) and triangles (5) are kept"));
  if (c.labels.empty() && !m.tets.empty())
    out->ignored.push_back(
        "no cell label array (label, material, medit:ref, gmsh:physical, CellEntityIds): "
        "every cell gets label 1");
  return absl::OkStatus();
}

}  // namespace tetflow::io
