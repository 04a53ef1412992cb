#include "core/topology/vertex_star.h"

#include <algorithm>

namespace tetflow::topology {

bool VertexStar(const MutableMesh& m, int32_t seed, int32_t v, int limit,
                std::vector<int32_t>* star) {
  star->clear();
  const Tet& s = m.tet(seed);
  if (std::find(s.begin(), s.end(), v) == s.end()) return false;
  star->push_back(seed);
  // Breadth first; the stars are small (tens of tets), so membership is a linear scan.
  for (size_t i = 0; i < star->size(); ++i) {
    const int32_t t = (*star)[i];
    const Tet& tv = m.tet(t);
    for (int f = 0; f < 4; ++f) {
      if (tv[f] == v) continue;  // the face opposite v does not contain it
      const int32_t n = m.neighbor(t, f);
      if (n == kNoTet || std::find(star->begin(), star->end(), n) != star->end()) continue;
      if (static_cast<int>(star->size()) >= limit) return false;
      star->push_back(n);
    }
  }
  return true;
}

}  // namespace tetflow::topology
