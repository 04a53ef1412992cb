// gmsh .msh, versions 2.2 and 4.1, ASCII and binary. The label of an element is its physical
// tag (2.2: the first tag; 4.1: the first physical tag of its entity), or its elementary
// (entity) tag when it has no physical one. Tets and triangles are kept; other element types
// are counted and reported as ignored. $PhysicalNames of dimension 3 and 2 are kept.
#include <algorithm>
#include <cstdint>
#include <utility>
#include <cstring>
#include <map>
#include <set>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/io/binary_reader.h"
#include "core/io/formats.h"
#include "core/io/status_macros.h"
#include "core/io/text_scanner.h"

namespace tetflow::io {
namespace {

constexpr int kTypeTriangle = 2, kTypeTet = 4;

// Nodes per element type (0: unknown), gmsh numbering 1..31.
int NodesOf(int64_t type) {
  static constexpr int kNodes[32] = {0,  2,  3,  4,  4,  8,  6,  5,  3,  6,  9,  10, 27, 18, 14, 1,
                                     8,  20, 15, 13, 9,  10, 12, 15, 15, 21, 4,  5,  6,  20, 35, 56};
  return (type >= 1 && type < 32) ? kNodes[type] : 0;
}

// Maps node tags to 0-based indices (file order): a table when the tags are compact, else
// (tag, index) pairs sorted by tag. Only std containers: a std::bad_alloc while building leaves
// them valid (absl 20220623's flat_hash_map does not survive a throwing growth).
class NodeMap {
 public:
  void Build(const std::vector<int64_t>& tags) {
    int64_t mx = 0;
    for (int64_t t : tags) mx = std::max(mx, t);
    dense_ = mx <= static_cast<int64_t>(tags.size()) * 4 + 1024;
    if (dense_) {
      table_.assign(static_cast<size_t>(mx) + 1, -1);
      for (size_t i = 0; i < tags.size(); ++i) {
        if (table_[tags[i]] >= 0) dup_ = tags[i];
        table_[tags[i]] = static_cast<int32_t>(i);
      }
    } else {
      sorted_.resize(tags.size());
      for (size_t i = 0; i < tags.size(); ++i) sorted_[i] = {tags[i], static_cast<int32_t>(i)};
      std::sort(sorted_.begin(), sorted_.end());
      // The duplicate reported: the one whose repetition comes last in the file.
      int32_t last_repeat = -1;
      for (size_t k = 1; k < sorted_.size(); ++k)
        if (sorted_[k].first == sorted_[k - 1].first && sorted_[k].second > last_repeat) {
          last_repeat = sorted_[k].second;
          dup_ = sorted_[k].first;
        }
    }
  }
  int32_t Find(int64_t tag) const {
    if (dense_) return (tag >= 0 && tag < static_cast<int64_t>(table_.size())) ? table_[tag] : -1;
    // The first index of that tag (file order), as the pairs sort by (tag, index).
    auto it = std::lower_bound(sorted_.begin(), sorted_.end(), std::pair<int64_t, int32_t>(tag, INT32_MIN));
    return it != sorted_.end() && it->first == tag ? it->second : -1;
  }
  int64_t duplicate() const { return dup_; }

 private:
  bool dense_ = true;
  std::vector<int32_t> table_;
  std::vector<std::pair<int64_t, int32_t>> sorted_;
  int64_t dup_ = -1;
};

struct EntityInfo {
  std::vector<int32_t> physicals;
};

class GmshReader {
 public:
  GmshReader(absl::string_view data, const std::string& path, ParsedMesh* out)
      : data_(data), path_(path), sc_(data, path), out_(out) {}

  absl::Status Run();

 private:
  absl::Status ReadFormat();
  absl::Status ReadPhysicalNames();
  absl::Status ReadEntities();
  absl::Status ReadNodes();
  absl::Status ReadElements();
  absl::Status SkipSection(absl::string_view name);
  absl::Status ExpectEnd(absl::string_view name);
  // Moves the text scanner past binary data ending at reader offset `off`.
  void ResumeText(const BinaryReader& br) {
    sc_.SeekForward(data_.data() + br.file_offset());
  }
  BinaryReader Binary() {
    BinaryReader br(data_.substr(sc_.offset()), path_, sc_.offset());
    br.set_swap(swap_);
    return br;
  }
  // Label of an element on entity (dim, tag) (4.1).
  int32_t EntityLabel(int dim, int32_t tag) {
    auto it = entities_[dim].find(tag);
    if (it == entities_[dim].end() || it->second.physicals.empty()) return tag;
    if (it->second.physicals.size() > 1) multi_physical_[dim].insert(tag);
    return it->second.physicals[0];
  }
  void Keep(int type, const int32_t* nodes, int32_t label, uint64_t where) {
    SegmentedMesh& m = out_->mesh;
    if (type == kTypeTet) {
      m.tets.push_back({nodes[0], nodes[1], nodes[2], nodes[3]});
      m.labels.push_back(label);
      out_->tet_where.push_back(where);
    } else {
      m.triangles.push_back({nodes[0], nodes[1], nodes[2]});
      m.triangle_labels.push_back(label);
      out_->tri_where.push_back(where);
    }
  }
  // Room for `count` more elements of a kept type.
  // (Geometric growth, so that many small blocks stay linear.)
  template <typename V>
  static void Grow(V& v, size_t count) {
    if (v.capacity() < v.size() + count) v.reserve(std::max(v.size() + count, 2 * v.capacity()));
  }
  void Reserve(int type, size_t count) {
    SegmentedMesh& m = out_->mesh;
    if (type == kTypeTet) {
      Grow(m.tets, count);
      Grow(m.labels, count);
      Grow(out_->tet_where, count);
    } else {
      Grow(m.triangles, count);
      Grow(m.triangle_labels, count);
      Grow(out_->tri_where, count);
    }
  }
  // Text error at a line, or binary error at a byte offset.
  absl::Status UnknownNode(int64_t tag, uint64_t where, bool byte) {
    const std::string what = absl::StrCat("element refers to node ", tag, " which is not in $Nodes");
    return byte ? BinaryReader(data_, path_).ErrorAt(where, what) : sc_.ErrorAt(where, what);
  }

