// Medit .mesh (ASCII): Vertices, Tetrahedra (ref = label), Triangles (ref kept); Edges,
// Corners, Ridges, Required*, Normals, Tangents and other element kinds are skipped knowingly
// and named in the report. An unknown keyword is an error.
#include <cstring>

#include "absl/strings/str_cat.h"
#include "core/io/formats.h"
#include "core/io/status_macros.h"
#include "core/io/text_scanner.h"

namespace tetflow::io {
namespace {

// Sections read and dropped: name, integers per entry, doubles per entry.
struct SkippedSection {
  const char* name;
  int ints;
  int doubles;
};
constexpr SkippedSection kSkipped[] = {
    {"Edges", 3, 0},
    {"Corners", 1, 0},
    {"Ridges", 1, 0},
    {"RequiredVertices", 1, 0},
    {"RequiredEdges", 1, 0},
    {"RequiredTriangles", 1, 0},
    {"RequiredQuadrilaterals", 1, 0},
    {"RequiredTetrahedra", 1, 0},
    {"Quadrilaterals", 5, 0},
    {"Hexahedra", 9, 0},
    {"Prisms", 7, 0},
    {"Pyramids", 6, 0},
    {"Normals", 0, 3},
    {"Tangents", 0, 3},
    {"NormalAtVertices", 2, 0},
    {"NormalAtTriangleVertices", 3, 0},
    {"NormalAtQuadrilateralVertices", 4, 0},
    {"TangentAtEdgeVertices", 3, 0},
    {"TangentAtVertices", 2, 0},
};

}  // namespace

absl::Status ParseMedit(absl::string_view data, const std::string& path, ParsedMesh* out) {
  TF_RETURN_IF_ERROR(CheckLooksLikeText(data, path));
  TextScanner sc(data, path, '#');
  out->format = MeshFormat::kMedit;
  out->index_base = 1;
  SegmentedMesh& m = out->mesh;
  bool have_vertices = false, have_tets = false, have_tris = false, have_version = false;
  bool ended = false;
  while (sc.More()) {
    const size_t kw_line = sc.line();
    const absl::string_view kw = sc.Word();
    if (kw == "MeshVersionFormatted") {
      int64_t v;
      TF_RETURN_IF_ERROR(sc.Int(&v, "MeshVersionFormatted"));
      if (v < 1 || v > 4)
        return sc.ErrorAt(kw_line, absl::StrCat("MeshVersionFormatted ", v, " is not 1..4"));
      have_version = true;
    } else if (kw == "Dimension") {
      int64_t d;
      TF_RETURN_IF_ERROR(sc.Int(&d, "Dimension"));
      if (d != 3)
        return sc.ErrorAt(kw_line, absl::StrCat("Dimension ", d, ": only 3D meshes are supported"));
    } else if (kw == "Vertices") {
      if (have_vertices) return sc.ErrorAt(kw_line, "a second Vertices section");
      have_vertices = true;
      int64_t n;
      TF_RETURN_IF_ERROR(sc.Int(&n, "the Vertices count"));
      TF_RETURN_IF_ERROR(sc.CheckCount(n, 8, "Vertices"));
      m.points.resize(static_cast<size_t>(n));
      int64_t nonzero_refs = 0;
      for (int64_t i = 0; i < n; ++i) {
        double x, y, z;
        int64_t ref;
        TF_RETURN_IF_ERROR(sc.Double(&x, "a vertex coordinate"));
        TF_RETURN_IF_ERROR(sc.Double(&y, "a vertex coordinate"));
        TF_RETURN_IF_ERROR(sc.Double(&z, "a vertex coordinate"));
        TF_RETURN_IF_ERROR(sc.Int(&ref, "a vertex ref"));
        nonzero_refs += (ref != 0);
        m.points[i] = Vec3(x, y, z);
      }
      if (nonzero_refs > 0)
        out->ignored.push_back(absl::StrCat("Vertices: ", nonzero_refs,
                                            " nonzero vertex refs ignored (line ", kw_line, ")"));
    } else if (kw == "Tetrahedra" || kw == "Triangles") {
      const bool tets = kw == "Tetrahedra";
      if (tets ? have_tets : have_tris)
        return sc.ErrorAt(kw_line, absl::StrCat("a second ", kw, " section"));
      (tets ? have_tets : have_tris) = true;
      int64_t n;
      TF_RETURN_IF_ERROR(sc.Int(&n, absl::StrCat("the ", kw, " count")));
      const int k = tets ? 4 : 3;
      TF_RETURN_IF_ERROR(sc.CheckCount(n, 2 * (k + 1), kw));
      std::vector<uint64_t>& where = tets ? out->tet_where : out->tri_where;
      where.resize(static_cast<size_t>(n));
      if (tets) {
        m.tets.resize(n);
        m.labels.resize(n);
      } else {
        m.triangles.resize(n);
        m.triangle_labels.resize(n);
      }
      for (int64_t i = 0; i < n; ++i) {
        int32_t v[4] = {0, 0, 0, 0};
        for (int j = 0; j < k; ++j) {
          TF_RETURN_IF_ERROR(sc.Int32(&v[j], "a vertex index"));
          if (j == 0) where[i] = sc.line();
        }
        int32_t ref = 0;
        TF_RETURN_IF_ERROR(sc.Int32(&ref, "an element ref"));
        if (tets) {
          m.tets[i] = {v[0] - 1, v[1] - 1, v[2] - 1, v[3] - 1};
          m.labels[i] = ref;
        } else {
          m.triangles[i] = {v[0] - 1, v[1] - 1, v[2] - 1};
          m.triangle_labels[i] = ref;
        }
      }
    } else if (kw == "End") {
      ended = true;
      break;
    } else {
      const SkippedSection* sk = nullptr;
      for (const auto& s : kSkipped)
        if (kw == s.name) sk = &s;
      if (sk == nullptr) {
        std::string shown(kw.substr(0, 60));
        for (char& c : shown)
          if (static_cast<unsigned char>(c) < 32 || static_cast<unsigned char>(c) >= 127) c = '?';
        return sc.ErrorAt(kw_line, absl::StrCat("unknown keyword '", shown, "'"));
      }
      int64_t n;
      TF_RETURN_IF_ERROR(sc.Int(&n, absl::StrCat("the ", kw, " count")));
      TF_RETURN_IF_ERROR(sc.CheckCount(n, 2 * (sk->ints + sk->doubles), kw));
      for (int64_t i = 0; i < n; ++i) {
        for (int j = 0; j < sk->ints; ++j) {
          int64_t v;
          TF_RETURN_IF_ERROR(sc.Int(&v, kw));
        }
        for (int j = 0; j < sk->doubles; ++j) {
          double v;
          TF_RETURN_IF_ERROR(sc.Double(&v, kw));
        }
      }
      out->ignored.push_back(
          absl::StrCat(kw, ": ", n, " entries ignored (line ", kw_line, ")"));
    }
  }
  if (!have_version && !have_vertices)
    return sc.ErrorAt(1, "not a Medit file (no MeshVersionFormatted and no Vertices)");
  if (!have_vertices) return sc.Error("no Vertices section");
  if (!ended) out->ignored.push_back("no End keyword at the end of the file");
  return absl::OkStatus();
}

std::string WriteMedit(const SegmentedMesh& m) {
  std::string o;
  o.reserve(m.points.size() * 64 + m.tets.size() * 40 + m.triangles.size() * 32 + 256);
  o += "MeshVersionFormatted 2\n\nDimension 3\n\nVertices\n";
  AppendInt(&o, static_cast<int64_t>(m.points.size()));
  o += '\n';
  for (const Vec3& p : m.points) {
    AppendDouble(&o, p.x());
    o += ' ';
    AppendDouble(&o, p.y());
    o += ' ';
    AppendDouble(&o, p.z());
    o += " 0\n";
  }
  if (!m.triangles.empty()) {
    o += "\nTriangles\n";
    AppendInt(&o, static_cast<int64_t>(m.triangles.size()));
    o += '\n';
    for (size_t i = 0; i < m.triangles.size(); ++i) {
      for (int j = 0; j < 3; ++j) {
        AppendInt(&o, int64_t{m.triangles[i][j]} + 1);
        o += ' ';
      }
      AppendInt(&o, m.triangle_labels[i]);
      o += '\n';
    }
  }
  if (!m.tets.empty()) {
    o += "\nTetrahedra\n";
    AppendInt(&o, static_cast<int64_t>(m.tets.size()));
    o += '\n';
    for (size_t i = 0; i < m.tets.size(); ++i) {
      for (int j = 0; j < 4; ++j) {
        AppendInt(&o, int64_t{m.tets[i][j]} + 1);
        o += ' ';
      }
      AppendInt(&o, m.labels[i]);
      o += '\n';
    }
  }
  o += "\nEnd\n";
  return o;
}

}  // namespace tetflow::io
