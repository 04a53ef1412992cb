// Legacy VTK (.vtk), ASCII and BINARY (big-endian), DATASET UNSTRUCTURED_GRID: POINTS, CELLS
// (classic layout and the 5.x OFFSETS/CONNECTIVITY layout), CELL_TYPES, and CELL_DATA arrays
// (SCALARS or FIELD) of which the label array is picked by name. Written as version 4.2 with a
// SCALARS "label" int array, which ParaView reads.
#include <cmath>
#include <cstring>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "core/io/array_decode.h"
#include "core/io/binary_reader.h"
#include "core/io/formats.h"
#include "core/io/status_macros.h"
#include "core/io/text_scanner.h"
#include "core/io/vtk_cells.h"

namespace tetflow::io {
namespace {

// Bytes per value of a legacy type name, 0 when unknown.
size_t TypeSize(absl::string_view t) {
  const std::string s = absl::AsciiStrToLower(t);
  if (s == "unsigned_char" || s == "char" || s == "vtktypeint8" || s == "vtktypeuint8") return 1;
  if (s == "unsigned_short" || s == "short" || s == "vtktypeint16" || s == "vtktypeuint16") return 2;
  if (s == "unsigned_int" || s == "int" || s == "vtktypeint32" || s == "vtktypeuint32" ||
      s == "float" || s == "vtktypefloat32")
    return 4;
  if (s == "unsigned_long" || s == "long" || s == "vtktypeint64" || s == "vtktypeuint64" ||
      s == "double" || s == "vtktypefloat64" || s == "vtkidtype")
    return 8;
  return 0;
}
bool IsFloatType(absl::string_view t) {
  const std::string s = absl::AsciiStrToLower(t);
  return s == "float" || s == "double" || s == "vtktypefloat32" || s == "vtktypefloat64";
}
bool IsUnsigned(absl::string_view t) {
  const std::string s = absl::AsciiStrToLower(t);
  return absl::StartsWith(s, "unsigned") || absl::StartsWith(s, "vtktypeuint");
}

class VtkReader {
 public:
  VtkReader(absl::string_view data, const std::string& path, ParsedMesh* out)
      : data_(data), path_(path), sc_(data, path), out_(out) {}
  absl::Status Run();

 private:
  // Reads `count` values of `type` as doubles (ASCII tokens or big-endian binary).
  // `lines`, if given, receives the line of each value (ASCII only).
  template <typename T>
  absl::Status Values(uint64_t count, absl::string_view type, std::vector<T>* v,
                      std::vector<uint64_t>* where = nullptr);
  absl::Status ClassicCells(int64_t ncells, int64_t size, size_t kw_line,
                            std::vector<uint64_t>* where);
  absl::Status Attribute(absl::string_view kw, size_t kw_line);
  absl::Status SkipValues(uint64_t count, absl::string_view type) {
    std::vector<double> tmp;
    return Values(count, type, &tmp);
  }

