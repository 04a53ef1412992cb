#include "core/geometry/refusal_memo.h"

namespace tetflow {

RefusalMemo::RefusalMemo(const GeomContext& ctx) {
  const size_t n = ctx.mesh->points.size();
  colour_.assign(n, -1);
  ncolours_ = int64_t(ctx.colours.size());
  for (int32_t c = 0; c < int32_t(ctx.colours.size()); ++c)
    for (int32_t v : ctx.colours[c]) colour_[v] = c;
  moved_at_.assign(n, -1);
  refused_at_.assign(n, -1);
  refused_d_.assign(n, Vec3::Zero());
}

bool RefusalMemo::Refused(const GeomContext& ctx, int32_t v, const Vec3& d, int sweep) const {
  const int64_t at = refused_at_[v];
  if (at < 0 || colour_[v] < 0 || !(d == refused_d_[v])) return false;
  (void)sweep;
  // What TryMove reads: the tets around v (orientation, quality, volume projector) and its
  // interface triangles (normal, closeness), whose corners are vertices of those tets; in
  // surface mode the triangles alone.
  if (!ctx.surface_only) {
    for (int32_t t : ctx.vt.of(v))
      for (int32_t u : ctx.mesh->tets[t])
        if (moved_at_[u] > at) return false;
  } else {
    for (int32_t t : ctx.tris_of(v))
      for (int32_t u : ctx.iface.triangles[t])
        if (moved_at_[u] > at) return false;
  }
  return true;
}

void RefusalMemo::Record(int32_t v, const Vec3& d, int sweep, bool moved) {
  if (colour_[v] < 0) return;
  if (moved) {
    moved_at_[v] = Seq(v, sweep);
    refused_at_[v] = -1;
  } else {
    refused_at_[v] = Seq(v, sweep);
    refused_d_[v] = d;
  }
}

}  // namespace tetflow
