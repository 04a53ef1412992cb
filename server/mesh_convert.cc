#include "server/mesh_convert.h"

#include "core/io/mesh_io.h"
#include "core/mesh/validate.h"

#include <cstring>

#include "absl/strings/str_cat.h"
#include "core/pipeline/pipeline.h"

namespace tetflow::server {
namespace {

constexpr char kMagic[4] = {'T', 'F', 'M', '1'};

template <typename T>
void Put(std::string& out, const T* data, size_t n) {
  out.append(reinterpret_cast<const char*>(data), n * sizeof(T));
}

class Reader {
 public:
  explicit Reader(absl::string_view b) : b_(b) {}
  template <typename T>
  bool Get(T* data, size_t n) {
    const size_t bytes = n * sizeof(T);
    if (n > b_.size() || b_.size() - pos_ < bytes) return false;
    if (bytes) std::memcpy(data, b_.data() + pos_, bytes);
    pos_ += bytes;
    return true;
  }
  bool done() const { return pos_ == b_.size(); }

 private:
  absl::string_view b_;
  size_t pos_ = 0;
};

template <typename T, typename F>
void AppendRepeated(std::vector<T>& v, const F& field) {
  v.insert(v.end(), field.begin(), field.end());
}

}  // namespace

std::string EncodeMesh(const SegmentedMesh& m) {
  std::string out;
  out.reserve(4 + 24 + m.points.size() * 24 + m.tets.size() * 20 + m.triangles.size() * 16);
  out.append(kMagic, 4);
  const uint64_t counts[3] = {m.points.size(), m.tets.size(), m.triangles.size()};
  Put(out, counts, 3);
  for (const Vec3& p : m.points) Put(out, p.data(), 3);
  for (const Tet& t : m.tets) Put(out, t.data(), 4);
  Put(out, m.labels.data(), m.labels.size());
  for (const Tri& t : m.triangles) Put(out, t.data(), 3);
  std::vector<int32_t> tl = m.triangle_labels;
  tl.resize(m.triangles.size(), 0);
  Put(out, tl.data(), tl.size());
  return out;
}

absl::StatusOr<SegmentedMesh> DecodeMesh(absl::string_view bytes) {
  Reader r(bytes);
  char magic[4];
  uint64_t counts[3];
  if (!r.Get(magic, 4) || std::memcmp(magic, kMagic, 4) != 0 || !r.Get(counts, 3))
    return absl::DataLossError("stored mesh: bad header");
  SegmentedMesh m;
  const uint64_t lim = bytes.size();
  if (counts[0] > lim / 24 || counts[1] > lim / 20 || counts[2] > lim / 16)
    return absl::DataLossError("stored mesh: counts larger than the data");
  m.points.resize(counts[0]);
  m.tets.resize(counts[1]);
  m.labels.resize(counts[1]);
  m.triangles.resize(counts[2]);
  m.triangle_labels.resize(counts[2]);
  bool ok = true;
  for (Vec3& p : m.points) ok = ok && r.Get(p.data(), 3);
  for (Tet& t : m.tets) ok = ok && r.Get(t.data(), 4);
  ok = ok && r.Get(m.labels.data(), m.labels.size());
  for (Tri& t : m.triangles) ok = ok && r.Get(t.data(), 3);
  ok = ok && r.Get(m.triangle_labels.data(), m.triangle_labels.size());
  if (!ok || !r.done()) return absl::DataLossError("stored mesh: truncated or trailing data");
  if (m.triangles.empty()) m.triangle_labels.clear();
  return m;
}

void StatsToProto(const QualityStats& s, v1::QualityStats* o) {
  o->Clear();
  o->set_vertices(s.vertices);
  o->set_tets(s.tets);
  o->set_q_min(s.q_min);
  o->set_q_max(s.q_max);
  o->set_q_avg(s.q_avg);
  for (int64_t b : s.q_bins) o->add_q_bins(b);
  o->set_dihedral_min(s.dihedral_min);
  o->set_dihedral_max(s.dihedral_max);
  for (int64_t b : s.min_dihedral_below) o->add_min_dihedral_below(b);
  o->set_max_dihedral_above_160(s.max_dihedral_above_160);
  o->set_max_dihedral_above_170(s.max_dihedral_above_170);
  for (int64_t b : s.dihedral_histogram) o->add_dihedral_histogram(b);
  o->set_inverted(s.inverted);
  o->set_edge_length_mean(s.edge_length_mean);
  for (const auto& [label, ls] : s.per_label) {
    v1::LabelStats& p = (*o->mutable_per_label())[label];
    p.set_tets(ls.tets);
    p.set_volume(ls.volume);
  }
  o->set_labels(s.labels);
  o->set_patches(s.patches);
  o->set_exterior_patches(s.exterior_patches);
  o->set_interface_triangles(s.interface_triangles);
  o->set_interface_area(s.interface_area);
  o->set_exterior_area(s.exterior_area);
  o->set_total_volume(s.total_volume);
}

void StepReportToProto(const StepReport& r, v1::StepEvent* o) {
  o->set_step(r.step);
  o->set_iteration(r.iteration);
  o->set_elapsed_seconds(r.elapsed_seconds);
  o->set_step_seconds(r.step_seconds);
  StatsToProto(r.stats, o->mutable_stats());
  for (const auto& [l, d] : r.volume_drift) (*o->mutable_volume_drift())[l] = d;
  o->set_max_volume_drift(r.max_volume_drift);
  o->set_max_displacement(r.max_displacement);
  o->set_max_interface_distance(r.max_interface_distance);
  for (const auto& [k, v] : r.counters) (*o->mutable_counters())[k] = v;
}

absl::Status MeshAssembler::Add(const v1::MeshChunk& c) {
  bytes_ += int64_t(c.coordinates_size()) * 8 +
            int64_t(c.tet_vertices_size() + c.tet_labels_size() + c.triangle_vertices_size() +
                    c.triangle_labels_size()) * 4 +
            int64_t(c.file_data().size());
  if (bytes_ > max_bytes_)
    return absl::ResourceExhaustedError(absl::StrCat(
        "mesh larger than the server's limit of ", max_bytes_, " bytes (received ", bytes_, ")"));
  AppendRepeated(coordinates_, c.coordinates());
  AppendRepeated(tet_vertices_, c.tet_vertices());
  AppendRepeated(tet_labels_, c.tet_labels());
  AppendRepeated(triangle_vertices_, c.triangle_vertices());
  AppendRepeated(triangle_labels_, c.triangle_labels());
  file_data_.append(c.file_data());
  return absl::OkStatus();
}

absl::StatusOr<SegmentedMesh> MeshAssembler::Finish(const v1::SubmitHeader& h,
                                                    std::string* format_name,
                                                    const std::function<bool()>& cancelled) {
  const bool file = h.encoding() == v1::MESH_ENCODING_FILE;
  // A tangled mesh is refused at submit unless the job asks for untangling.
  bool untangle = false;
  if (auto it = h.options().find("untangle"); it != h.options().end()) {
    ImproveOptions o;
    untangle = SetOption(o, "untangle", it->second).ok() && o.untangle;
  }
  const bool has_arrays = !coordinates_.empty() || !tet_vertices_.empty() || !tet_labels_.empty() ||
                          !triangle_vertices_.empty() || !triangle_labels_.empty();
  if (file) {
    if (has_arrays)
      return absl::InvalidArgumentError("encoding is MESH_ENCODING_FILE but chunks carry arrays");
    if (file_data_.empty()) return absl::InvalidArgumentError("no file_data received");
    ReadOptions ro;
    ro.validate.allow_tangled = untangle;
    ro.validate.cancelled = cancelled;
    if (!h.format().empty()) {
      auto f = ParseFormatName(h.format());
      if (!f.ok()) return absl::InvalidArgumentError(absl::StrCat("header.format: ", f.status().message()));
      ro.format = *f;
    }
    const std::string name = h.file_name().empty() ? std::string("upload") : h.file_name();
    if (ro.format == MeshFormat::kAuto && FormatFromPath(name) == MeshFormat::kAuto)
      return absl::InvalidArgumentError(absl::StrCat(
          "cannot tell the format of '", name, "': set header.format or a file_name with a known extension"));
    ro.max_decoded_bytes = max_decoded_bytes_;
    ReadReport rep;
    auto m = ReadMeshFromBytes(file_data_, name, ro, &rep);
    std::string().swap(file_data_);
    if (!m.ok()) {
      if (absl::IsResourceExhausted(m.status()) || absl::IsCancelled(m.status())) return m.status();
      return absl::InvalidArgumentError(m.status().message());
    }
    *format_name = FormatName(rep.format);
    if (m->tets.empty()) return absl::InvalidArgumentError(absl::StrCat(name, ": no tetrahedra"));
    return m;
  }
  if (!file_data_.empty())
    return absl::InvalidArgumentError("encoding is MESH_ENCODING_ARRAYS but chunks carry file_data");
  *format_name = "arrays";
  if (coordinates_.size() % 3 != 0)
    return absl::InvalidArgumentError(absl::StrCat(
        "coordinates: ", coordinates_.size(), " values is not a multiple of 3 (x y z per vertex)"));
  if (tet_vertices_.size() % 4 != 0)
    return absl::InvalidArgumentError(absl::StrCat(
        "tet_vertices: ", tet_vertices_.size(), " ids is not a multiple of 4"));
  const size_t nt = tet_vertices_.size() / 4;
  if (nt == 0) return absl::InvalidArgumentError("tet_vertices: no tetrahedra");
  if (tet_labels_.size() != nt)
    return absl::InvalidArgumentError(absl::StrCat(
        "tet_labels: ", tet_labels_.size(), " labels for ", nt, " tets (need one per tet)"));
  if (triangle_vertices_.size() % 3 != 0)
    return absl::InvalidArgumentError(absl::StrCat(
        "triangle_vertices: ", triangle_vertices_.size(), " ids is not a multiple of 3"));
  const size_t ntri = triangle_vertices_.size() / 3;
  if (!triangle_labels_.empty() && triangle_labels_.size() != ntri)
    return absl::InvalidArgumentError(absl::StrCat(
        "triangle_labels: ", triangle_labels_.size(), " labels for ", ntri, " triangles"));
  SegmentedMesh m;
  m.points.resize(coordinates_.size() / 3);
  for (size_t i = 0; i < m.points.size(); ++i)
    m.points[i] = Vec3(coordinates_[3 * i], coordinates_[3 * i + 1], coordinates_[3 * i + 2]);
  std::vector<double>().swap(coordinates_);
  m.tets.resize(nt);
  for (size_t t = 0; t < nt; ++t)
    for (int k = 0; k < 4; ++k) m.tets[t][k] = tet_vertices_[4 * t + k];
  std::vector<int32_t>().swap(tet_vertices_);
  m.labels = std::move(tet_labels_);
  m.triangles.resize(ntri);
  for (size_t t = 0; t < ntri; ++t)
    for (int k = 0; k < 3; ++k) m.triangles[t][k] = triangle_vertices_[3 * t + k];
  m.triangle_labels = std::move(triangle_labels_);
  if (!m.triangles.empty() && m.triangle_labels.empty()) m.triangle_labels.assign(ntri, 0);
  ValidateReport rep;
  ValidateOptions vo = ReadOptions{}.validate;
  vo.allow_tangled = untangle;
  vo.cancelled = cancelled;
  absl::Status s = ValidateAndOrient(
      m, vo,
      [](size_t t) { return absl::StrCat("tet_vertices[", 4 * t, "..", 4 * t + 3, "]"); }, &rep);
  if (absl::IsCancelled(s)) return s;
  if (!s.ok()) return absl::InvalidArgumentError(absl::StrCat("arrays: ", s.message()));
  return m;
}

bool ForEachArrayChunk(const SegmentedMesh& m, size_t chunk_bytes,
                       const std::function<bool(const v1::MeshChunk&)>& emit) {
  chunk_bytes = std::max<size_t>(chunk_bytes, 1024);
  v1::MeshChunk c;
  size_t used = 0;
  auto flush = [&]() -> bool {
    if (used == 0) return true;
    bool ok = emit(c);
    c.Clear();
    used = 0;
    return ok;
  };
  for (const Vec3& p : m.points) {
    if (used + 24 > chunk_bytes && !flush()) return false;
    c.add_coordinates(p.x());
    c.add_coordinates(p.y());
    c.add_coordinates(p.z());
    used += 24;
  }
  for (const Tet& t : m.tets) {
    if (used + 16 > chunk_bytes && !flush()) return false;
    for (int32_t v : t) c.add_tet_vertices(v);
    used += 16;
  }
  for (int32_t l : m.labels) {
    if (used + 4 > chunk_bytes && !flush()) return false;
    c.add_tet_labels(l);
    used += 4;
  }
  for (const Tri& t : m.triangles) {
    if (used + 12 > chunk_bytes && !flush()) return false;
    for (int32_t v : t) c.add_triangle_vertices(v);
    used += 12;
  }
  for (int32_t l : m.triangle_labels) {
    if (used + 4 > chunk_bytes && !flush()) return false;
    c.add_triangle_labels(l);
    used += 4;
  }
  return flush();
}

const std::vector<std::string>& SupportedFormats() {
  static const std::vector<std::string> f = {"mesh", "meshb", "msh", "msh2", "msh4", "vtu", "vtk"};
  return f;
}

}  // namespace tetflow::server