  absl::string_view data_;
  std::string path_;
  TextScanner sc_;
  ParsedMesh* out_;
  bool binary_ = false;
  int64_t cell_count_ = -1, point_count_ = -1;
  bool in_cell_data_ = false, in_point_data_ = false;
  VtkCells cells_;
  std::vector<std::string> names_;
  std::vector<std::vector<double>> arrays_;
};

// The array type of a legacy type name (TypeSize(t) != 0).
ValueType TypeOf(absl::string_view t) {
  const size_t size = TypeSize(t);
  const bool uns = IsUnsigned(t), flt = IsFloatType(t);
  switch (size) {
    case 1: return uns ? ValueType::kUInt8 : ValueType::kInt8;
    case 2: return uns ? ValueType::kUInt16 : ValueType::kInt16;
    case 4: return flt ? ValueType::kFloat32 : uns ? ValueType::kUInt32 : ValueType::kInt32;
    default: return flt ? ValueType::kFloat64 : ValueType::kInt64;  // unsigned 64 as the signed
  }
}

template <typename T>
absl::Status VtkReader::Values(uint64_t count, absl::string_view type, std::vector<T>* v,
                               std::vector<uint64_t>* where) {
  const size_t size = TypeSize(type);
  if (size == 0) return sc_.Error(absl::StrCat("unknown data type '", type, "'"));
  const bool is_float = IsFloatType(type);
  if (!binary_) {
    TF_RETURN_IF_ERROR(sc_.CheckCount(static_cast<int64_t>(count), 2, "value"));
    v->resize(count);
    if (where) where->resize(count);
    for (uint64_t i = 0; i < count; ++i) {
      if (is_float || std::is_floating_point_v<T>) {
        double d;
        TF_RETURN_IF_ERROR(sc_.Double(&d, "a value"));
        (*v)[i] = static_cast<T>(d);
      } else {
        int64_t x;
        TF_RETURN_IF_ERROR(sc_.Int(&x, "an integer value"));
        (*v)[i] = static_cast<T>(x);
      }
      if (where) (*where)[i] = sc_.line();
    }
    return absl::OkStatus();
  }
  sc_.SkipLine();
  BinaryReader br(data_.substr(sc_.offset()), path_, sc_.offset());
  TF_RETURN_IF_ERROR(br.CheckCount(count, size, "value"));
  v->resize(count);
  if (where) {
    where->resize(count);
    for (uint64_t i = 0; i < count; ++i) (*where)[i] = br.file_offset() + i * size;
  }
  // Legacy binary is big-endian.
  const int64_t bad = ConvertValues(br.cursor(), count, TypeOf(type),
                                    std::endian::native == std::endian::little, v->data());
  if (bad >= 0) return br.ErrorAt(br.file_offset() + bad * size, "non-finite value");
  sc_.SeekForward(br.cursor() + count * size);
  return absl::OkStatus();
}

// CELLS in the classic layout: `nvalues` integers, each cell its point count then its points.
// Read cell by cell into connectivity and end offsets, with each cell's line (ASCII) or byte
// offset (binary) in `where`.
absl::Status VtkReader::ClassicCells(int64_t ncells, int64_t size, size_t kw_line,
                                     std::vector<uint64_t>* where) {
  const uint64_t nvalues = static_cast<uint64_t>(std::max<int64_t>(size, 0));
  const char* raw = nullptr;
  uint64_t raw_offset = 0;
  if (!binary_) {
    TF_RETURN_IF_ERROR(sc_.CheckCount(static_cast<int64_t>(nvalues), 2, "value"));
  } else {
    sc_.SkipLine();
    BinaryReader br(data_.substr(sc_.offset()), path_, sc_.offset());
    TF_RETURN_IF_ERROR(br.CheckCount(nvalues, 4, "value"));
    raw = br.cursor();
    raw_offset = br.file_offset();
  }
  auto binary_value = [&](uint64_t i) {
    int32_t x;
    std::memcpy(&x, raw + 4 * i, 4);
    return static_cast<int64_t>(std::endian::native == std::endian::little ? ByteSwap(x) : x);
  };
  auto next = [&](uint64_t i, int64_t* x) -> absl::Status {
    if (binary_) {
      *x = binary_value(i);
      return absl::OkStatus();
    }
    return sc_.Int(x, "an integer value");
  };
  std::vector<int64_t>& conn = cells_.connectivity;
  conn.reserve(nvalues - std::min<uint64_t>(nvalues, static_cast<uint64_t>(ncells)));
  cells_.offsets.reserve(ncells);
  where->reserve(ncells);
  uint64_t p = 0;
  for (int64_t i = 0; i < ncells; ++i) {
    if (p >= nvalues)
      return sc_.ErrorAt(kw_line, absl::StrCat("CELLS size ", size, " is too small for ", ncells, " cells"));
    int64_t k;
    TF_RETURN_IF_ERROR(next(p, &k));
    const uint64_t at = binary_ ? raw_offset + 4 * p : sc_.line();
    if (k < 0 || static_cast<uint64_t>(k) > nvalues - p - 1)
      return sc_.ErrorAt(binary_ ? kw_line : at,
                         absl::StrCat("cell ", i, " has a point count of ", k, " but the CELLS size ", size,
                                      " leaves room for ", nvalues - p - 1));
    where->push_back(at);
    for (int64_t j = 0; j < k; ++j) {
      int64_t x;
      TF_RETURN_IF_ERROR(next(p + 1 + j, &x));
      conn.push_back(x);
    }
    cells_.offsets.push_back(static_cast<int64_t>(conn.size()));
    p += 1 + k;
  }
  if (p != nvalues)
    return sc_.ErrorAt(kw_line, absl::StrCat("CELLS size ", size, " does not match its ", ncells, " cells"));
  if (binary_) sc_.SeekForward(raw + 4 * nvalues);
  return absl::OkStatus();
}

absl::Status VtkReader::Attribute(absl::string_view kw, size_t kw_line) {
  const int64_t n = in_cell_data_ ? cell_count_ : point_count_;
  const std::string k = absl::AsciiStrToUpper(kw);
  if (k == "SCALARS") {
    const std::string name(sc_.Word());
    const std::string type(sc_.Word());
    int64_t ncomp = 1;
    if (!sc_.AtEndOfLine()) TF_RETURN_IF_ERROR(sc_.Int(&ncomp, "the SCALARS component count"));
    if (ncomp < 1 || ncomp > 4) return sc_.Error("SCALARS component count is not 1..4");
    if (absl::AsciiStrToUpper(sc_.PeekWord()) == "LOOKUP_TABLE") {
      sc_.Word();
      sc_.Word();
    }
    std::vector<double> v;
    TF_RETURN_IF_ERROR(Values(static_cast<uint64_t>(n * ncomp), type, &v));
    if (in_cell_data_ && ncomp == 1) {
      names_.push_back(name);
      arrays_.push_back(std::move(v));
    } else {
      out_->ignored.push_back(absl::StrCat(in_cell_data_ ? "cell" : "point", " array '", name,
                                           "' ignored (line ", kw_line, ")"));
    }
    return absl::OkStatus();
  }
  if (k == "FIELD") {
    sc_.Word();
    int64_t narrays;
    TF_RETURN_IF_ERROR(sc_.Int(&narrays, "the FIELD array count"));
    TF_RETURN_IF_ERROR(sc_.CheckCount(narrays, 8, "FIELD array"));
    for (int64_t a = 0; a < narrays; ++a) {
      const size_t line = sc_.line();
      const std::string name(sc_.Word());
      int64_t ncomp, ntuples;
      TF_RETURN_IF_ERROR(sc_.Int(&ncomp, "a FIELD array's component count"));
      TF_RETURN_IF_ERROR(sc_.Int(&ntuples, "a FIELD array's tuple count"));
      const std::string type(sc_.Word());
      if (ncomp < 0 || ntuples < 0) return sc_.Error("negative FIELD array size");
      TF_RETURN_IF_ERROR(sc_.CheckCount(ncomp, 1, "FIELD components"));
      TF_RETURN_IF_ERROR(sc_.CheckCount(ntuples, 1, "FIELD tuples"));
      std::vector<double> v;
      TF_RETURN_IF_ERROR(Values(static_cast<uint64_t>(ncomp * ntuples), type, &v));
      if (in_cell_data_ && ncomp == 1 && ntuples == n) {
        names_.push_back(name);
        arrays_.push_back(std::move(v));
      } else {
        out_->ignored.push_back(absl::StrCat("field array '", name, "' ignored (line ", line, ")"));
      }
    }
    return absl::OkStatus();
  }
  int per = 0;
  std::string type;
  if (k == "VECTORS" || k == "NORMALS") per = 3;
  else if (k == "TENSORS") per = 9;
  if (per) {
    sc_.Word();
    type = std::string(sc_.Word());
  } else if (k == "TEXTURE_COORDINATES") {
    sc_.Word();
    int64_t dim;
    TF_RETURN_IF_ERROR(sc_.Int(&dim, "the texture dimension"));
    if (dim < 1 || dim > 3) return sc_.Error("texture dimension is not 1..3");
    per = static_cast<int>(dim);
    type = std::string(sc_.Word());
  } else if (k == "COLOR_SCALARS") {
    sc_.Word();
    int64_t nv;
    TF_RETURN_IF_ERROR(sc_.Int(&nv, "the color component count"));
    if (nv < 1 || nv > 4) return sc_.Error("color component count is not 1..4");
    per = static_cast<int>(nv);
    type = binary_ ? "unsigned_char" : "float";
  } else if (k == "LOOKUP_TABLE") {
    sc_.Word();
    int64_t size;
    TF_RETURN_IF_ERROR(sc_.Int(&size, "the lookup table size"));
    TF_RETURN_IF_ERROR(sc_.CheckCount(size, 1, "lookup table"));
    out_->ignored.push_back(absl::StrCat("LOOKUP_TABLE ignored (line ", kw_line, ")"));
    return SkipValues(static_cast<uint64_t>(size) * 4, binary_ ? "unsigned_char" : "float");
  } else {
    return sc_.ErrorAt(kw_line, absl::StrCat("unknown keyword '", std::string(kw.substr(0, 40)), "'"));
  }
  out_->ignored.push_back(absl::StrCat(k, " data ignored (line ", kw_line, ")"));
  return SkipValues(static_cast<uint64_t>(n) * per, type);
}

absl::Status VtkReader::Run() {
  out_->format = MeshFormat::kVtk;
  out_->index_base = 0;
  absl::string_view first = sc_.RestOfLine();
  if (!absl::StartsWithIgnoreCase(first, "# vtk DataFile")) {
    TF_RETURN_IF_ERROR(CheckLooksLikeText(data_, path_));
    return sc_.ErrorAt(1, "not a legacy VTK file (the first line is not '# vtk DataFile Version ...')");
  }
  sc_.SkipLine();
  sc_.SkipLine();  // title
  const absl::string_view mode = sc_.Word();
  if (absl::EqualsIgnoreCase(mode, "BINARY")) binary_ = true;
  else if (!absl::EqualsIgnoreCase(mode, "ASCII"))
    return sc_.Error("line 3 must be ASCII or BINARY");
  if (!binary_) TF_RETURN_IF_ERROR(CheckLooksLikeText(data_, path_));
  bool have_dataset = false;
  std::vector<uint64_t> cell_where;
  while (sc_.More()) {
    const size_t kw_line = sc_.line();
    const absl::string_view kw0 = sc_.Word();
    const std::string kw = absl::AsciiStrToUpper(kw0);
    if (kw == "DATASET") {
      const absl::string_view t = sc_.Word();
      if (!absl::EqualsIgnoreCase(t, "UNSTRUCTURED_GRID"))
        return sc_.ErrorAt(kw_line, absl::StrCat("DATASET ", std::string(t.substr(0, 40)),
                                                 ": only UNSTRUCTURED_GRID is supported"));
      have_dataset = true;
    } else if (kw == "POINTS") {
      int64_t n;
      TF_RETURN_IF_ERROR(sc_.Int(&n, "the POINTS count"));
      const std::string type(sc_.Word());
      TF_RETURN_IF_ERROR(sc_.CheckCount(n, binary_ ? 12 : 6, "POINTS"));
      std::vector<double> c;
      TF_RETURN_IF_ERROR(Values(static_cast<uint64_t>(3 * n), type, &c));
      out_->mesh.points.resize(n);
      for (int64_t i = 0; i < n; ++i) out_->mesh.points[i] = Vec3(c[3 * i], c[3 * i + 1], c[3 * i + 2]);
      point_count_ = n;
    } else if (kw == "CELLS") {
      int64_t a, b;
      TF_RETURN_IF_ERROR(sc_.Int(&a, "the CELLS count"));
      TF_RETURN_IF_ERROR(sc_.Int(&b, "the CELLS size"));
      if (absl::EqualsIgnoreCase(sc_.PeekWord(), "OFFSETS")) {
        sc_.Word();
        const std::string otype(sc_.Word());
        std::vector<int64_t> off;
        TF_RETURN_IF_ERROR(Values(static_cast<uint64_t>(std::max<int64_t>(a, 0)), otype, &off));
        if (!absl::EqualsIgnoreCase(sc_.Word(), "CONNECTIVITY"))
          return sc_.Error("expected CONNECTIVITY after OFFSETS");
        const std::string ctype(sc_.Word());
        std::vector<uint64_t> conn_where;
        TF_RETURN_IF_ERROR(Values(static_cast<uint64_t>(std::max<int64_t>(b, 0)), ctype,
                                  &cells_.connectivity, &conn_where));
        if (off.empty() || off[0] != 0) return sc_.ErrorAt(kw_line, "OFFSETS must start with 0");
        cells_.offsets.assign(off.begin() + 1, off.end());
        cell_where.resize(cells_.offsets.size());
        for (size_t i = 0; i < cells_.offsets.size(); ++i) {
          const int64_t s = off[i];
          cell_where[i] = (s >= 0 && s < static_cast<int64_t>(conn_where.size())) ? conn_where[s] : kw_line;
        }
      } else {
        TF_RETURN_IF_ERROR(sc_.CheckCount(a, binary_ ? 4 : 2, "CELLS"));
        TF_RETURN_IF_ERROR(ClassicCells(a, b, kw_line, &cell_where));
      }
    } else if (kw == "CELL_TYPES") {
      int64_t n;
      TF_RETURN_IF_ERROR(sc_.Int(&n, "the CELL_TYPES count"));
      TF_RETURN_IF_ERROR(Values(static_cast<uint64_t>(std::max<int64_t>(n, 0)), "int", &cells_.types));
      cell_count_ = n;
    } else if (kw == "CELL_DATA" || kw == "POINT_DATA") {
      int64_t n;
      TF_RETURN_IF_ERROR(sc_.Int(&n, "the data count"));
      const int64_t want = kw == "CELL_DATA" ? cell_count_ : point_count_;
      if (n != want)
        return sc_.ErrorAt(kw_line, absl::StrCat(kw, " ", n, " does not match the ", want,
                                                 kw == "CELL_DATA" ? " cells" : " points"));
      in_cell_data_ = kw == "CELL_DATA";
      in_point_data_ = !in_cell_data_;
    } else if (kw == "METADATA") {
      // Runs to the next blank line.
      sc_.SkipLine();
      while (sc_.remaining() > 0) {
        if (sc_.RestOfLine().empty()) break;
        sc_.SkipLine();
      }
    } else if (in_cell_data_ || in_point_data_) {
      TF_RETURN_IF_ERROR(Attribute(kw0, kw_line));
    } else {
      return sc_.ErrorAt(kw_line, absl::StrCat("unknown keyword '", std::string(kw0.substr(0, 40)), "'"));
    }
  }
  if (!have_dataset) return sc_.Error("no DATASET line");
  if (point_count_ < 0) return sc_.Error("no POINTS");
  if (cell_count_ < 0) return sc_.Error("no CELL_TYPES");
  const int pick = PickLabelArray(names_);
  if (pick >= 0) {
    cells_.labels = std::move(arrays_[pick]);
    cells_.label_name = names_[pick];
  }
  for (size_t i = 0; i < names_.size(); ++i)
    if (static_cast<int>(i) != pick) out_->ignored.push_back(absl::StrCat("cell array '", names_[i], "' ignored"));
  out_->where_is_byte = binary_;
  out_->tet_where = std::move(cell_where);
  return AssembleVtkCells(
      cells_,
      [&](size_t cell, const std::string& what) {
        const uint64_t w = cell < out_->tet_where.size() ? out_->tet_where[cell] : 0;
        return absl::InvalidArgumentError(
            binary_ ? absl::StrCat(path_, ":byte ", w, ": ", what) : absl::StrCat(path_, ":", w, ": ", what));
      },
      out_);
}

}  // namespace

absl::Status ParseVtk(absl::string_view data, const std::string& path, ParsedMesh* out) {
  VtkReader r(data, path, out);
  return r.Run();
}

std::string WriteVtk(const SegmentedMesh& m, bool binary) {
  std::string o;
  o.reserve(m.points.size() * 64 + m.tets.size() * 48 + 512);
  o += "# vtk DataFile Version 4.2\ntetflow segmented mesh\n";
  o += binary ? "BINARY\n" : "ASCII\n";
  o += "DATASET UNSTRUCTURED_GRID\nPOINTS ";
  AppendInt(&o, static_cast<int64_t>(m.points.size()));
  o += " double\n";
  for (const Vec3& p : m.points) {
    if (binary) {
      for (int k = 0; k < 3; ++k) AppendRaw<double>(&o, p[k], true);
    } else {
      AppendDouble(&o, p.x());
      o += ' ';
      AppendDouble(&o, p.y());
      o += ' ';
      AppendDouble(&o, p.z());
      o += '\n';
    }
  }
  if (binary) o += '\n';
  const size_t nc = m.tets.size() + m.triangles.size();
  o += "CELLS ";
  AppendInt(&o, static_cast<int64_t>(nc));
  o += ' ';
  AppendInt(&o, static_cast<int64_t>(m.tets.size() * 5 + m.triangles.size() * 4));
  o += '\n';
  auto cell = [&](const int32_t* v, int k) {
    if (binary) {
      AppendRaw<int32_t>(&o, k, true);
      for (int j = 0; j < k; ++j) AppendRaw<int32_t>(&o, v[j], true);
    } else {
      AppendInt(&o, k);
      for (int j = 0; j < k; ++j) {
        o += ' ';
        AppendInt(&o, v[j]);
      }
      o += '\n';
    }
  };
  for (const Tet& t : m.tets) cell(t.data(), 4);
  for (const Tri& t : m.triangles) cell(t.data(), 3);
  if (binary) o += '\n';
  o += "CELL_TYPES ";
  AppendInt(&o, static_cast<int64_t>(nc));
  o += '\n';
  for (size_t i = 0; i < nc; ++i) {
    const int type = i < m.tets.size() ? kVtkTet : kVtkTriangle;
    if (binary) AppendRaw<int32_t>(&o, type, true);
    else o += type == kVtkTet ? "10\n" : "5\n";
  }
  if (binary) o += '\n';
  o += "CELL_DATA ";
  AppendInt(&o, static_cast<int64_t>(nc));
  o += "\nSCALARS label int 1\nLOOKUP_TABLE default\n";
  for (size_t i = 0; i < nc; ++i) {
    const int32_t l = i < m.tets.size() ? m.labels[i] : m.triangle_labels[i - m.tets.size()];
    if (binary) {
      AppendRaw<int32_t>(&o, l, true);
    } else {
      AppendInt(&o, l);
      o += '\n';
    }
  }
  if (binary) o += '\n';
  return o;
}

}  // namespace tetflow::io
