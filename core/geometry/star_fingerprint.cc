#include "core/geometry/star_fingerprint.h"

#include <bit>
#include <string>

namespace tetflow {
namespace {

inline uint64_t Mix(uint64_t h, uint64_t w) {
  uint64_t z = h + w + 0x9E3779B97F4A7C15ull;  // splitmix64's finaliser over the running value
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
inline uint64_t MixPoint(uint64_t h, const Vec3& p) {
  h = Mix(h, std::bit_cast<uint64_t>(p.x()));
  h = Mix(h, std::bit_cast<uint64_t>(p.y()));
  return Mix(h, std::bit_cast<uint64_t>(p.z()));
}

}  // namespace

uint64_t FingerprintSalt(const GeomContext& ctx, const std::string& options_key) {
  uint64_t h = 0;
  for (unsigned char c : options_key) h = Mix(h, c);
  h = Mix(h, std::bit_cast<uint64_t>(ctx.dihedral_floor_cos));
  h = Mix(h, std::bit_cast<uint64_t>(ctx.max_distance));
  return Mix(h, uint64_t(ctx.surface_only));
}

uint64_t StarFingerprint(const GeomContext& ctx, int32_t v, uint64_t salt) {
  const auto& pts = ctx.mesh->points;
  const VertexClass cls = ctx.iface.vertex_class[v];
  uint64_t h = Mix(salt, uint64_t(uint32_t(v)));
  h = Mix(h, uint64_t(cls));
  h = Mix(h, uint64_t(uint32_t(ctx.hint[v])));
  h = Mix(h, uint64_t(uint32_t(ctx.orig_patch[v])) << 32 | uint32_t(ctx.orig_curve[v]));
  const auto tets = ctx.vt.of(v);
  h = Mix(h, tets.size());
  for (int32_t t : tets) {
    const Tet& tv = ctx.mesh->tets[t];
    h = Mix(h, uint64_t(uint32_t(tv[0])) << 32 | uint32_t(tv[1]));
    h = Mix(h, uint64_t(uint32_t(tv[2])) << 32 | uint32_t(tv[3]));
    h = Mix(h, uint64_t(uint32_t(ctx.mesh->labels[t])));
    for (int32_t u : tv) h = MixPoint(h, pts[u]);
  }
  if (cls == VertexClass::kInterior || cls == VertexClass::kFixed) return h;
  // The triangles' corners are corners of v's tets: their positions are in already.
  const auto tris = ctx.tris_of(v);
  h = Mix(h, tris.size());
  for (int32_t t : tris) {
    const Tri& tr = ctx.iface.triangles[t];
    h = Mix(h, uint64_t(uint32_t(tr[0])) << 32 | uint32_t(tr[1]));
    h = Mix(h, uint64_t(uint32_t(tr[2])) << 32 | uint32_t(ctx.iface.triangle_patch[t]));
    for (int32_t u : tr) {
      if (u == v) continue;
      h = Mix(h, uint64_t(ctx.iface.vertex_class[u]) << 32 | uint32_t(ctx.hint[u]));
      h = Mix(h, uint64_t(uint32_t(ctx.orig_patch[u])));
      if (cls == VertexClass::kCurve) h = Mix(h, uint64_t(ctx.iface.is_curve_edge(v, u)));
    }
  }
  return h;
}

}  // namespace tetflow