  absl::string_view data_;
  std::string path_;
  TextScanner sc_;
  ParsedMesh* out_;
  int major_ = 0;
  bool binary_ = false, swap_ = false, have_nodes_ = false, have_elements_ = false;
  NodeMap nodes_;
  std::map<int32_t, EntityInfo> entities_[4];
  std::set<int32_t> multi_physical_[4];
  std::map<int64_t, int64_t> skipped_types_;
};

absl::Status GmshReader::Run() {
  if (sc_.PeekWord() != "$MeshFormat") {
    TF_RETURN_IF_ERROR(CheckLooksLikeText(data_, path_));
    return sc_.Error("not a gmsh file: expected $MeshFormat at the start");
  }
  sc_.Word();
  TF_RETURN_IF_ERROR(ReadFormat());
  while (sc_.More()) {
    const absl::string_view w = sc_.Word();
    if (w.empty() || w[0] != '$') {
      std::string shown(w.substr(0, 40));
      for (char& c : shown)
        if (static_cast<unsigned char>(c) < 32 || static_cast<unsigned char>(c) >= 127) c = '?';
      return sc_.Error(absl::StrCat("expected a section name ($...), found '", shown, "'"));
    }
    const absl::string_view name = w.substr(1);
    if (name == "PhysicalNames") {
      TF_RETURN_IF_ERROR(ReadPhysicalNames());
    } else if (name == "Entities") {
      TF_RETURN_IF_ERROR(ReadEntities());
    } else if (name == "Nodes") {
      TF_RETURN_IF_ERROR(ReadNodes());
    } else if (name == "Elements") {
      TF_RETURN_IF_ERROR(ReadElements());
    } else if (name == "NodeData" || name == "ElementData" || name == "ElementNodeData" ||
               name == "Periodic" || name == "GhostElements" || name == "Parametrizations" ||
               name == "InterpolationScheme" || name == "Comments" ||
               name == "PartitionedEntities") {
      TF_RETURN_IF_ERROR(SkipSection(name));
    } else {
      std::string shown(w.substr(0, 40));
      return sc_.Error(absl::StrCat("unknown section '", shown, "'"));
    }
  }
  if (!have_nodes_) return sc_.Error("no $Nodes section");
  if (!have_elements_) return sc_.Error("no $Elements section");
  for (const auto& [type, n] : skipped_types_)
    out_->ignored.push_back(absl::StrCat("$Elements: ", n, " elements of type ", type, " (",
                                         NodesOf(type), " nodes) ignored; only tets (4) and "
                                         "triangles (2) are kept"));
  for (int d = 0; d < 4; ++d)
    for (int32_t tag : multi_physical_[d])
      out_->ignored.push_back(absl::StrCat("entity (", d, ", ", tag,
                                           ") has several physical tags; the first is the label"));
  return absl::OkStatus();
}

absl::Status GmshReader::ReadFormat() {
  sc_.SkipSpace();
  const size_t line = sc_.line();
  const absl::string_view ver = sc_.Word();
  double v = 0;
  if (!absl::SimpleAtod(ver, &v)) return sc_.ErrorAt(line, "bad $MeshFormat version");
  int64_t file_type, data_size;
  TF_RETURN_IF_ERROR(sc_.Int(&file_type, "the $MeshFormat file type"));
  TF_RETURN_IF_ERROR(sc_.Int(&data_size, "the $MeshFormat data size"));
  if (v >= 2.0 && v < 3.0) {
    major_ = 2;
    out_->format = MeshFormat::kGmsh22;
  } else if (ver == "4.1") {
    major_ = 4;
    out_->format = MeshFormat::kGmsh41;
  } else {
    return sc_.ErrorAt(line, absl::StrCat("MSH version ", ver,
                                          " is not supported (only 2.x and 4.1; re-save the "
                                          "file in gmsh as MSH 4.1 or 2.2)"));
  }
  if (file_type != 0 && file_type != 1)
    return sc_.ErrorAt(line, absl::StrCat("$MeshFormat file type ", file_type, " is not 0 or 1"));
  if (data_size != 8)
    return sc_.ErrorAt(line, absl::StrCat("$MeshFormat data size ", data_size,
                                          " is not supported (only 8)"));
  binary_ = file_type == 1;
  if (binary_) {
    sc_.SkipLine();
    BinaryReader br = Binary();
    int32_t one;
    if (!br.Get(&one)) return br.Truncated("the binary endianness mark");
    if (one != 1) {
      if (ByteSwap(one) != 1) return br.Error("binary endianness mark is not 1");
      swap_ = true;
    }
    ResumeText(br);
  }
  return ExpectEnd("MeshFormat");
}

absl::Status GmshReader::ExpectEnd(absl::string_view name) {
  const std::string want = absl::StrCat("$End", name);
  const absl::string_view w = sc_.Word();
  if (w != want) {
    if (w.empty()) return sc_.Truncated(want);
    return sc_.Error(absl::StrCat("expected ", want, " (a count is wrong or the section has "
                                  "extra data), found '", std::string(w.substr(0, 40)), "'"));
  }
  return absl::OkStatus();
}

absl::Status GmshReader::SkipSection(absl::string_view name) {
  const size_t line = sc_.line();
  const std::string want = absl::StrCat("\n$End", name);
  const char* start = sc_.cursor();
  const absl::string_view rest(start, sc_.end() - start);
  const size_t at = rest.find(want);
  if (at == absl::string_view::npos)
    return sc_.Truncated(absl::StrCat("section $", name, " (no $End", name, ")"));
  sc_.SeekForward(start + at);
  sc_.Word();
  out_->ignored.push_back(absl::StrCat("$", name, " section ignored (line ", line, ")"));
  return absl::OkStatus();
}

absl::Status GmshReader::ReadPhysicalNames() {
  int64_t n;
  TF_RETURN_IF_ERROR(sc_.Int(&n, "the $PhysicalNames count"));
  TF_RETURN_IF_ERROR(sc_.CheckCount(n, 6, "$PhysicalNames"));
  int64_t other_dims = 0;
  for (int64_t i = 0; i < n; ++i) {
    int64_t dim;
    int32_t tag;
    TF_RETURN_IF_ERROR(sc_.Int(&dim, "a physical name's dimension"));
    TF_RETURN_IF_ERROR(sc_.Int32(&tag, "a physical tag"));
    sc_.SkipBlanks();
    if (sc_.remaining() == 0 || *sc_.cursor() != '"')
      return sc_.Error("expected a quoted physical name");
    const char* s = sc_.cursor() + 1;
    const char* e = s;
    while (e < sc_.end() && *e != '"' && *e != '\n') ++e;
    if (e >= sc_.end() || *e != '"') return sc_.Error("unterminated physical name");
    std::string name(s, e - s);
    sc_.SeekForward(e + 1);
    if (dim == 3) out_->mesh.volume_names[tag] = std::move(name);
    else if (dim == 2) out_->mesh.surface_names[tag] = std::move(name);
    else ++other_dims;
  }
  if (other_dims)
    out_->ignored.push_back(absl::StrCat("$PhysicalNames: ", other_dims,
                                         " names of dimension 0 or 1 ignored"));
  return ExpectEnd("PhysicalNames");
}

absl::Status GmshReader::ReadEntities() {
  if (major_ != 4) return sc_.Error("$Entities in an MSH 2 file");
  if (!binary_) {
    int64_t counts[4];
    for (int d = 0; d < 4; ++d) {
      TF_RETURN_IF_ERROR(sc_.Int(&counts[d], "an $Entities count"));
      TF_RETURN_IF_ERROR(sc_.CheckCount(counts[d], 8, "$Entities"));
    }
    for (int d = 0; d < 4; ++d) {
      for (int64_t i = 0; i < counts[d]; ++i) {
        int32_t tag;
        TF_RETURN_IF_ERROR(sc_.Int32(&tag, "an entity tag"));
        double x;
        for (int k = 0; k < (d == 0 ? 3 : 6); ++k)
          TF_RETURN_IF_ERROR(sc_.Double(&x, "an entity coordinate"));
        int64_t np;
        TF_RETURN_IF_ERROR(sc_.Int(&np, "an entity's physical tag count"));
        TF_RETURN_IF_ERROR(sc_.CheckCount(np, 2, "physical tags"));
        EntityInfo& e = entities_[d][tag];
        for (int64_t k = 0; k < np; ++k) {
          int32_t p;
          TF_RETURN_IF_ERROR(sc_.Int32(&p, "a physical tag"));
          e.physicals.push_back(p);
        }
        if (d > 0) {
          int64_t nb;
          TF_RETURN_IF_ERROR(sc_.Int(&nb, "an entity's bounding entity count"));
          TF_RETURN_IF_ERROR(sc_.CheckCount(nb, 2, "bounding entities"));
          for (int64_t k = 0; k < nb; ++k) {
            int64_t b;
            TF_RETURN_IF_ERROR(sc_.Int(&b, "a bounding entity tag"));
          }
        }
      }
    }
    return ExpectEnd("Entities");
  }
  sc_.SkipLine();
  BinaryReader br = Binary();
  uint64_t counts[4];
  for (int d = 0; d < 4; ++d)
    if (!br.Get(&counts[d])) return br.Truncated("the $Entities counts");
  for (int d = 0; d < 4; ++d) {
    TF_RETURN_IF_ERROR(br.CheckCount(counts[d], d == 0 ? 36 : 68, "$Entities"));
    for (uint64_t i = 0; i < counts[d]; ++i) {
      int32_t tag;
      if (!br.Get(&tag) || !br.Skip(8 * (d == 0 ? 3 : 6))) return br.Truncated("an entity");
      uint64_t np;
      if (!br.Get(&np)) return br.Truncated("an entity");
      TF_RETURN_IF_ERROR(br.CheckCount(np, 4, "physical tags"));
      EntityInfo& e = entities_[d][tag];
      for (uint64_t k = 0; k < np; ++k) {
        int32_t p;
        br.Get(&p);
        e.physicals.push_back(p);
      }
      if (d > 0) {
        uint64_t nb;
        if (!br.Get(&nb)) return br.Truncated("an entity");
        TF_RETURN_IF_ERROR(br.CheckCount(nb, 4, "bounding entities"));
        br.Skip(4 * nb);
      }
    }
  }
  ResumeText(br);
  return ExpectEnd("Entities");
}

absl::Status GmshReader::ReadNodes() {
  if (have_nodes_) return sc_.Error("a second $Nodes section");
  have_nodes_ = true;
  std::vector<int64_t> tags;
  std::vector<Vec3>& pts = out_->mesh.points;
  if (major_ == 2 && !binary_) {
    int64_t n;
    TF_RETURN_IF_ERROR(sc_.Int(&n, "the $Nodes count"));
    TF_RETURN_IF_ERROR(sc_.CheckCount(n, 8, "$Nodes"));
    tags.resize(n);
    pts.resize(n);
    for (int64_t i = 0; i < n; ++i) {
      double x, y, z;
      TF_RETURN_IF_ERROR(sc_.Int(&tags[i], "a node tag"));
      TF_RETURN_IF_ERROR(sc_.Double(&x, "a node coordinate"));
      TF_RETURN_IF_ERROR(sc_.Double(&y, "a node coordinate"));
      TF_RETURN_IF_ERROR(sc_.Double(&z, "a node coordinate"));
      pts[i] = Vec3(x, y, z);
    }
  } else if (major_ == 2) {
    int64_t n;
    TF_RETURN_IF_ERROR(sc_.Int(&n, "the $Nodes count"));
    sc_.SkipLine();
    BinaryReader br = Binary();
    TF_RETURN_IF_ERROR(br.CheckCount(n, 28, "$Nodes"));
    tags.resize(n);
    pts.resize(n);
    for (int64_t i = 0; i < n; ++i) {
      int32_t tag;
      double c[3];
      br.Get(&tag);
      br.Get(&c[0]);
      br.Get(&c[1]);
      br.Get(&c[2]);
      if (!std::isfinite(c[0]) || !std::isfinite(c[1]) || !std::isfinite(c[2]))
        return br.ErrorAt(br.file_offset() - 24, absl::StrCat("node ", tag, ": non-finite coordinate"));
      tags[i] = tag;
      pts[i] = Vec3(c[0], c[1], c[2]);
    }
    ResumeText(br);
  } else if (!binary_) {
    int64_t nblocks, n, mn, mx;
    TF_RETURN_IF_ERROR(sc_.Int(&nblocks, "the $Nodes block count"));
    TF_RETURN_IF_ERROR(sc_.Int(&n, "the $Nodes count"));
    TF_RETURN_IF_ERROR(sc_.Int(&mn, "the minimum node tag"));
    TF_RETURN_IF_ERROR(sc_.Int(&mx, "the maximum node tag"));
    TF_RETURN_IF_ERROR(sc_.CheckCount(n, 8, "$Nodes"));
    TF_RETURN_IF_ERROR(sc_.CheckCount(nblocks, 8, "$Nodes blocks"));
    tags.reserve(n);
    pts.reserve(n);
    for (int64_t b = 0; b < nblocks; ++b) {
      int64_t dim, etag, param, k;
      TF_RETURN_IF_ERROR(sc_.Int(&dim, "a node block's entity dimension"));
      TF_RETURN_IF_ERROR(sc_.Int(&etag, "a node block's entity tag"));
      TF_RETURN_IF_ERROR(sc_.Int(&param, "a node block's parametric flag"));
      TF_RETURN_IF_ERROR(sc_.Int(&k, "a node block's node count"));
      if (param != 0 && param != 1) return sc_.Error("parametric flag is not 0 or 1");
      if (k < 0 || static_cast<int64_t>(tags.size()) + k > n)
        return sc_.Error(absl::StrCat("node blocks hold more than the ", n, " nodes announced"));
      const size_t first = tags.size();
      for (int64_t i = 0; i < k; ++i) {
        int64_t t;
        TF_RETURN_IF_ERROR(sc_.Int(&t, "a node tag"));
        tags.push_back(t);
      }
      const int extra = param ? std::max<int>(0, static_cast<int>(dim)) : 0;
      for (int64_t i = 0; i < k; ++i) {
        double x, y, z, u;
        TF_RETURN_IF_ERROR(sc_.Double(&x, "a node coordinate"));
        TF_RETURN_IF_ERROR(sc_.Double(&y, "a node coordinate"));
        TF_RETURN_IF_ERROR(sc_.Double(&z, "a node coordinate"));
        for (int e = 0; e < extra; ++e) TF_RETURN_IF_ERROR(sc_.Double(&u, "a parametric coordinate"));
        pts.emplace_back(x, y, z);
      }
      (void)first;
    }
    if (static_cast<int64_t>(tags.size()) != n)
      return sc_.Error(absl::StrCat("the node blocks hold ", tags.size(), " nodes, not the ", n,
                                    " announced"));
  } else {
    sc_.SkipLine();
    BinaryReader br = Binary();
    uint64_t nblocks, n, mn, mx;
    if (!br.Get(&nblocks) || !br.Get(&n) || !br.Get(&mn) || !br.Get(&mx))
      return br.Truncated("the $Nodes header");
    TF_RETURN_IF_ERROR(br.CheckCount(n, 32, "$Nodes"));
    TF_RETURN_IF_ERROR(br.CheckCount(nblocks, 20, "$Nodes blocks"));
    tags.reserve(n);
    pts.reserve(n);
    for (uint64_t b = 0; b < nblocks; ++b) {
      int32_t dim, etag, param;
      uint64_t k;
      if (!br.Get(&dim) || !br.Get(&etag) || !br.Get(&param) || !br.Get(&k))
        return br.Truncated("a node block header");
      if (param != 0 && param != 1) return br.Error("parametric flag is not 0 or 1");
      if (k > n - tags.size())
        return br.Error(absl::StrCat("node blocks hold more than the ", n, " nodes announced"));
      const int extra = param ? std::max(0, dim) : 0;
      TF_RETURN_IF_ERROR(br.CheckCount(k, 8 + 8 * (3 + extra), "node block"));
      for (uint64_t i = 0; i < k; ++i) {
        uint64_t t;
        br.Get(&t);
        tags.push_back(static_cast<int64_t>(t));
      }
      for (uint64_t i = 0; i < k; ++i) {
        double c[3];
        br.Get(&c[0]);
        br.Get(&c[1]);
        br.Get(&c[2]);
        br.Skip(8 * extra);
        if (!std::isfinite(c[0]) || !std::isfinite(c[1]) || !std::isfinite(c[2]))
          return br.ErrorAt(br.file_offset() - 24 - 8 * extra,
                            absl::StrCat("node ", tags[pts.size()], ": non-finite coordinate"));
        pts.emplace_back(c[0], c[1], c[2]);
      }
    }
    if (tags.size() != n)
      return br.Error(absl::StrCat("the node blocks hold ", tags.size(), " nodes, not the ", n,
                                   " announced"));
    ResumeText(br);
  }
  if (pts.size() > static_cast<size_t>(INT32_MAX)) return sc_.Error("too many nodes");
  for (int64_t t : tags)
    if (t <= 0) return sc_.Error(absl::StrCat("node tag ", t, " is not positive"));
  nodes_.Build(tags);
  if (nodes_.duplicate() >= 0)
    return sc_.Error(absl::StrCat("node tag ", nodes_.duplicate(), " appears twice in $Nodes"));
  return ExpectEnd("Nodes");
}

absl::Status GmshReader::ReadElements() {
  if (!have_nodes_) return sc_.Error("$Elements before $Nodes is not supported");
  if (have_elements_) return sc_.Error("a second $Elements section");
  have_elements_ = true;
  int32_t idx[4];
  if (major_ == 2 && !binary_) {
    int64_t n;
    TF_RETURN_IF_ERROR(sc_.Int(&n, "the $Elements count"));
    TF_RETURN_IF_ERROR(sc_.CheckCount(n, 8, "$Elements"));
    for (int64_t i = 0; i < n; ++i) {
      int64_t id, type, ntags;
      TF_RETURN_IF_ERROR(sc_.Int(&id, "an element id"));
      const size_t line = sc_.line();
      TF_RETURN_IF_ERROR(sc_.Int(&type, "an element type"));
      TF_RETURN_IF_ERROR(sc_.Int(&ntags, "an element's tag count"));
      if (ntags < 0 || ntags > 64) return sc_.Error(absl::StrCat("bad element tag count ", ntags));
      const int k = NodesOf(type);
      if (k == 0) return sc_.Error(absl::StrCat("unknown element type ", type));
      int32_t phys = 0, elem = 0;
      for (int64_t j = 0; j < ntags; ++j) {
        int32_t t;
        TF_RETURN_IF_ERROR(sc_.Int32(&t, "an element tag"));
        if (j == 0) phys = t;
        if (j == 1) elem = t;
      }
      const bool keep = type == kTypeTet || type == kTypeTriangle;
      for (int j = 0; j < k; ++j) {
        int64_t t;
        TF_RETURN_IF_ERROR(sc_.Int(&t, "an element node"));
        if (keep) {
          idx[j] = nodes_.Find(t);
          if (idx[j] < 0) return UnknownNode(t, line, false);
        }
      }
      if (keep) Keep(static_cast<int>(type), idx, phys != 0 ? phys : elem, line);
      else ++skipped_types_[type];
    }
    return ExpectEnd("Elements");
  }
  if (major_ == 2) {
    int64_t n;
    TF_RETURN_IF_ERROR(sc_.Int(&n, "the $Elements count"));
    sc_.SkipLine();
    BinaryReader br = Binary();
    TF_RETURN_IF_ERROR(br.CheckCount(n, 8, "$Elements"));
    int64_t done = 0;
    while (done < n) {
      int32_t type, count, ntags;
      if (!br.Get(&type) || !br.Get(&count) || !br.Get(&ntags))
        return br.Truncated("an element block header");
      const int k = NodesOf(type);
      if (k == 0) return br.ErrorAt(br.file_offset() - 12, absl::StrCat("unknown element type ", type));
      if (count <= 0 || count > n - done)
        return br.ErrorAt(br.file_offset() - 8,
                          absl::StrCat("element block of ", count, " elements does not fit the ",
                                       n, " announced"));
      if (ntags < 0 || ntags > 64) return br.Error(absl::StrCat("bad element tag count ", ntags));
      const size_t rec = 4 * (1 + ntags + k);
      TF_RETURN_IF_ERROR(br.CheckCount(count, rec, "element block"));
      const bool keep = type == kTypeTet || type == kTypeTriangle;
      if (!keep) {
        br.Skip(count * rec);
        skipped_types_[type] += count;
      } else {
        // The whole block at once: records of id, ntags tags, k nodes (int32 each).
        Reserve(type, count);
        const char* base = br.cursor();
        const size_t base_at = br.file_offset();
        auto word = [&](const char* p) {
          int32_t v;
          std::memcpy(&v, p, 4);
          return swap_ ? ByteSwap(v) : v;
        };
        for (int32_t i = 0; i < count; ++i) {
          const char* r = base + i * rec;
          const size_t at = base_at + i * rec;
          const int32_t phys = ntags > 0 ? word(r + 4) : 0, elem = ntags > 1 ? word(r + 8) : 0;
          const char* nodes = r + 4 * (1 + ntags);
          for (int j = 0; j < k; ++j) {
            const int32_t t = word(nodes + 4 * j);
            idx[j] = nodes_.Find(t);
            if (idx[j] < 0) return UnknownNode(t, at, true);
          }
          Keep(type, idx, phys != 0 ? phys : elem, at);
        }
        br.Skip(count * rec);
      }
      done += count;
    }
    ResumeText(br);
    return ExpectEnd("Elements");
  }
  if (!binary_) {
    int64_t nblocks, n, mn, mx;
    TF_RETURN_IF_ERROR(sc_.Int(&nblocks, "the $Elements block count"));
    TF_RETURN_IF_ERROR(sc_.Int(&n, "the $Elements count"));
    TF_RETURN_IF_ERROR(sc_.Int(&mn, "the minimum element tag"));
    TF_RETURN_IF_ERROR(sc_.Int(&mx, "the maximum element tag"));
    TF_RETURN_IF_ERROR(sc_.CheckCount(n, 4, "$Elements"));
    TF_RETURN_IF_ERROR(sc_.CheckCount(nblocks, 8, "$Elements blocks"));
    int64_t done = 0;
    for (int64_t b = 0; b < nblocks; ++b) {
      int64_t dim, etag, type, k;
      TF_RETURN_IF_ERROR(sc_.Int(&dim, "an element block's entity dimension"));
      TF_RETURN_IF_ERROR(sc_.Int(&etag, "an element block's entity tag"));
      TF_RETURN_IF_ERROR(sc_.Int(&type, "an element block's element type"));
      TF_RETURN_IF_ERROR(sc_.Int(&k, "an element block's element count"));
      if (dim < 0 || dim > 3) return sc_.Error(absl::StrCat("entity dimension ", dim, " is not 0..3"));
      const int nn = NodesOf(type);
      if (nn == 0) return sc_.Error(absl::StrCat("unknown element type ", type));
      if (k < 0 || k > n - done)
        return sc_.Error(absl::StrCat("element blocks hold more than the ", n,
                                      " elements announced"));
      const bool keep = type == kTypeTet || type == kTypeTriangle;
      const int32_t label = keep ? EntityLabel(static_cast<int>(dim), static_cast<int32_t>(etag)) : 0;
      for (int64_t i = 0; i < k; ++i) {
        int64_t id, t;
        TF_RETURN_IF_ERROR(sc_.Int(&id, "an element tag"));
        const size_t line = sc_.line();
        for (int j = 0; j < nn; ++j) {
          TF_RETURN_IF_ERROR(sc_.Int(&t, "an element node"));
          if (keep) {
            idx[j] = nodes_.Find(t);
            if (idx[j] < 0) return UnknownNode(t, line, false);
          }
        }
        if (keep) Keep(static_cast<int>(type), idx, label, line);
      }
      if (!keep) skipped_types_[type] += k;
      done += k;
    }
    if (done != n)
      return sc_.Error(absl::StrCat("the element blocks hold ", done, " elements, not the ", n,
                                    " announced"));
    return ExpectEnd("Elements");
  }
  sc_.SkipLine();
  BinaryReader br = Binary();
  uint64_t nblocks, n, mn, mx;
  if (!br.Get(&nblocks) || !br.Get(&n) || !br.Get(&mn) || !br.Get(&mx))
    return br.Truncated("the $Elements header");
  TF_RETURN_IF_ERROR(br.CheckCount(n, 16, "$Elements"));
  TF_RETURN_IF_ERROR(br.CheckCount(nblocks, 20, "$Elements blocks"));
  uint64_t done = 0;
  for (uint64_t b = 0; b < nblocks; ++b) {
    int32_t dim, etag, type;
    uint64_t k;
    if (!br.Get(&dim) || !br.Get(&etag) || !br.Get(&type) || !br.Get(&k))
      return br.Truncated("an element block header");
    if (dim < 0 || dim > 3)
      return br.ErrorAt(br.file_offset() - 20, absl::StrCat("entity dimension ", dim, " is not 0..3"));
    const int nn = NodesOf(type);
    if (nn == 0) return br.ErrorAt(br.file_offset() - 12, absl::StrCat("unknown element type ", type));
    if (k > n - done)
      return br.Error(absl::StrCat("element blocks hold more than the ", n, " elements announced"));
    TF_RETURN_IF_ERROR(br.CheckCount(k, 8 * (1 + nn), "element block"));
    const bool keep = type == kTypeTet || type == kTypeTriangle;
    const int32_t label = keep ? EntityLabel(dim, etag) : 0;
    if (!keep) {
      br.Skip(k * 8 * (1 + nn));
      skipped_types_[type] += k;
    } else {
      Reserve(type, k);
      for (uint64_t i = 0; i < k; ++i) {
        const size_t at = br.file_offset();
        uint64_t id, t;
        br.Get(&id);
        for (int j = 0; j < nn; ++j) {
          br.Get(&t);
          idx[j] = nodes_.Find(static_cast<int64_t>(t));
          if (idx[j] < 0) return UnknownNode(static_cast<int64_t>(t), at, true);
        }
        Keep(type, idx, label, at);
      }
    }
    done += k;
  }
  if (done != n)
    return br.Error(absl::StrCat("the element blocks hold ", done, " elements, not the ", n,
                                 " announced"));
  ResumeText(br);
  return ExpectEnd("Elements");
}

// ---------------------------------------------------------------------------------------------
// Writers.

void AppendQuoted(std::string* o, const std::string& s) {
  *o += '"';
  for (char c : s) *o += (c == '"' || c == '\n') ? '\'' : c;
  *o += '"';
}

void AppendPhysicalNames(std::string* o, const SegmentedMesh& m) {
  if (m.volume_names.empty() && m.surface_names.empty()) return;
  *o += "$PhysicalNames\n";
  AppendInt(o, static_cast<int64_t>(m.volume_names.size() + m.surface_names.size()));
  *o += '\n';
  for (const auto& [tag, name] : m.surface_names) {
    *o += "2 ";
    AppendInt(o, tag);
    *o += ' ';
    AppendQuoted(o, name);
    *o += '\n';
  }
  for (const auto& [tag, name] : m.volume_names) {
    *o += "3 ";
    AppendInt(o, tag);
    *o += ' ';
    AppendQuoted(o, name);
    *o += '\n';
  }
  *o += "$EndPhysicalNames\n";
}

void AppendMeshFormat(std::string* o, const char* version, bool binary) {
  *o += "$MeshFormat\n";
  *o += version;
  *o += binary ? " 1 8\n" : " 0 8\n";
  if (binary) {
    AppendRaw<int32_t>(o, 1);
    *o += '\n';
  }
  *o += "$EndMeshFormat\n";
}

// Runs of consecutive elements with one label: [begin, end) and the label.
struct Run {
  size_t begin, end;
  int32_t label;
};
std::vector<Run> Runs(const std::vector<int32_t>& labels) {
  std::vector<Run> r;
  for (size_t i = 0; i < labels.size();) {
    size_t j = i + 1;
    while (j < labels.size() && labels[j] == labels[i]) ++j;
    r.push_back({i, j, labels[i]});
    i = j;
  }
  return r;
}

}  // namespace

absl::Status ParseGmsh(absl::string_view data, const std::string& path, ParsedMesh* out) {
  GmshReader r(data, path, out);
  return r.Run();
}

std::string WriteGmsh22(const SegmentedMesh& m, bool binary) {
  std::string o;
  o.reserve(m.points.size() * (binary ? 32 : 64) + m.tets.size() * (binary ? 28 : 48) + 1024);
  AppendMeshFormat(&o, "2.2", binary);
  AppendPhysicalNames(&o, m);
  o += "$Nodes\n";
  AppendInt(&o, static_cast<int64_t>(m.points.size()));
  o += '\n';
  for (size_t i = 0; i < m.points.size(); ++i) {
    const Vec3& p = m.points[i];
    if (binary) {
      AppendRaw<int32_t>(&o, static_cast<int32_t>(i + 1));
      AppendRaw<double>(&o, p.x());
      AppendRaw<double>(&o, p.y());
      AppendRaw<double>(&o, p.z());
    } else {
      AppendInt(&o, static_cast<int64_t>(i + 1));
      for (int k = 0; k < 3; ++k) {
        o += ' ';
        AppendDouble(&o, p[k]);
      }
      o += '\n';
    }
  }
  if (binary) o += '\n';
  o += "$EndNodes\n$Elements\n";
  AppendInt(&o, static_cast<int64_t>(m.triangles.size() + m.tets.size()));
  o += '\n';
  int64_t id = 1;
  auto emit = [&](int type, const int32_t* v, int k, int32_t label) {
    if (binary) {
      AppendRaw<int32_t>(&o, static_cast<int32_t>(id++));
      AppendRaw<int32_t>(&o, label);
      AppendRaw<int32_t>(&o, label);
      for (int j = 0; j < k; ++j) AppendRaw<int32_t>(&o, v[j] + 1);
    } else {
      AppendInt(&o, id++);
      o += type == kTypeTet ? " 4 2 " : " 2 2 ";
      AppendInt(&o, label);
      o += ' ';
      AppendInt(&o, label);
      for (int j = 0; j < k; ++j) {
        o += ' ';
        AppendInt(&o, int64_t{v[j]} + 1);
      }
      o += '\n';
    }
  };
  if (binary) {
    if (!m.triangles.empty()) {
      AppendRaw<int32_t>(&o, kTypeTriangle);
      AppendRaw<int32_t>(&o, static_cast<int32_t>(m.triangles.size()));
      AppendRaw<int32_t>(&o, 2);
    }
  }
  for (size_t i = 0; i < m.triangles.size(); ++i)
    emit(kTypeTriangle, m.triangles[i].data(), 3, m.triangle_labels[i]);
  if (binary && !m.tets.empty()) {
    AppendRaw<int32_t>(&o, kTypeTet);
    AppendRaw<int32_t>(&o, static_cast<int32_t>(m.tets.size()));
    AppendRaw<int32_t>(&o, 2);
  }
  for (size_t i = 0; i < m.tets.size(); ++i) emit(kTypeTet, m.tets[i].data(), 4, m.labels[i]);
  if (binary) o += '\n';
  o += "$EndElements\n";
  return o;
}

std::string WriteGmsh41(const SegmentedMesh& m, bool binary) {
  std::string o;
  o.reserve(m.points.size() * (binary ? 40 : 72) + m.tets.size() * (binary ? 40 : 48) + 4096);
  AppendMeshFormat(&o, "4.1", binary);
  AppendPhysicalNames(&o, m);
  // One entity per label: surfaces from triangle labels, volumes from tet labels, each with
  // its bounding box and its label as the one physical tag.
  struct Box {
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    void Add(const Vec3& p) {
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::min(lo[k], p[k]);
        hi[k] = std::max(hi[k], p[k]);
      }
    }
  };
  std::map<int32_t, Box> surf, vol;
  for (size_t i = 0; i < m.triangles.size(); ++i) {
    Box& b = surf[m.triangle_labels[i]];
    for (int32_t v : m.triangles[i]) b.Add(m.points[v]);
  }
  for (size_t i = 0; i < m.tets.size(); ++i) {
    Box& b = vol[m.labels[i]];
    for (int32_t v : m.tets[i]) b.Add(m.points[v]);
  }
  o += "$Entities\n";
  if (binary) {
    for (uint64_t c : {uint64_t{0}, uint64_t{0}, uint64_t{surf.size()}, uint64_t{vol.size()}})
      AppendRaw<uint64_t>(&o, c);
  } else {
    o += "0 0 ";
    AppendInt(&o, static_cast<int64_t>(surf.size()));
    o += ' ';
    AppendInt(&o, static_cast<int64_t>(vol.size()));
    o += '\n';
  }
  for (const auto* ents : {&surf, &vol})
    for (const auto& [tag, b] : *ents) {
      if (binary) {
        AppendRaw<int32_t>(&o, tag);
        for (int k = 0; k < 3; ++k) AppendRaw<double>(&o, b.lo[k]);
        for (int k = 0; k < 3; ++k) AppendRaw<double>(&o, b.hi[k]);
        AppendRaw<uint64_t>(&o, 1);
        AppendRaw<int32_t>(&o, tag);
        AppendRaw<uint64_t>(&o, 0);
      } else {
        AppendInt(&o, tag);
        for (int k = 0; k < 3; ++k) {
          o += ' ';
          AppendDouble(&o, b.lo[k]);
        }
        for (int k = 0; k < 3; ++k) {
          o += ' ';
          AppendDouble(&o, b.hi[k]);
        }
        o += " 1 ";
        AppendInt(&o, tag);
        o += " 0\n";
      }
    }
  if (binary) o += '\n';
  o += "$EndEntities\n$Nodes\n";
  // All nodes in one block on the first volume (or surface) entity.
  const int32_t ndim = vol.empty() ? 2 : 3;
  const int32_t ntag = vol.empty() ? (surf.empty() ? 1 : surf.begin()->first) : vol.begin()->first;
  const int64_t nv = static_cast<int64_t>(m.points.size());
  if (binary) {
    AppendRaw<uint64_t>(&o, nv ? 1 : 0);
    AppendRaw<uint64_t>(&o, nv);
    AppendRaw<uint64_t>(&o, nv ? 1 : 0);
    AppendRaw<uint64_t>(&o, nv);
    if (nv) {
      AppendRaw<int32_t>(&o, ndim);
      AppendRaw<int32_t>(&o, ntag);
      AppendRaw<int32_t>(&o, 0);
      AppendRaw<uint64_t>(&o, nv);
      for (int64_t i = 0; i < nv; ++i) AppendRaw<uint64_t>(&o, i + 1);
      for (const Vec3& p : m.points)
        for (int k = 0; k < 3; ++k) AppendRaw<double>(&o, p[k]);
    }
    o += '\n';
  } else {
    o += nv ? "1 " : "0 ";
    AppendInt(&o, nv);
    o += nv ? " 1 " : " 0 ";
    AppendInt(&o, nv);
    o += '\n';
    if (nv) {
      AppendInt(&o, ndim);
      o += ' ';
      AppendInt(&o, ntag);
      o += " 0 ";
      AppendInt(&o, nv);
      o += '\n';
      for (int64_t i = 0; i < nv; ++i) {
        AppendInt(&o, i + 1);
        o += '\n';
      }
      for (const Vec3& p : m.points) {
        AppendDouble(&o, p.x());
        o += ' ';
        AppendDouble(&o, p.y());
        o += ' ';
        AppendDouble(&o, p.z());
        o += '\n';
      }
    }
  }
  o += "$EndNodes\n$Elements\n";
  const std::vector<Run> tri_runs = Runs(m.triangle_labels), tet_runs = Runs(m.labels);
  const int64_t ne = static_cast<int64_t>(m.triangles.size() + m.tets.size());
  const int64_t nb = static_cast<int64_t>(tri_runs.size() + tet_runs.size());
  if (binary) {
    AppendRaw<uint64_t>(&o, nb);
    AppendRaw<uint64_t>(&o, ne);
    AppendRaw<uint64_t>(&o, ne ? 1 : 0);
    AppendRaw<uint64_t>(&o, ne);
  } else {
    AppendInt(&o, nb);
    o += ' ';
    AppendInt(&o, ne);
    o += ne ? " 1 " : " 0 ";
    AppendInt(&o, ne);
    o += '\n';
  }
  int64_t id = 1;
  auto blocks = [&](const std::vector<Run>& runs, int dim, int type, int k, auto&& nodes) {
    for (const Run& r : runs) {
      if (binary) {
        AppendRaw<int32_t>(&o, dim);
        AppendRaw<int32_t>(&o, r.label);
        AppendRaw<int32_t>(&o, type);
        AppendRaw<uint64_t>(&o, r.end - r.begin);
      } else {
        AppendInt(&o, dim);
        o += ' ';
        AppendInt(&o, r.label);
        o += ' ';
        AppendInt(&o, type);
        o += ' ';
        AppendInt(&o, static_cast<int64_t>(r.end - r.begin));
        o += '\n';
      }
      for (size_t i = r.begin; i < r.end; ++i) {
        const int32_t* v = nodes(i);
        if (binary) {
          AppendRaw<uint64_t>(&o, id++);
          for (int j = 0; j < k; ++j) AppendRaw<uint64_t>(&o, uint64_t(v[j]) + 1);
        } else {
          AppendInt(&o, id++);
          for (int j = 0; j < k; ++j) {
            o += ' ';
            AppendInt(&o, int64_t{v[j]} + 1);
          }
          o += '\n';
        }
      }
    }
  };
  blocks(tri_runs, 2, kTypeTriangle, 3, [&](size_t i) { return m.triangles[i].data(); });
  blocks(tet_runs, 3, kTypeTet, 4, [&](size_t i) { return m.tets[i].data(); });
  if (binary) o += '\n';
  o += "$EndElements\n";
  return o;
}

}  // namespace tetflow::io
