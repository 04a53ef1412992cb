// TetGen .node / .ele (/ .face): the region attribute (first attribute column of .ele) is the
// label; vertex numbering is 0- or 1-based as the .node file's first index says.
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/io/formats.h"
#include "core/io/status_macros.h"
#include "core/io/text_scanner.h"

namespace tetflow::io {
namespace {

absl::Status Label(TextScanner& sc, int32_t* label, absl::string_view what) {
  double a;
  TF_RETURN_IF_ERROR(sc.Double(&a, what));
  if (a != std::floor(a) || a < INT32_MIN || a > INT32_MAX)
    return sc.Error(absl::StrCat(what, " ", a, " is not an integer label"));
  *label = static_cast<int32_t>(a);
  return absl::OkStatus();
}

}  // namespace

absl::Status ParseTetgen(absl::string_view node, const std::string& node_path,
                         absl::string_view ele, const std::string& ele_path,
                         absl::string_view face, const std::string& face_path, ParsedMesh* out) {
  out->format = MeshFormat::kTetgen;
  SegmentedMesh& m = out->mesh;
  TF_RETURN_IF_ERROR(CheckLooksLikeText(node, node_path));
  TF_RETURN_IF_ERROR(CheckLooksLikeText(ele, ele_path));
  if (node.empty()) return absl::InvalidArgumentError(absl::StrCat(node_path, ":1: empty file"));
  if (ele.empty()) return absl::InvalidArgumentError(absl::StrCat(ele_path, ":1: empty file"));
  int64_t base = 1;
  {
    TextScanner sc(node, node_path, '#');
    int64_t n, dim, nattr, nbm;
    TF_RETURN_IF_ERROR(sc.Int(&n, "the .node point count"));
    TF_RETURN_IF_ERROR(sc.Int(&dim, "the .node dimension"));
    TF_RETURN_IF_ERROR(sc.Int(&nattr, "the .node attribute count"));
    TF_RETURN_IF_ERROR(sc.Int(&nbm, "the .node boundary marker flag"));
    if (dim != 3) return sc.Error(absl::StrCat("dimension ", dim, ": only 3D is supported"));
    if (nattr < 0 || nattr > 1000) return sc.Error(absl::StrCat("bad attribute count ", nattr));
    if (nbm != 0 && nbm != 1) return sc.Error(absl::StrCat("boundary marker flag ", nbm, " is not 0 or 1"));
    TF_RETURN_IF_ERROR(sc.CheckCount(n, 8 + 2 * (nattr + nbm), "point"));
    m.points.resize(n);
    for (int64_t i = 0; i < n; ++i) {
      int64_t id;
      TF_RETURN_IF_ERROR(sc.Int(&id, "a point index"));
      if (i == 0) {
        if (id != 0 && id != 1) return sc.Error(absl::StrCat("first point index ", id, " is not 0 or 1"));
        base = id;
      } else if (id != base + i) {
        return sc.Error(absl::StrCat("point index ", id, " where ", base + i,
                                     " was expected (indices must be consecutive)"));
      }
      double c[3], a;
      for (int k = 0; k < 3; ++k) TF_RETURN_IF_ERROR(sc.Double(&c[k], "a point coordinate"));
      for (int64_t k = 0; k < nattr + nbm; ++k) TF_RETURN_IF_ERROR(sc.Double(&a, "a point attribute"));
      m.points[i] = Vec3(c[0], c[1], c[2]);
    }
    if (sc.More()) return sc.Error(absl::StrCat("extra data after the ", n, " points"));
    if (nattr > 0) out->ignored.push_back(absl::StrCat(node_path, ": ", nattr, " point attributes ignored"));
    if (nbm > 0) out->ignored.push_back(absl::StrCat(node_path, ": point boundary markers ignored"));
  }
  out->index_base = static_cast<int>(base);
  const int64_t nv = static_cast<int64_t>(m.points.size());
  auto check = [&](TextScanner& sc, int64_t v, int32_t* idx) {
    if (v < base || v >= nv + base)
      return sc.Error(absl::StrCat("vertex index ", v, " is out of range ", base, "..", nv - 1 + base));
    *idx = static_cast<int32_t>(v - base);
    return absl::OkStatus();
  };
  {
    TextScanner sc(ele, ele_path, '#');
    int64_t n, k, nattr;
    TF_RETURN_IF_ERROR(sc.Int(&n, "the .ele tet count"));
    TF_RETURN_IF_ERROR(sc.Int(&k, "the .ele nodes per tet"));
    TF_RETURN_IF_ERROR(sc.Int(&nattr, "the .ele attribute count"));
    if (k != 4 && k != 10) return sc.Error(absl::StrCat(k, " nodes per tet (only 4 or 10)"));
    if (nattr < 0 || nattr > 1000) return sc.Error(absl::StrCat("bad attribute count ", nattr));
    TF_RETURN_IF_ERROR(sc.CheckCount(n, 2 * (1 + k + nattr), "tet"));
    m.tets.resize(n);
    m.labels.assign(n, 1);
    out->tet_where.resize(n);
    for (int64_t i = 0; i < n; ++i) {
      int64_t id, v;
      TF_RETURN_IF_ERROR(sc.Int(&id, "a tet index"));
      out->tet_where[i] = sc.line();
      if (id != base + i)
        return sc.Error(absl::StrCat("tet index ", id, " where ", base + i, " was expected"));
      for (int j = 0; j < k; ++j) {
        TF_RETURN_IF_ERROR(sc.Int(&v, "a tet vertex index"));
        if (j < 4) TF_RETURN_IF_ERROR(check(sc, v, &m.tets[i][j]));
      }
      for (int64_t j = 0; j < nattr; ++j) {
        int32_t label;
        if (j == 0) {
          TF_RETURN_IF_ERROR(Label(sc, &label, "region attribute"));
          m.labels[i] = label;
        } else {
          double a;
          TF_RETURN_IF_ERROR(sc.Double(&a, "a tet attribute"));
        }
      }
    }
    if (sc.More()) return sc.Error(absl::StrCat("extra data after the ", n, " tets"));
    if (nattr == 0)
      out->ignored.push_back(absl::StrCat(ele_path, ": no region attribute; every tet gets label 1"));
    if (nattr > 1) out->ignored.push_back(absl::StrCat(ele_path, ": ", nattr - 1, " extra tet attributes ignored"));
    if (k == 10) out->ignored.push_back(absl::StrCat(ele_path, ": second-order nodes ignored"));
  }
  if (!face.empty()) {
    TF_RETURN_IF_ERROR(CheckLooksLikeText(face, face_path));
    TextScanner sc(face, face_path, '#');
    int64_t n, nbm;
    TF_RETURN_IF_ERROR(sc.Int(&n, "the .face count"));
    TF_RETURN_IF_ERROR(sc.Int(&nbm, "the .face boundary marker flag"));
    if (nbm != 0 && nbm != 1) return sc.Error(absl::StrCat("boundary marker flag ", nbm, " is not 0 or 1"));
    TF_RETURN_IF_ERROR(sc.CheckCount(n, 8 + 2 * nbm, "face"));
    m.triangles.resize(n);
    m.triangle_labels.assign(n, 0);
    out->tri_where.resize(n);
    for (int64_t i = 0; i < n; ++i) {
      int64_t id, v;
      TF_RETURN_IF_ERROR(sc.Int(&id, "a face index"));
      out->tri_where[i] = sc.line();
      for (int j = 0; j < 3; ++j) {
        TF_RETURN_IF_ERROR(sc.Int(&v, "a face vertex index"));
        TF_RETURN_IF_ERROR(check(sc, v, &m.triangles[i][j]));
      }
      if (nbm) TF_RETURN_IF_ERROR(Label(sc, &m.triangle_labels[i], "face marker"));
    }
  }
  return absl::OkStatus();
}

TetgenFiles WriteTetgen(const SegmentedMesh& m) {
  TetgenFiles f;
  std::string& o = f.node;
  o.reserve(m.points.size() * 64 + 64);
  AppendInt(&o, static_cast<int64_t>(m.points.size()));
  o += " 3 0 0\n";
  for (size_t i = 0; i < m.points.size(); ++i) {
    AppendInt(&o, static_cast<int64_t>(i + 1));
    for (int k = 0; k < 3; ++k) {
      o += ' ';
      AppendDouble(&o, m.points[i][k]);
    }
    o += '\n';
  }
  std::string& e = f.ele;
  e.reserve(m.tets.size() * 48 + 64);
  AppendInt(&e, static_cast<int64_t>(m.tets.size()));
  e += " 4 1\n";
  for (size_t i = 0; i < m.tets.size(); ++i) {
    AppendInt(&e, static_cast<int64_t>(i + 1));
    for (int32_t v : m.tets[i]) {
      e += ' ';
      AppendInt(&e, int64_t{v} + 1);
    }
    e += ' ';
    AppendInt(&e, m.labels[i]);
    e += '\n';
  }
  if (!m.triangles.empty()) {
    std::string& t = f.face;
    AppendInt(&t, static_cast<int64_t>(m.triangles.size()));
    t += " 1\n";
    for (size_t i = 0; i < m.triangles.size(); ++i) {
      AppendInt(&t, static_cast<int64_t>(i + 1));
      for (int32_t v : m.triangles[i]) {
        t += ' ';
        AppendInt(&t, int64_t{v} + 1);
      }
      t += ' ';
      AppendInt(&t, m.triangle_labels[i]);
      t += '\n';
    }
  }
  return f;
}

}  // namespace tetflow::io
