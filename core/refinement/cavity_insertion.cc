// Vertex insertion into a grown cavity (vertex_operation.h), after Stellar's insertion: the
// cavity starts as the bad tet (or the two tets of one of its faces) and grows across the face of
// its worst new tet, one tet at a time, the best cavity seen being kept.
#include <algorithm>
#include <cmath>
#include <limits>

#include "core/refinement/cavity.h"
#include "core/refinement/vertex_operation.h"
#include "core/topology/vertex_placement.h"

namespace tetflow::refinement {
namespace {

using topology::NewTetQuality;

// Growth steps tried: cavities of up to this many tets more than the start (Stellar's cavities
// rarely exceed a dozen tets).
constexpr int kMaxGrowth = 12;

}  // namespace

Tet Cone(const MutableMesh& m, const CavityFace& f, int32_t nv) {
  Tet t = m.tet(f.tet);
  t[f.local] = nv;
  return t;
}

std::array<int32_t, 3> SortedFace(const Tet& t, int local) {
  std::array<int32_t, 3> k = {t[kTetFaces[local][0]], t[kTetFaces[local][1]], t[kTetFaces[local][2]]};
  std::sort(k.begin(), k.end());
  return k;
}

void CavityBoundary(const MutableMesh& m, const std::vector<int32_t>& cav,
                    std::vector<CavityFace>* out, const std::array<int32_t, 3>* skip) {
  out->clear();
  for (size_t i = 0; i < cav.size(); ++i) {
    const int32_t t = cav[i];
    for (int f = 0; f < 4; ++f) {
      const int32_t n = m.neighbor(t, f);
      if (n != kNoTet && std::find(cav.begin(), cav.end(), n) != cav.end()) continue;
      if (skip && SortedFace(m.tet(t), f) == *skip) continue;
      out->push_back({t, f, int(i)});
    }
  }
}

bool ConeIsSound(const MutableMesh& m, const std::vector<int32_t>& cav, const std::vector<CavityFace>& faces,
                 const std::array<int32_t, 3>* split, bool split_skipped) {
  // Sorted flat lists, not hash maps: a failed allocation leaves a std::vector as it was
  // (absl 20220623's maps then free a bad pointer), so std::bad_alloc fails the job alone.
  std::vector<std::pair<uint64_t, int32_t>> edges;  // (edge, label of a face on it), per face edge
  std::vector<int32_t> verts;
  edges.reserve(faces.size() * 3);
  verts.reserve(faces.size() * 3);
  for (const CavityFace& f : faces) {
    const Tet& t = m.tet(f.tet);
    const int32_t l = m.label(f.tet);
    for (int k = 0; k < 3; ++k) {
      const int32_t a = t[kTetFaces[f.local][k]], b = t[kTetFaces[f.local][(k + 1) % 3]];
      verts.push_back(a);
      edges.emplace_back(EdgeKey(a, b), l);
    }
  }
  std::sort(verts.begin(), verts.end());
  verts.erase(std::unique(verts.begin(), verts.end()), verts.end());
  for (int32_t t : cav)
    for (int32_t v : m.tet(t))
      if (!std::binary_search(verts.begin(), verts.end(), v)) return false;  // a vertex would vanish inside the cavity
  auto on_split = [&](uint64_t e) {
    if (!split) return false;
    for (int k = 0; k < 3; ++k)
      if (EdgeKey((*split)[k], (*split)[(k + 1) % 3]) == e) return true;
    return false;
  };
  std::sort(edges.begin(), edges.end());
  int64_t E = 0;
  for (size_t i = 0; i < edges.size();) {
    const uint64_t e = edges[i].first;
    size_t j = i;
    while (j < edges.size() && edges[j].first == e) ++j;
    const size_t count = j - i;
    const bool mixed = edges[i].second != edges[j - 1].second;  // sorted: first != last label
    i = j;
    ++E;
    const bool open_ok = split_skipped && on_split(e);
    if (count != 2 && !(open_ok && count == 1)) return false;
    if (mixed && !on_split(e)) return false;
  }
  const int64_t chi = int64_t(verts.size()) - E + int64_t(faces.size());
  return chi == (split_skipped ? 1 : 2);
}

namespace {

// The worst cone tet over `faces` and its position. A face's cone is the same while the cavity
// grows around it (the vertex stays at its start): `known` keeps it per cavity tet and face
// (NaN: not computed yet).
double WorstCone(const MutableMesh& m, const std::vector<CavityFace>& faces, int32_t nv,
                 std::vector<std::array<double, 4>>& known, int* worst) {
  double q = 2e300;
  for (size_t i = 0; i < faces.size(); ++i) {
    double& qi = known[faces[i].at][faces[i].local];
    if (std::isnan(qi)) qi = NewTetQuality(m.points(), Cone(m, faces[i], nv), m.measure());
    if (qi < q) {
      q = qi;
      *worst = int(i);
    }
  }
  return q;
}

}  // namespace

bool EvalCavityInsertion(const VertexOpContext& ctx, MutableMesh& m, int32_t t, int face,
                         VertexCandidate* c) {
  if (!ctx.allow_insertion) return false;
  const std::vector<VertexClass>& cls = *ctx.classes;
  std::vector<int32_t> cav = {t};
  std::array<int32_t, 3> split{};
  bool on_interface = false, skip_split = false;
  int32_t parent = -1;
  Vec3 start;
  const Tet tv = m.tet(t);
  if (face < 0) {
    start = 0.25 * (m.points()[tv[0]] + m.points()[tv[1]] + m.points()[tv[2]] + m.points()[tv[3]]);
  } else {
    split = SortedFace(tv, face);
    const int32_t u = m.neighbor(t, face);
    on_interface = u == kNoTet || m.label(u) != m.label(t);
    if (on_interface) {
      if (!ctx.interface_operations) return false;
      for (int32_t x : split)
        if (parent < 0 && cls[x] == VertexClass::kSurface) parent = x;
      if (parent < 0) return false;
    }
    if (u != kNoTet) cav.push_back(u);
    skip_split = u == kNoTet;
    start = (m.points()[split[0]] + m.points()[split[1]] + m.points()[split[2]]) / 3.0;
  }
  const int32_t nv = BeginTrial(ctx, m, start);
  if (nv < 0) return false;
  std::vector<CavityFace> faces;
  const std::array<int32_t, 3>* split_ptr = face >= 0 ? &split : nullptr;
  const std::array<int32_t, 3>* skip_ptr = skip_split ? &split : nullptr;
  std::vector<int32_t> best_cav;
  constexpr double kUnknown = std::numeric_limits<double>::quiet_NaN();
  std::vector<std::array<double, 4>> known;
  double best_q = kRefused;
  for (int g = 0; g <= kMaxGrowth; ++g) {
    CavityBoundary(m, cav, &faces, skip_ptr);
    known.resize(cav.size(), {kUnknown, kUnknown, kUnknown, kUnknown});
    int worst = 0;
    const double q = WorstCone(m, faces, nv, known, &worst);
    // On an interface the vertex stays where it starts: q is the candidate's, and one not
    // above ctx.bound is not wanted.
    if (q > best_q && (!on_interface || q > ctx.bound) &&
        ConeIsSound(m, cav, faces, split_ptr, skip_split)) {
      best_q = q;
      best_cav = cav;
    }
    // Grow across the worst face, within its tet's label and not through an interface.
    const CavityFace& wf = faces[worst];
    const int32_t n = m.neighbor(wf.tet, wf.local);
    if (n == kNoTet || m.label(n) != m.label(wf.tet)) break;
    bool joins_other_label = false;
    for (int f = 0; f < 4; ++f) {
      const int32_t x = m.neighbor(n, f);
      if (x != kNoTet && m.label(x) != m.label(n) &&
          std::find(cav.begin(), cav.end(), x) != cav.end())
        joins_other_label = true;
    }
    if (joins_other_label || int(cav.size()) >= topology::kMaxCavity / 8) break;
    cav.push_back(n);
  }
  if (best_q == kRefused) {
    EndTrial(ctx, m);
    return false;
  }
  CavityBoundary(m, best_cav, &faces, skip_ptr);
  c->new_tets.clear();
  c->new_labels.clear();
  for (const CavityFace& f : faces) {
    c->new_tets.push_back(Cone(m, f, nv));
    c->new_labels.push_back(m.label(f.tet));
  }
  Vec3 pos = start;
  double q = best_q;
  if (!on_interface) {
    q = topology::MaxMinVertexPosition(m.points(), nv, c->new_tets.data(), int(c->new_tets.size()),
                                       m.measure(), &pos, 60, ctx.bound);
  }
  EndTrial(ctx, m);
  if (q == kRefused || q <= ctx.bound) return false;
  c->old_tets = best_cav;
  c->SetInsertion(VertexOp::kCavityInsertion, q, nv, pos,
                  on_interface ? VertexClass::kSurface : VertexClass::kInterior, parent);
  return true;
}

}  // namespace tetflow::refinement
