// Medit binary .meshb (libMeshb layout), versions 1-4: an int32 endianness code (1) and the
// version, then keyword records: int32 code, the position of the next record (int32 for
// versions 1-2, int64 for 3-4), the entry count (int32, int64 for version 4) and the entries.
// Reals are float for version 1 and double otherwise; integers are int32 except for version 4
// (int64). Records other than Vertices/Triangles/Tetrahedra are skipped by their next-record
// position and named in the report.
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/io/binary_reader.h"
#include "core/io/formats.h"
#include "core/io/status_macros.h"

namespace tetflow::io {
namespace {

enum Kwd : int32_t {
  kMeshVersionFormatted = 1,
  kDimension = 3,
  kVertices = 4,
  kEdges = 5,
  kTriangles = 6,
  kQuadrilaterals = 7,
  kTetrahedra = 8,
  kPrisms = 9,
  kHexahedra = 10,
  kCorners = 13,
  kRidges = 14,
  kRequiredVertices = 15,
  kRequiredEdges = 16,
  kRequiredTriangles = 17,
  kRequiredQuadrilaterals = 18,
  kEnd = 54,
};

const char* KwdName(int32_t k) {
  switch (k) {
    case kEdges: return "Edges";
    case kQuadrilaterals: return "Quadrilaterals";
    case kPrisms: return "Prisms";
    case kHexahedra: return "Hexahedra";
    case kCorners: return "Corners";
    case kRidges: return "Ridges";
    case kRequiredVertices: return "RequiredVertices";
    case kRequiredEdges: return "RequiredEdges";
    case kRequiredTriangles: return "RequiredTriangles";
    case kRequiredQuadrilaterals: return "RequiredQuadrilaterals";
    default: return nullptr;
  }
}

struct Layout {
  int version;
  size_t real, integer, pos, count;
};
Layout LayoutOf(int v) {
  return {v, v == 1 ? 4u : 8u, v == 4 ? 8u : 4u, v >= 3 ? 8u : 4u, v == 4 ? 8u : 4u};
}

bool GetSized(BinaryReader& br, size_t size, int64_t* v) {
  if (size == 4) {
    int32_t x;
    if (!br.Get(&x)) return false;
    *v = x;
  } else {
    if (!br.Get(v)) return false;
  }
  return true;
}
bool GetReal(BinaryReader& br, size_t size, double* v) {
  if (size == 4) {
    float x;
    if (!br.Get(&x)) return false;
    *v = x;
    return true;
  }
  return br.Get(v);
}

}  // namespace

absl::Status ParseMeditBinary(absl::string_view data, const std::string& path, ParsedMesh* out) {
  out->format = MeshFormat::kMeditBinary;
  out->where_is_byte = true;
  out->index_base = 1;
  BinaryReader br(data, path);
  int32_t code, version;
  if (!br.Get(&code)) return br.Truncated("the .meshb header");
  if (code != 1) {
    if (ByteSwap(code) != 1)
      return br.ErrorAt(0, "not a Medit binary file (the first int32 is not the code 1)");
    br.set_swap(true);
  }
  if (!br.Get(&version)) return br.Truncated("the .meshb version");
  if (version < 1 || version > 4)
    return br.ErrorAt(4, absl::StrCat("Medit binary version ", version, " is not 1..4"));
  const Layout L = LayoutOf(version);
  SegmentedMesh& m = out->mesh;
  bool have_vertices = false, have_tets = false, have_tris = false, ended = false;
  while (br.remaining() > 0) {
    const size_t at = br.file_offset();
    int32_t kwd;
    int64_t next;
    if (!br.Get(&kwd)) return br.Truncated("a keyword code");
    if (kwd == kEnd) {
      ended = true;
      break;
    }
    if (!GetSized(br, L.pos, &next)) return br.Truncated("a next-keyword position");
    if (kwd == kDimension) {
      int32_t dim;
      if (!br.Get(&dim)) return br.Truncated("the dimension");
      if (dim != 3) return br.ErrorAt(at, absl::StrCat("Dimension ", dim, ": only 3D meshes are supported"));
      continue;
    }
    if (kwd == kMeshVersionFormatted) {  // not written by libMeshb, tolerated
      int32_t v;
      if (!br.Get(&v)) return br.Truncated("the version");
      continue;
    }
    int64_t n;
    if (kwd == kVertices || kwd == kTriangles || kwd == kTetrahedra || KwdName(kwd)) {
      if (!GetSized(br, L.count, &n)) return br.Truncated("an entry count");
      if (n < 0) return br.ErrorAt(at, absl::StrCat("negative entry count ", n));
    }
    if (kwd == kVertices) {
      if (have_vertices) return br.ErrorAt(at, "a second Vertices record");
      have_vertices = true;
      const size_t rec = 3 * L.real + L.integer;
      TF_RETURN_IF_ERROR(br.CheckCount(n, rec, "Vertices"));
      m.points.resize(n);
      for (int64_t i = 0; i < n; ++i) {
        double c[3] = {0, 0, 0};
        int64_t ref = 0;
        for (int k = 0; k < 3; ++k) GetReal(br, L.real, &c[k]);
        GetSized(br, L.integer, &ref);
        if (!std::isfinite(c[0]) || !std::isfinite(c[1]) || !std::isfinite(c[2]))
          return br.ErrorAt(br.file_offset() - rec,
                            absl::StrCat("vertex ", i + 1, ": non-finite coordinate"));
        m.points[i] = Vec3(c[0], c[1], c[2]);
      }
    } else if (kwd == kTetrahedra || kwd == kTriangles) {
      const bool tets = kwd == kTetrahedra;
      if (tets ? have_tets : have_tris)
        return br.ErrorAt(at, tets ? "a second Tetrahedra record" : "a second Triangles record");
      (tets ? have_tets : have_tris) = true;
      const int k = tets ? 4 : 3;
      TF_RETURN_IF_ERROR(br.CheckCount(n, (k + 1) * L.integer, tets ? "Tetrahedra" : "Triangles"));
      auto& where = tets ? out->tet_where : out->tri_where;
      where.resize(n);
      if (tets) {
        m.tets.resize(n);
        m.labels.resize(n);
      } else {
        m.triangles.resize(n);
        m.triangle_labels.resize(n);
      }
      for (int64_t i = 0; i < n; ++i) {
        where[i] = br.file_offset();
        int64_t v[5] = {0, 0, 0, 0, 0};
        for (int j = 0; j <= k; ++j) GetSized(br, L.integer, &v[j]);
        for (int j = 0; j < k; ++j)
          if (v[j] < 1 || v[j] > INT32_MAX) v[j] = 0;  // out of range, reported by the checks
        if (v[k] < INT32_MIN || v[k] > INT32_MAX)
          return br.ErrorAt(where[i], absl::StrCat("ref ", v[k], " does not fit 32 bits"));
        if (tets) {
          m.tets[i] = {int32_t(v[0] - 1), int32_t(v[1] - 1), int32_t(v[2] - 1), int32_t(v[3] - 1)};
          m.labels[i] = static_cast<int32_t>(v[4]);
        } else {
          m.triangles[i] = {int32_t(v[0] - 1), int32_t(v[1] - 1), int32_t(v[2] - 1)};
          m.triangle_labels[i] = static_cast<int32_t>(v[3]);
        }
      }
    } else {
      // Anything else: jump to the next record.
      if (next <= static_cast<int64_t>(at) || next > static_cast<int64_t>(data.size()))
        return br.ErrorAt(at, absl::StrCat("unknown keyword code ", kwd,
                                           " without a valid next-keyword position (", next, ")"));
      const char* name = KwdName(kwd);
      out->ignored.push_back(name ? absl::StrCat(name, ": ", n, " entries ignored (byte ", at, ")")
                                  : absl::StrCat("keyword code ", kwd, " ignored (byte ", at, ")"));
      br.Seek(static_cast<size_t>(next));
      continue;
    }
    if (next != 0 && next != static_cast<int64_t>(br.file_offset()))
      return br.ErrorAt(at, absl::StrCat("the record ends at byte ", br.file_offset(),
                                         " but its next-keyword position says ", next));
  }
  if (!have_vertices) return br.Error("no Vertices record");
  if (!ended) out->ignored.push_back("no End keyword at the end of the file");
  return absl::OkStatus();
}

std::string WriteMeditBinaryVersion(const SegmentedMesh& m, int version) {
  const Layout L = LayoutOf(version);
  std::string o;
  o.reserve(m.points.size() * (3 * L.real + L.integer) + m.tets.size() * 5 * L.integer +
            m.triangles.size() * 4 * L.integer + 256);
  AppendRaw<int32_t>(&o, 1);
  AppendRaw<int32_t>(&o, version);
  auto put_int = [&](size_t size, int64_t v) {
    if (size == 4) AppendRaw<int32_t>(&o, static_cast<int32_t>(v));
    else AppendRaw<int64_t>(&o, v);
  };
  // Writes the code and a placeholder next position; returns where to patch it.
  auto begin = [&](int32_t kwd) {
    AppendRaw<int32_t>(&o, kwd);
    const size_t slot = o.size();
    put_int(L.pos, 0);
    return slot;
  };
  auto patch = [&](size_t slot) {
    const int64_t next = static_cast<int64_t>(o.size());
    if (L.pos == 4) {
      const int32_t v = static_cast<int32_t>(next);
      std::memcpy(o.data() + slot, &v, 4);
    } else {
      std::memcpy(o.data() + slot, &next, 8);
    }
  };
  size_t s = begin(kDimension);
  AppendRaw<int32_t>(&o, 3);
  patch(s);
  s = begin(kVertices);
  put_int(L.count, static_cast<int64_t>(m.points.size()));
  for (const Vec3& p : m.points) {
    for (int k = 0; k < 3; ++k) {
      if (L.real == 4) AppendRaw<float>(&o, static_cast<float>(p[k]));
      else AppendRaw<double>(&o, p[k]);
    }
    put_int(L.integer, 0);
  }
  patch(s);
  if (!m.triangles.empty()) {
    s = begin(kTriangles);
    put_int(L.count, static_cast<int64_t>(m.triangles.size()));
    for (size_t i = 0; i < m.triangles.size(); ++i) {
      for (int32_t v : m.triangles[i]) put_int(L.integer, int64_t{v} + 1);
      put_int(L.integer, m.triangle_labels[i]);
    }
    patch(s);
  }
  if (!m.tets.empty()) {
    s = begin(kTetrahedra);
    put_int(L.count, static_cast<int64_t>(m.tets.size()));
    for (size_t i = 0; i < m.tets.size(); ++i) {
      for (int32_t v : m.tets[i]) put_int(L.integer, int64_t{v} + 1);
      put_int(L.integer, m.labels[i]);
    }
    patch(s);
  }
  begin(kEnd);
  return o;
}

// Version 2 (double reals, int32 integers and positions) unless the file would pass 2 GB,
// then version 3 (int64 positions).
std::string WriteMeditBinary(const SegmentedMesh& m) {
  const uint64_t estimate = m.points.size() * 28ull + m.tets.size() * 20ull +
                            m.triangles.size() * 16ull + 256;
  return WriteMeditBinaryVersion(m, estimate < (1ull << 31) ? 2 : 3);
}

}  // namespace tetflow::io
