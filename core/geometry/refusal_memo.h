// Remembers the moves TryMove refused within one step, so that a vertex asking again for the
// same displacement with nothing around it moved is refused without trying: the guard is
// deterministic, the same star and the same displacement give the same refusal. (The trials of
// a refused move leave the vertex's closest-point hint where the last one ended; trying again
// would start the walks from there and end them there.) Steps that sweep the surface several
// times (regularization) refuse the same vertices sweep after sweep.
#pragma once

#include <cstdint>
#include <vector>

#include "core/geometry/move_guard.h"

namespace tetflow {

class RefusalMemo {
 public:
  explicit RefusalMemo(const GeomContext& ctx);

  // Whether TryMove(v, d) in sweep `sweep` would be refused again: it was refused with exactly
  // this d and no vertex sharing an element with v has moved since.
  bool Refused(const GeomContext& ctx, int32_t v, const Vec3& d, int sweep) const;
  // Records the outcome of TryMove(v, d) in sweep `sweep`. Writes only v's entries: safe within a
  // colour of ForEachColoured.
  void Record(int32_t v, const Vec3& d, int sweep, bool moved);

 private:
  int64_t Seq(int32_t v, int sweep) const { return int64_t(sweep) * ncolours_ + colour_[v]; }
  std::vector<int32_t> colour_;     // colour of each movable vertex (-1: not movable)
  std::vector<int64_t> moved_at_;   // sequence number (sweep, colour) of v's last move, -1 if none
  std::vector<int64_t> refused_at_; // sequence number of v's last refusal, -1 if none
  std::vector<Vec3> refused_d_;     // the displacement refused
  int64_t ncolours_ = 0;
};

}  // namespace tetflow
