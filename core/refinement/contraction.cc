// Vertex removal by edge contraction (vertex_operation.h).
#include <algorithm>
#include <limits>

#include "core/mesh/orientation.h"
#include "core/refinement/vertex_operation.h"
#include "core/topology/vertex_star.h"

namespace tetflow::refinement {
namespace {

using FaceKey = std::array<int32_t, 3>;
constexpr int32_t kExterior = std::numeric_limits<int32_t>::min();

FaceKey Sorted(int32_t x, int32_t y, int32_t z) {
  FaceKey k = {x, y, z};
  std::sort(k.begin(), k.end());
  return k;
}

FaceKey FaceOf(const Tet& t, int f, int32_t from, int32_t to) {
  auto r = [&](int32_t x) { return x == from ? to : x; };
  return Sorted(r(t[kTetFaces[f][0]]), r(t[kTetFaces[f][1]]), r(t[kTetFaces[f][2]]));
}

bool Degenerate(const FaceKey& k) { return k[0] == k[1] || k[1] == k[2]; }
bool Has(const FaceKey& k, int32_t v) { return k[0] == v || k[1] == v || k[2] == v; }

// A face with the label on its other side.
struct Side {
  FaceKey key;
  int32_t label, other;
  bool operator<(const Side& o) const { return key < o.key; }
};

// Interface faces (labels differ) as sorted (key, lo, hi); false when one key has two pairs.
bool InterfaceSet(std::vector<Side> sides, std::vector<Side>* out) {
  out->clear();
  for (Side& s : sides) {
    if (s.label == s.other) continue;
    if (s.label > s.other) std::swap(s.label, s.other);
    out->push_back(s);
  }
  std::sort(out->begin(), out->end(), [](const Side& x, const Side& y) {
    return std::tie(x.key, x.label, x.other) < std::tie(y.key, y.label, y.other);
  });
  out->erase(std::unique(out->begin(), out->end(),
                         [](const Side& x, const Side& y) {
                           return x.key == y.key && x.label == y.label && x.other == y.other;
                         }),
             out->end());
  for (size_t i = 1; i < out->size(); ++i)
    if ((*out)[i].key == (*out)[i - 1].key) return false;
  return true;
}

double SignedVolume(const std::vector<Vec3>& p, const Tet& t) {
  return Orient3d(p[t[0]], p[t[1]], p[t[2]], p[t[3]]) / 6.0;
}

}  // namespace

bool EvalContraction(const VertexOpContext& ctx, const MutableMesh& m, int32_t seed, int32_t v,
                     int32_t target, VertexCandidate* c, StarCache* cache) {
  if (!ctx.allow_contraction || v == target) return false;
  const std::vector<VertexClass>& cls = *ctx.classes;
  const VertexClass cv = cls[v];
  if (cv == VertexClass::kFixed) return false;
  if (cv != VertexClass::kInterior) {
    if (!ctx.interface_operations || !ctx.near_input) return false;
    if (cls[target] == VertexClass::kInterior) return false;
    if (cv == VertexClass::kCurve && !ctx.flips->is_curve_edge(v, target)) return false;
  }
  thread_local StarCache own;
  if (cache == nullptr) own.state = 0, cache = &own;
  if (cache->state == 0)
    cache->state = topology::VertexStar(m, seed, v, topology::kMaxCavity / 2, &cache->tets) ? 1 : 2;
  if (cache->state != 1) return false;
  const std::vector<int32_t>& star = cache->tets;
  const std::vector<Vec3>& p = m.points();

  // The new tets: every tet of the star without the edge, v renamed to target.
  c->old_tets = star;
  c->new_tets.clear();
  c->new_labels.clear();
  double q = 2e300;
  thread_local std::vector<std::pair<int32_t, double>> dvol;
  dvol.clear();
  auto add_volume = [&](int32_t label, double dv) {
    for (auto& [l, x] : dvol)
      if (l == label) {
        x += dv;
        return;
      }
    dvol.push_back({label, dv});
  };
  // (First, as the likeliest to refuse: a candidate not above ctx.bound is not wanted.)
  bool has_edge = false;
  for (int32_t t : star) {
    Tet tv = m.tet(t);
    add_volume(m.label(t), -SignedVolume(p, tv));
    if (LocalIndex(tv, target) >= 0) {
      has_edge = true;
      continue;
    }
    tv[LocalIndex(tv, v)] = target;
    q = std::min(q, topology::NewTetQuality(p, tv, m.measure()));
    if (q == kRefused || q <= ctx.bound) return false;
    c->new_tets.push_back(tv);
    c->new_labels.push_back(m.label(t));
    add_volume(m.label(t), SignedVolume(p, tv));
  }
  if (!has_edge || c->new_tets.empty() || static_cast<int>(c->new_tets.size()) > topology::kMaxCavity)
    return false;

  // The region before: outer faces (renamed v -> target) and every face's two labels.
  thread_local std::vector<Side> before, outer, after_sides;
  before.clear();
  outer.clear();
  for (int32_t t : star) {
    const Tet& tv = m.tet(t);
    for (int f = 0; f < 4; ++f) {
      const int32_t n = m.neighbor(t, f);
      const int32_t other = n == kNoTet ? kExterior : m.label(n);
      before.push_back({FaceOf(tv, f, -1, -1), m.label(t), other});
      if (n != kNoTet && std::find(star.begin(), star.end(), n) != star.end()) continue;
      const FaceKey k = FaceOf(tv, f, v, target);
      if (!Degenerate(k)) outer.push_back({k, m.label(t), other});
    }
  }
  // No two outer faces may meet once renamed (the region would pinch).
  std::sort(outer.begin(), outer.end());
  for (size_t i = 1; i < outer.size(); ++i)
    if (outer[i].key == outer[i - 1].key) return false;


  // The new tets' faces: each shared by two new tets, or else exactly one renamed outer face.
  thread_local std::vector<std::pair<FaceKey, int>> faces;  // (key, new tet index)
  faces.clear();
  for (size_t s = 0; s < c->new_tets.size(); ++s)
    for (int f = 0; f < 4; ++f) faces.push_back({FaceOf(c->new_tets[s], f, -1, -1), int(s)});
  std::sort(faces.begin(), faces.end());
  after_sides.clear();
  size_t unmatched = 0;
  for (size_t i = 0; i < faces.size();) {
    size_t j = i;
    while (j < faces.size() && faces[j].first == faces[i].first) ++j;
    const int32_t li = c->new_labels[faces[i].second];
    if (j - i == 2) {
      after_sides.push_back({faces[i].first, li, c->new_labels[faces[i + 1].second]});
    } else if (j - i == 1) {
      auto it = std::lower_bound(outer.begin(), outer.end(), Side{faces[i].first, 0, 0});
      if (it == outer.end() || it->key != faces[i].first) return false;  // a face out of nowhere
      after_sides.push_back({faces[i].first, li, it->other});
      ++unmatched;
    } else {
      return false;
    }
    i = j;
  }
  if (unmatched != outer.size()) return false;  // an outer face left uncovered

  // The interfaces of the region: as before with v renamed, the faces on the edge gone.
  thread_local std::vector<Side> want, got;
  {
    thread_local std::vector<Side> renamed;
    renamed.clear();
    for (Side s : before) {
      for (int32_t& x : s.key)
        if (x == v) x = target;
      std::sort(s.key.begin(), s.key.end());
      if (!Degenerate(s.key)) renamed.push_back(s);
    }
    if (!InterfaceSet(renamed, &want)) return false;
  }
  if (!InterfaceSet(after_sides, &got)) return false;
  if (want.size() != got.size()) return false;
  for (size_t i = 0; i < got.size(); ++i)
    if (want[i].key != got[i].key || want[i].label != got[i].label || want[i].other != got[i].other)
      return false;
  if (cv != VertexClass::kInterior) {
    bool touches = false;  // an interface vertex must lose an interface edge to its target
    for (const Side& s : before)
      if (s.label != s.other && Has(s.key, v) && Has(s.key, target)) touches = true;
    if (!touches) return false;
    // The new interface near v's input patch (surface v: the triangles now at target) or curve
    // (curve v: the curve edges now at target).
    if (cv == VertexClass::kSurface) {
      for (const Side& s : got) {
        if (!Has(s.key, target)) continue;
        const Vec3 &x = p[s.key[0]], &y = p[s.key[1]], &z = p[s.key[2]];
        if (!ctx.near_input(v, (x + y + z) / 3.0) || !ctx.near_input(v, 0.5 * (x + y)) ||
            !ctx.near_input(v, 0.5 * (y + z)) || !ctx.near_input(v, 0.5 * (x + z)))
          return false;
      }
    } else {
      for (int32_t t : star)
        for (int32_t x : m.tet(t))
          if (x != v && x != target && ctx.flips->is_curve_edge(v, x) &&
              !ctx.near_input(v, 0.5 * (p[x] + p[target])))
            return false;
    }
  }

  // Volumes: interior contractions change none (to round-off); others spend the budget.
  c->volume_delta.clear();
  if (cv != VertexClass::kInterior) {
    for (auto [l, dv] : dvol) {
      if (ctx.flips->budget != nullptr && !ctx.flips->budget->Allows(l, dv)) return false;
      c->volume_delta.push_back({l, dv});
    }
  }
  c->op = VertexOp::kContraction;
  c->min_q = q;
  c->vertex = v;
  c->target = target;
  c->cls = cv;
  c->parent = -1;
  c->split_a = c->split_b = -1;
  return true;
}

}  // namespace tetflow::refinement
