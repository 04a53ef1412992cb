#include "core/mesh/validate.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_format.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/orientation.h"

namespace tetflow {
namespace {

std::string At(const TetLocator& where, size_t t) {
  std::string w = where ? where(t) : std::string();
  return w.empty() ? absl::StrCat("tet ", t + 1) : absl::StrCat("tet ", t + 1, " (", w, ")");
}

}  // namespace

absl::Status ValidateAndOrient(SegmentedMesh& mesh, const ValidateOptions& options,
                               const TetLocator& where, ValidateReport* report,
                               TetNeighbors* neighbors) {
  ValidateReport local;
  ValidateReport& r = report ? *report : local;
  r = {};
  const int64_t nv = static_cast<int64_t>(mesh.points.size());
  for (int64_t i = 0; i < nv; ++i) {
    const Vec3& p = mesh.points[i];
    if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.z()))
      return absl::InvalidArgumentError(absl::StrFormat(
          "vertex %d has a non-finite coordinate (%g %g %g)", i + 1, p.x(), p.y(), p.z()));
  }
  if (mesh.labels.size() != mesh.tets.size())
    return absl::InvalidArgumentError(absl::StrFormat(
        "%d tets but %d labels", mesh.tets.size(), mesh.labels.size()));
  // Per tet, in parallel; the first bad tet in file order is then described (the tets are
  // independent, so which tets were reoriented before it does not matter: the mesh is
  // rejected).
  auto tet_problem = [&](size_t t) -> std::string {
    const Tet& tet = mesh.tets[t];
    for (int i = 0; i < 4; ++i) {
      if (tet[i] < 0 || tet[i] >= nv)
        return absl::StrFormat("%s: vertex index %d is out of range 1..%d", At(where, t),
                               int64_t{tet[i]} + 1, nv);
      for (int j = 0; j < i; ++j)
        if (tet[i] == tet[j])
          return absl::StrFormat("%s: vertex %d appears twice", At(where, t), tet[i] + 1);
    }
    if (mesh.labels[t] < 1)
      return absl::StrFormat("%s: label %d; tet labels must be >= 1 (0 means the exterior)",
                             At(where, t), mesh.labels[t]);
    return absl::StrFormat(
        "%s: zero volume (vertices %d %d %d %d are coplanar to within rounding); "
        "accept such tets with the allow-degenerate option",
        At(where, t), tet[0] + 1, tet[1] + 1, tet[2] + 1, tet[3] + 1);
  };
  const int64_t nt = static_cast<int64_t>(mesh.tets.size());
  int64_t first_bad = nt, reoriented = 0, degenerate = 0;
#pragma omp parallel for schedule(static) reduction(min : first_bad) \
    reduction(+ : reoriented, degenerate)
  for (int64_t t = 0; t < nt; ++t) {
    Tet& tet = mesh.tets[t];
    bool ok = mesh.labels[t] >= 1;
    for (int i = 0; i < 4; ++i) {
      ok &= tet[i] >= 0 && tet[i] < nv;
      for (int j = 0; j < i; ++j) ok &= tet[i] != tet[j];
    }
    if (!ok) {
      first_bad = std::min(first_bad, t);
      continue;
    }
    const int s = CertainOrientation(mesh.points[tet[0]], mesh.points[tet[1]],
                                     mesh.points[tet[2]], mesh.points[tet[3]]);
    if (s < 0) {
      std::swap(tet[2], tet[3]);
      ++reoriented;
    } else if (s == 0) {
      if (!options.allow_degenerate) first_bad = std::min(first_bad, t);
      else ++degenerate;
    }
  }
  if (first_bad < nt)
    return absl::InvalidArgumentError(tet_problem(static_cast<size_t>(first_bad)));
  r.reoriented = static_cast<size_t>(reoriented);
  r.degenerate = static_cast<size_t>(degenerate);
  for (size_t i = 0; i < mesh.triangles.size(); ++i)
    for (int32_t v : mesh.triangles[i])
      if (v < 0 || v >= nv)
        return absl::InvalidArgumentError(absl::StrFormat(
            "triangle %d: vertex index %d is out of range 1..%d", i + 1, int64_t{v} + 1, nv));
  FaceMatchError fe;
  auto nb = BuildTetNeighbors(mesh, &fe);
  if (!nb.ok()) {
    std::string msg(nb.status().message());
    if (!fe.tets.empty() && where) {
      std::vector<std::string> parts;
      for (int32_t t : fe.tets) parts.push_back(At(where, t));
      msg += absl::StrCat("; ", absl::StrJoin(parts, ", "));
    }
    return absl::InvalidArgumentError(msg);
  }
  if (neighbors) *neighbors = *std::move(nb);
  return absl::OkStatus();
}

}  // namespace tetflow
