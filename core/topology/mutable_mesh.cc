#include "core/topology/mutable_mesh.h"

#include <algorithm>

#include "absl/container/inlined_vector.h"
#include "absl/strings/str_format.h"
#include "core/mesh/cancellable_setup.h"
#include "core/quality/tet_quality.h"

namespace tetflow::topology {
namespace {

using FaceKey = std::array<int32_t, 3>;

FaceKey SortedFace(const Tet& t, int f) {
  FaceKey k = {t[kTetFaces[f][0]], t[kTetFaces[f][1]], t[kTetFaces[f][2]]};
  if (k[0] > k[1]) std::swap(k[0], k[1]);
  if (k[1] > k[2]) std::swap(k[1], k[2]);
  if (k[0] > k[1]) std::swap(k[0], k[1]);
  return k;
}

double Q(FlipMeasure m, const std::vector<Vec3>& p, const Tet& t) {
  return TetFlipMeasure(m, p[t[0]], p[t[1]], p[t[2]], p[t[3]]);
}

}  // namespace

absl::StatusOr<MutableMesh> MutableMesh::Build(const SegmentedMesh& mesh, FlipMeasure measure,
                                               const std::function<bool()>& cancelled,
                                               const TetNeighbors* neighbors) {
  if (mesh.labels.size() != mesh.tets.size())
    return absl::InvalidArgumentError(absl::StrFormat(
        "topology: mesh has %d tets but %d labels", mesh.tets.size(), mesh.labels.size()));
  MutableMesh m;
  if (neighbors != nullptr && neighbors->size() == mesh.tets.size()) {
    m.nbr_ = *neighbors;
  } else {
    auto nb = BuildTetNeighbors(mesh, nullptr, cancelled);
    if (absl::IsCancelled(nb.status())) return nb.status();
    if (!nb.ok())
      return absl::InvalidArgumentError(
          absl::StrCat("topology: input mesh is not conforming: ", nb.status().message()));
    m.nbr_ = std::move(*nb);
  }
  m.points_ = &mesh.points;
  m.measure_ = measure;
  m.tets_ = mesh.tets;
  m.labels_ = mesh.labels;
  m.alive_.assign(mesh.tets.size(), 1);
  m.quality_.resize(mesh.tets.size());
  const int64_t nt = static_cast<int64_t>(mesh.tets.size());
#pragma omp parallel for schedule(static)
  for (int64_t t = 0; t < nt; ++t) m.quality_[t] = Q(measure, mesh.points, mesh.tets[t]);
  m.alive_count_ = static_cast<int64_t>(mesh.tets.size());
  return m;
}

absl::Status MutableMesh::Replace(const int32_t* old_tets, int n_old, const Tet* new_tets,
                                  const int32_t* new_labels, int n_new, int32_t* out_slots,
                                  bool uncovered_become_exterior) {
  if (n_old > kMaxCavity || n_new > kMaxCavity || n_old <= 0 || n_new < 0)
    return absl::InternalError(
        absl::StrFormat("topology: cavity of %d -> %d tets out of range", n_old, n_new));
  // Outer faces of the cavity with their outer neighbour and that neighbour's face index.
  struct Outer {
    FaceKey key;
    int32_t tet;  // outer neighbour or kNoTet
    int face;     // its face index pointing into the cavity
    int used;
  };
  // Flips' cavities fit the inline sizes; vertex insertion and removal may exceed them.
  absl::InlinedVector<Outer, 4 * kMaxOld> outer(4 * static_cast<size_t>(n_old));
  int n_outer = 0;
  auto is_old = [&](int32_t t) {
    for (int i = 0; i < n_old; ++i)
      if (old_tets[i] == t) return true;
    return false;
  };
  for (int i = 0; i < n_old; ++i) {
    const int32_t o = old_tets[i];
    for (int f = 0; f < 4; ++f) {
      const int32_t n = nbr_[o][f];
      if (n != kNoTet && is_old(n)) continue;
      int back = -1;
      if (n != kNoTet)
        for (int j = 0; j < 4; ++j)
          if (nbr_[n][j] == o) back = j;
      outer[n_outer++] = {SortedFace(tets_[o], f), n, back, 0};
    }
  }
  // Faces of the new tets: matched among themselves or with an outer face.
  absl::InlinedVector<std::array<int32_t, 4>, kMaxNew> link(n_new);  // >= 0: new tet index*4+face; -2-k: outer k; kNoTet
  absl::InlinedVector<std::array<FaceKey, 4>, kMaxNew> keys(n_new);
  for (int s = 0; s < n_new; ++s)
    for (int f = 0; f < 4; ++f) keys[s][f] = SortedFace(new_tets[s], f);
  for (int s = 0; s < n_new; ++s) link[s].fill(kNoTet - 100);
  for (int s = 0; s < n_new; ++s)
    for (int f = 0; f < 4; ++f) {
      if (link[s][f] != kNoTet - 100) continue;
      int32_t found = kNoTet;
      for (int s2 = s + 1; s2 < n_new && found == kNoTet; ++s2)
        for (int f2 = 0; f2 < 4; ++f2)
          if (link[s2][f2] == kNoTet - 100 && keys[s2][f2] == keys[s][f]) {
            found = s2 * 4 + f2;
            break;
          }
      if (found != kNoTet) {
        link[s][f] = found;
        link[found / 4][found % 4] = s * 4 + f;
        continue;
      }
      for (int k = 0; k < n_outer; ++k)
        if (outer[k].key == keys[s][f]) {
          if (outer[k].used++ == 0) found = -2 - k;
        }
      if (found == kNoTet) {
        link[s][f] = kNoTet;  // a new exterior face
      } else {
        link[s][f] = found;
      }
    }
  for (int k = 0; k < n_outer; ++k)
    if (outer[k].tet != kNoTet && outer[k].used != 1 &&
        !(uncovered_become_exterior && outer[k].used == 0))
      return absl::InternalError(absl::StrFormat(
          "topology: new tets cover the cavity's outer face (%d %d %d) %d times (want 1)",
          outer[k].key[0], outer[k].key[1], outer[k].key[2], outer[k].used));
  // Slots: the old ones first, then the free list, then new ones.
  absl::InlinedVector<int32_t, kMaxNew> slot(n_new);
  for (int s = 0; s < n_new; ++s) {
    if (s < n_old) {
      slot[s] = old_tets[s];
    } else if (!free_.empty()) {
      slot[s] = free_.back();
      free_.pop_back();
    } else {
      slot[s] = static_cast<int32_t>(tets_.size());
      tets_.emplace_back();
      labels_.push_back(0);
      quality_.push_back(0);
      nbr_.push_back({kNoTet, kNoTet, kNoTet, kNoTet});
      alive_.push_back(0);
    }
  }
  for (int k = 0; k < n_outer; ++k)
    if (outer[k].tet != kNoTet && outer[k].used == 0) nbr_[outer[k].tet][outer[k].face] = kNoTet;
  for (int i = n_new; i < n_old; ++i) {
    alive_[old_tets[i]] = 0;
    nbr_[old_tets[i]] = {kNoTet, kNoTet, kNoTet, kNoTet};
    free_.push_back(old_tets[i]);
  }
  for (int s = 0; s < n_new; ++s) {
    const int32_t t = slot[s];
    tets_[t] = new_tets[s];
    labels_[t] = new_labels[s];
    quality_[t] = Q(measure_, *points_, new_tets[s]);
    alive_[t] = 1;
    for (int f = 0; f < 4; ++f) {
      const int32_t l = link[s][f];
      if (l >= 0) {
        nbr_[t][f] = slot[l / 4];
      } else if (l == kNoTet) {
        nbr_[t][f] = kNoTet;
      } else {
        const Outer& o = outer[-2 - l];
        nbr_[t][f] = o.tet;
        if (o.tet != kNoTet) nbr_[o.tet][o.face] = t;
      }
    }
  }
  alive_count_ += n_new - n_old;
  if (out_slots)
    for (int s = 0; s < n_new; ++s) out_slots[s] = slot[s];
  return absl::OkStatus();
}

void MutableMesh::EnableVertexMoves(std::vector<Vec3>* points) {
  if (points == points_) movable_points_ = points;
}

int32_t MutableMesh::AddVertex(const Vec3& p) {
  if (movable_points_ == nullptr) return -1;
  movable_points_->push_back(p);
  return static_cast<int32_t>(movable_points_->size() - 1);
}

void MutableMesh::PlaceTrialVertex(const Vec3& p) {
  if (movable_points_ != nullptr && !movable_points_->empty()) movable_points_->back() = p;
}

void MutableMesh::RemoveLastVertex() {
  if (movable_points_ != nullptr && !movable_points_->empty()) movable_points_->pop_back();
}

void MutableMesh::MoveVertex(int32_t v, const Vec3& p, const int32_t* star, int n) {
  if (movable_points_ == nullptr) return;
  (*movable_points_)[v] = p;
  for (int i = 0; i < n; ++i) quality_[star[i]] = Q(measure_, *points_, tets_[star[i]]);
}

absl::Status MutableMesh::CheckConsistency() const {
  for (int32_t t = 0; t < num_slots(); ++t) {
    if (!alive(t)) continue;
    for (int f = 0; f < 4; ++f) {
      const int32_t n = nbr_[t][f];
      if (n == kNoTet) continue;
      if (!alive(n))
        return absl::InternalError(absl::StrFormat("tet %d face %d points to dead tet %d", t, f, n));
      int back = -1;
      for (int j = 0; j < 4; ++j)
        if (nbr_[n][j] == t) back = j;
      if (back < 0 || SortedFace(tets_[n], back) != SortedFace(tets_[t], f))
        return absl::InternalError(
            absl::StrFormat("tet %d face %d and neighbour %d do not share the face", t, f, n));
    }
  }
  return absl::OkStatus();
}

void MutableMesh::Compact(SegmentedMesh& mesh, TetNeighbors* neighbors) const {
  mesh.tets.clear();
  mesh.labels.clear();
  mesh.tets.reserve(alive_count_);
  mesh.labels.reserve(alive_count_);
  std::vector<int32_t> dense;
  if (neighbors) dense.assign(tets_.size(), kNoTet);
  for (int32_t t = 0; t < num_slots(); ++t)
    if (alive(t)) {
      if (neighbors) dense[t] = static_cast<int32_t>(mesh.tets.size());
      mesh.tets.push_back(tets_[t]);
      mesh.labels.push_back(labels_[t]);
    }
  if (!neighbors) return;
  neighbors->resize(mesh.tets.size());
  for (int32_t t = 0; t < num_slots(); ++t)
    if (alive(t))
      for (int f = 0; f < 4; ++f)
        (*neighbors)[dense[t]][f] = nbr_[t][f] == kNoTet ? kNoTet : dense[nbr_[t][f]];
}

}  // namespace tetflow::topology
