#include "core/quality/stats.h"

#include "core/quality/cancellable_stats.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>

#include "absl/strings/str_format.h"
#include "core/parallel/first_exception.h"
#include "core/quality/tet_quality.h"

namespace tetflow {
namespace {

constexpr int64_t kBlock = 16384;
constexpr int64_t kPrefetch = 12;  // tets ahead
constexpr double kRadToDeg = 180.0 / std::numbers::pi;
// The paper's bins, compared as numpy.histogram does (right edge of the last bin closed).
constexpr std::array<double, 4> kQEdges = {0.2, 0.4, 0.6, 0.8};

// cos(k degrees), k = 0..180: an angle is in histogram bin k when cos(k) >= its cosine >
// cos(k + 1). With a first guess of the bin per cell of cosines (from the cell's upper end).
constexpr int kGuessCells = 4096;
struct CosineEdges {
  std::array<double, 181> c;
  std::array<uint8_t, kGuessCells> guess;
  CosineEdges();
};

// The 1-degree bin of an angle given by its cosine: the largest k in 0..179 with
// cos(k deg) >= cosine (a binary search).
inline int DegreeBinSearch(const std::array<double, 181>& edges, double cosine) {
  int k = 0;
  for (int step = 128; step > 0; step >>= 1) {
    const int m = k + step;
    k = (m <= 180 && edges[m] >= cosine) ? m : k;
  }
  return std::min(k, 179);
}

CosineEdges::CosineEdges() {
  for (int k = 0; k <= 180; ++k) c[k] = std::cos(k * std::numbers::pi / 180.0);
  c[90] = 0.0;  // cos(pi/2) rounds to 6e-17
  c[180] = -1.0;
  for (int i = 0; i < kGuessCells; ++i)
    guess[i] = uint8_t(DegreeBinSearch(c, -1.0 + 2.0 * (i + 1) / kGuessCells));
}

const CosineEdges& Edges() {
  static const CosineEdges e;
  return e;
}

// DegreeBinSearch's answer from the cell's guess, stepped to the largest k with cos(k) >= cosine
// (the edges decrease strictly, so the steps end there whatever the guess; one or two steps).
inline int DegreeBin(const CosineEdges& e, double cosine) {
  if (!(cosine >= -1.0 && cosine <= 1.0)) return DegreeBinSearch(e.c, cosine);
  int k = e.guess[std::min(kGuessCells - 1, int((cosine + 1.0) * (kGuessCells / 2)))];
  while (k < 180 && e.c[k + 1] >= cosine) ++k;
  while (k > 0 && e.c[k] < cosine) --k;
  return std::min(k, 179);
}

// Cosines of the dihedral thresholds (kDihedralThresholdsDeg, then 160 and 170 degrees), and the
// margin within which a cosine does not decide an angle's side of a threshold or of another
// angle: cosines of unit normals are within 1e-15 of the exact ones, and |d cos| <= |d angle|,
// so a cosine 1e-9 beyond another's is an angle beyond the other's, atan2's rounding included.
constexpr double kCosMargin = 1e-9;
struct ThresholdCosines {
  std::array<double, 4> below;
  double above160, above170;
  ThresholdCosines() {
    for (int k = 0; k < 4; ++k) below[k] = std::cos(kDihedralThresholdsDeg[k] * std::numbers::pi / 180.0);
    above160 = std::cos(160 * std::numbers::pi / 180.0);
    above170 = std::cos(170 * std::numbers::pi / 180.0);
  }
};
const ThresholdCosines& Thresholds() {
  static const ThresholdCosines t;
  return t;
}

struct Partial {
  double q_min = std::numeric_limits<double>::infinity();
  double q_max = -std::numeric_limits<double>::infinity();
  double q_sum = 0, edge_sum = 0, volume = 0;
  double d_min = std::numeric_limits<double>::infinity(), d_max = 0;
  // The cosines at the tets of d_min and d_max: a tet whose cosine is beyond them by kCosMargin
  // cannot change them, and its angle is not computed.
  double c_at_min = -std::numeric_limits<double>::infinity();
  double c_at_max = std::numeric_limits<double>::infinity();
  std::array<int64_t, 5> bins{};
  std::array<int64_t, 4> below{};
  int64_t above160 = 0, above170 = 0, inverted = 0;
  std::array<int64_t, 180> hist{};
  // Per label: tet count and volume, summed in tet order. A std::map: it stays valid when an
  // insertion throws (absl 20220623's flat_hash_map does not: its resize sets the capacity
  // before allocating, and its destructor then frees a bad pointer). Looked up per label run.
  std::map<int32_t, LabelStats> per_label;
  // Interface faces of this block's tets (each counted once: by the lower tet, or by the tet
  // when the other side is the exterior).
  int64_t interface_triangles = 0;
  double interface_area = 0, exterior_area = 0;
  std::vector<uint64_t> pairs;  // (lo << 32) | hi, sorted and unique at the end of the block
};

}  // namespace

QualityStats ComputeStats(const SegmentedMesh& mesh, const TetNeighbors* neighbors) {
  return *ComputeStats(mesh, neighbors, CancelCheck());
}

absl::StatusOr<QualityStats> ComputeStats(const SegmentedMesh& mesh, const TetNeighbors* neighbors,
                                          const CancelCheck& cancelled) {
  QualityStats s;
  s.vertices = static_cast<int64_t>(mesh.points.size());
  s.tets = static_cast<int64_t>(mesh.tets.size());
  s.dihedral_histogram.assign(180, 0);
  const int64_t nt = s.tets;
  TetNeighbors built;
  if (neighbors == nullptr || neighbors->size() != mesh.tets.size()) {
    auto nb = BuildTetNeighbors(mesh, nullptr, cancelled);
    if (absl::IsCancelled(nb.status())) return nb.status();
    if (nb.ok()) built = *std::move(nb);
    neighbors = &built;
  }
  // The interface summary needs neighbours; without them (a non-conforming mesh) it is 0.
  const bool with_interfaces = neighbors->size() == mesh.tets.size();
  const int64_t nblocks = (nt + kBlock - 1) / kBlock;
  std::vector<Partial> parts(nblocks);
  const auto& P = mesh.points;
  const CosineEdges& edges = Edges();
  const ThresholdCosines& thresholds = Thresholds();
  // Groups of blocks between cancellation polls; the partial sums stay per block.
  constexpr int64_t kGroup = 64;
  for (int64_t g0 = 0; g0 < nblocks; g0 += kGroup) {
    if (cancelled && cancelled()) return absl::CancelledError("cancelled while computing statistics");
    const int64_t g1 = std::min(nblocks, g0 + kGroup);
    FirstException ex;  // the per-label maps and pair lists allocate (core/parallel/first_exception.h)
#pragma omp parallel for schedule(dynamic, 1)
    for (int64_t b = g0; b < g1; ++b) ex.Run([&] {
      Partial& p = parts[b];
      const int64_t end = std::min(nt, (b + 1) * kBlock);
      int32_t last_label = 0;
      LabelStats* last = nullptr;  // the entry of last_label (the map does not grow between)
      for (int64_t t = b * kBlock; t < end; ++t) {
        // The points and neighbour labels of a tet a few ahead are fetched early: they are
        // scattered in memory unless the file orders its tets spatially.
        if (t + kPrefetch < end) {
          const Tet& w = mesh.tets[t + kPrefetch];
          for (int i = 0; i < 4; ++i) __builtin_prefetch(P[w[i]].data());
          if (with_interfaces)
            for (int32_t o : (*neighbors)[t + kPrefetch])
              if (o != kNoTet) __builtin_prefetch(&mesh.labels[o]);
        }
        const Tet& v = mesh.tets[t];
        const Vec3 &a = P[v[0]], &bb = P[v[1]], &c = P[v[2]], &d = P[v[3]];
        const double V = SignedVolume(a, bb, c, d);
        const double ss = SumSquaredEdges(a, bb, c, d);
        double q = ss > 0 ? kLiuJoeConstant * V / (ss * std::sqrt(ss)) : 0.0;
        if (std::isnan(q)) q = 0.0;
        p.q_min = std::min(p.q_min, q);
        p.q_max = std::max(p.q_max, q);
        p.q_sum += q;
        p.volume += V;
        int bin = 0;
        while (bin < 4 && q >= kQEdges[bin]) ++bin;
        ++p.bins[bin];
        if (V <= 0) ++p.inverted;
        for (const auto& e : kTetEdges) p.edge_sum += (P[v[e[1]]] - P[v[e[0]]]).norm();
        const DihedralCosines dh = ComputeDihedralCosines(a, bb, c, d);
        for (double x : dh.cosine) ++p.hist[DegreeBin(edges, x)];
        // The extreme angles in degrees (SummarizeDihedrals' min and max), computed only where a
        // cosine does not decide (kCosMargin); a NaN cosine decides nothing.
        double lo = 0, hi = 0;
        bool have_lo = false, have_hi = false;
        auto lo_deg = [&] {
          if (!have_lo) lo = dh.Angle(dh.lo) * kRadToDeg, have_lo = true;
          return lo;
        };
        auto hi_deg = [&] {
          if (!have_hi) hi = dh.hi == dh.lo ? lo_deg() : dh.Angle(dh.hi) * kRadToDeg, have_hi = true;
          return hi;
        };
        const double c_lo = dh.cosine[dh.lo], c_hi = dh.cosine[dh.hi];
        if (!(c_lo < p.c_at_min - kCosMargin) && lo_deg() < p.d_min) p.d_min = lo, p.c_at_min = c_lo;
        if (!(c_hi > p.c_at_max + kCosMargin) && p.d_max < hi_deg()) p.d_max = hi, p.c_at_max = c_hi;
        // Whether the angle is below (above) a threshold of cosine t: by the cosine when beyond
        // the margin, else by the angle.
        auto below = [&](double t, double deg) {
          return c_lo > t + kCosMargin || (!(c_lo < t - kCosMargin) && lo_deg() < deg);
        };
        auto above = [&](double t, double deg) {
          return c_hi < t - kCosMargin || (!(c_hi > t + kCosMargin) && hi_deg() > deg);
        };
        for (int k = 0; k < 4; ++k)
          if (below(thresholds.below[k], kDihedralThresholdsDeg[k])) ++p.below[k];
        if (above(thresholds.above160, 160)) ++p.above160;
        if (above(thresholds.above170, 170)) ++p.above170;
        const int32_t la = mesh.labels[t];
        if (la != last_label || last == nullptr) {
          last_label = la;
          last = &p.per_label[la];
        }
        ++last->tets;
        last->volume += V;
        if (!with_interfaces) continue;
        for (int f = 0; f < 4; ++f) {
          const int32_t o = (*neighbors)[t][f];
          if (o != kNoTet && o < t) continue;
          const int32_t lb = o == kNoTet ? 0 : mesh.labels[o];
          if (la == lb) continue;
          const auto& fv = kTetFaces[f];
          const double area =
              0.5 * (P[v[fv[1]]] - P[v[fv[0]]]).cross(P[v[fv[2]]] - P[v[fv[0]]]).norm();
          ++p.interface_triangles;
          (lb == 0 ? p.exterior_area : p.interface_area) += area;
          const uint32_t l0 = static_cast<uint32_t>(std::min(la, lb));
          const uint32_t l1 = static_cast<uint32_t>(std::max(la, lb));
          const uint64_t key = (uint64_t{l0} << 32) | l1;
          if (p.pairs.empty() || p.pairs.back() != key) p.pairs.push_back(key);
        }
      }
      std::sort(p.pairs.begin(), p.pairs.end());
      p.pairs.erase(std::unique(p.pairs.begin(), p.pairs.end()), p.pairs.end());
    });
    ex.RethrowIfAny();
  }
  // Label pairs of interface triangles, gathered from the blocks then sorted (a failed allocation
  // leaves a std::vector as it was; absl 20220623's flat_hash_set then frees a bad pointer).
  std::vector<uint64_t> pairs;
  if (nt > 0) {
    s.q_min = std::numeric_limits<double>::infinity();
    s.q_max = -std::numeric_limits<double>::infinity();
    s.dihedral_min = std::numeric_limits<double>::infinity();
    double q_sum = 0, e_sum = 0;
    for (const Partial& p : parts) {
      s.q_min = std::min(s.q_min, p.q_min);
      s.q_max = std::max(s.q_max, p.q_max);
      q_sum += p.q_sum;
      e_sum += p.edge_sum;
      s.total_volume += p.volume;
      s.dihedral_min = std::min(s.dihedral_min, p.d_min);
      s.dihedral_max = std::max(s.dihedral_max, p.d_max);
      for (int k = 0; k < 5; ++k) s.q_bins[k] += p.bins[k];
      for (int k = 0; k < 4; ++k) s.min_dihedral_below[k] += p.below[k];
      s.max_dihedral_above_160 += p.above160;
      s.max_dihedral_above_170 += p.above170;
      s.inverted += p.inverted;
      for (int k = 0; k < 180; ++k) s.dihedral_histogram[k] += p.hist[k];
      // Each label's partial sums are added in block order (the map's order does not matter).
      for (const auto& [label, part] : p.per_label) {
        LabelStats& l = s.per_label[label];
        l.tets += part.tets;
        l.volume += part.volume;
      }
      s.interface_triangles += p.interface_triangles;
      s.interface_area += p.interface_area;
      s.exterior_area += p.exterior_area;
      pairs.insert(pairs.end(), p.pairs.begin(), p.pairs.end());
    }
    std::sort(pairs.begin(), pairs.end());
    pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
    s.q_avg = q_sum / static_cast<double>(nt);
    s.edge_length_mean = e_sum / (6.0 * static_cast<double>(nt));
  }
  s.labels = static_cast<int64_t>(s.per_label.size());
  s.patches = static_cast<int64_t>(pairs.size());
  for (uint64_t k : pairs)
    if ((k >> 32) == 0) ++s.exterior_patches;
  return s;
}

nlohmann::json StatsToJson(const QualityStats& s, bool with_histogram) {
  nlohmann::json j;
  j["vertices"] = s.vertices;
  j["tets"] = s.tets;
  j["Q_min"] = s.q_min;
  j["Q_max"] = s.q_max;
  j["Q_avg"] = s.q_avg;
  j["Q_bins"] = s.q_bins;
  j["Q_lt_0.2"] = s.q_bins[0];
  j["dihedral_min"] = s.dihedral_min;
  j["dihedral_max"] = s.dihedral_max;
  for (int k = 0; k < 4; ++k)
    j[absl::StrFormat("min_dihedral_lt_%d", static_cast<int>(kDihedralThresholdsDeg[k]))] =
        s.min_dihedral_below[k];
  j["max_dihedral_gt_160"] = s.max_dihedral_above_160;
  j["max_dihedral_gt_170"] = s.max_dihedral_above_170;
  j["inverted"] = s.inverted;
  j["edge_len_mean"] = s.edge_length_mean;
  j["labels"] = s.labels;
  j["patches"] = s.patches;
  j["exterior_patches"] = s.exterior_patches;
  j["interface_triangles"] = s.interface_triangles;
  j["interface_area"] = s.interface_area;
  j["exterior_area"] = s.exterior_area;
  j["total_volume"] = s.total_volume;
  nlohmann::json lv = nlohmann::json::object(), lt = nlohmann::json::object();
  for (const auto& [label, l] : s.per_label) {
    lv[std::to_string(label)] = l.volume;
    lt[std::to_string(label)] = l.tets;
  }
  j["label_volumes"] = lv;
  j["label_tets"] = lt;
  if (with_histogram) j["dihedral_histogram"] = s.dihedral_histogram;
  return j;
}

std::string StatsToText(const QualityStats& s) {
  std::string out;
  absl::StrAppendFormat(&out, "vertices %d  tets %d  labels %d\n", s.vertices, s.tets, s.labels);
  absl::StrAppendFormat(&out, "Q min %.4f  max %.4f  avg %.4f\n", s.q_min, s.q_max, s.q_avg);
  absl::StrAppendFormat(&out,
                        "Q bins [0,.2) %d  [.2,.4) %d  [.4,.6) %d  [.6,.8) %d  [.8,1] %d\n",
                        s.q_bins[0], s.q_bins[1], s.q_bins[2], s.q_bins[3], s.q_bins[4]);
  absl::StrAppendFormat(&out, "dihedral min %.3f  max %.3f deg\n", s.dihedral_min, s.dihedral_max);
  absl::StrAppendFormat(&out, "tets with min dihedral <5 %d  <10 %d  <15 %d  <20 %d;  max >160 %d  >170 %d\n",
                        s.min_dihedral_below[0], s.min_dihedral_below[1], s.min_dihedral_below[2],
                        s.min_dihedral_below[3], s.max_dihedral_above_160, s.max_dihedral_above_170);
  absl::StrAppendFormat(&out, "inverted %d  mean edge %.6g  total volume %.10g\n", s.inverted,
                        s.edge_length_mean, s.total_volume);
  absl::StrAppendFormat(&out, "interfaces: %d patches (%d exterior), %d triangles, area %.6g (+ exterior %.6g)\n",
                        s.patches, s.exterior_patches, s.interface_triangles, s.interface_area,
                        s.exterior_area);
  out += "label      tets        volume\n";
  for (const auto& [label, l] : s.per_label)
    absl::StrAppendFormat(&out, "%5d %9d  %.10g\n", label, l.tets, l.volume);
  return out;
}

std::string StatsOneLine(const QualityStats& s) {
  return absl::StrFormat(
      "Q min %.4f avg %.4f  Q<0.2 %d  dihedral %.2f..%.2f  <10deg %d  inverted %d", s.q_min,
      s.q_avg, s.q_bins[0], s.dihedral_min, s.dihedral_max, s.min_dihedral_below[1], s.inverted);
}

}  // namespace tetflow
