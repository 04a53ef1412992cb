// Dispatch on the format, whole-file reading (gzip-aware), the checks shared by every reader,
// and atomic writing (temporary file in the same directory, then rename).
#include "core/io/mesh_io.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <optional>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/io/file_bytes.h"
#include "core/io/formats.h"

namespace tetflow {
namespace {

using io::FileBytes;
using io::FileError;
using io::ParsedMesh;

bool HasGzipMagic(absl::string_view b) {
  return b.size() >= 2 && static_cast<unsigned char>(b[0]) == 0x1f &&
         static_cast<unsigned char>(b[1]) == 0x8b;
}

// One inflate of gzip bytes: the decoded bytes go to dst[0, dst_size) and, past it (or when
// dst is null), to a small scratch buffer, only counted; stops once more than `limit` bytes
// were decoded. *total: the bytes decoded (limit + 1 when it stopped at the limit).
absl::Status InflateGzip(absl::string_view in, const std::string& name, uint64_t limit, char* dst,
                         size_t dst_size, uint64_t* total) {
  z_stream zs{};
  if (inflateInit2(&zs, 16 + MAX_WBITS) != Z_OK)
    return absl::InternalError(absl::StrCat(name, ": zlib inflateInit2 failed"));
  zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(in.data()));
  zs.avail_in = static_cast<uInt>(std::min<size_t>(in.size(), UINT32_MAX));
  char scratch[1 << 16];
  uint64_t used = 0;
  int rc = Z_OK;
  while (rc != Z_STREAM_END && used <= limit) {
    const bool into_dst = dst != nullptr && used < dst_size;
    zs.next_out = reinterpret_cast<Bytef*>(into_dst ? dst + used : scratch);
    zs.avail_out = static_cast<uInt>(into_dst ? std::min<uint64_t>(dst_size - used, UINT32_MAX)
                                              : sizeof(scratch));
    const size_t before = zs.avail_out;
    rc = inflate(&zs, Z_NO_FLUSH);
    used += before - zs.avail_out;
    if (rc == Z_STREAM_END) break;
    if (rc != Z_OK && !(rc == Z_BUF_ERROR && zs.avail_in > 0)) {
      const std::string msg = zs.msg ? zs.msg : "truncated";
      const size_t at = zs.total_in;
      inflateEnd(&zs);
      return absl::InvalidArgumentError(
          absl::StrCat(name, ":byte ", at, ": gzip data is corrupt or truncated: ", msg));
    }
  }
  inflateEnd(&zs);
  *total = std::min<uint64_t>(used, limit + 1);
  return absl::OkStatus();
}

// Inflates gzip bytes held in memory into one buffer of exactly their decoded size: a first
// pass only counts (a bomb is refused at the budget having allocated nothing), the second
// fills. Peak memory: the input and its output, never a doubling buffer's extra half.
absl::Status Gunzip(absl::string_view in, const std::string& name, io::DecodeBudget* budget,
                    std::string* out) {
  const uint64_t cap = static_cast<uint64_t>(budget->left());
  out->clear();
  uint64_t size = 0;
  if (auto s = InflateGzip(in, name, cap, nullptr, 0, &size); !s.ok()) return s;
  if (size > cap) return budget->Exceeded(name, "the gzip content");
  out->resize(static_cast<size_t>(size));
  uint64_t again = 0;
  if (auto s = InflateGzip(in, name, cap, out->data(), out->size(), &again); !s.ok()) return s;
  if (again != size)
    return absl::InternalError(absl::StrCat(name, ": gzip content decoded to ", again, " bytes, then ", size));
  return budget->Take(size, name, "the gzip content");
}

absl::string_view StripGz(absl::string_view path) {
  if (absl::EndsWithIgnoreCase(path, ".gz")) path.remove_suffix(3);
  return path;
}

// Guesses the format from the first bytes when the name says nothing.
std::optional<MeshFormat> SniffFormat(absl::string_view b) {
  absl::string_view head = b.substr(0, 256);
  if (b.size() >= 8) {
    int32_t code;
    std::memcpy(&code, b.data(), 4);
    if (code == 1 || code == 16777216) return MeshFormat::kMeditBinary;
  }
  if (absl::StrContains(head, "$MeshFormat")) return MeshFormat::kGmsh41;
  if (absl::StrContains(head, "MeshVersionFormatted")) return MeshFormat::kMedit;
  if (absl::StrContains(head, "<VTKFile")) return MeshFormat::kVtu;
  if (absl::StartsWithIgnoreCase(head, "# vtk")) return MeshFormat::kVtk;
  return std::nullopt;
}

absl::Status CheckIndices(const ParsedMesh& p, const std::string& path) {
  const int64_t nv = static_cast<int64_t>(p.mesh.points.size());
  auto bad = [&](const char* what, size_t i, uint64_t where, int64_t v) {
    const std::string w = io::WhereText(p, where);
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s:%s: %s %d: vertex index %d is out of range %d..%d", path,
        p.where_is_byte ? w : w.substr(5), what, i + 1, v + p.index_base, p.index_base,
        nv - 1 + p.index_base));
  };
  for (size_t t = 0; t < p.mesh.tets.size(); ++t)
    for (int32_t v : p.mesh.tets[t])
      if (v < 0 || v >= nv) return bad("tet", t, t < p.tet_where.size() ? p.tet_where[t] : 0, v);
  for (size_t t = 0; t < p.mesh.triangles.size(); ++t)
    for (int32_t v : p.mesh.triangles[t])
      if (v < 0 || v >= nv)
        return bad("triangle", t, t < p.tri_where.size() ? p.tri_where[t] : 0, v);
  if (p.mesh.labels.size() != p.mesh.tets.size() ||
      p.mesh.triangle_labels.size() != p.mesh.triangles.size())
    return absl::InternalError(absl::StrCat(path, ": reader produced inconsistent label counts"));
  return absl::OkStatus();
}

// The checks shared by every reader, validation and the report.
absl::StatusOr<SegmentedMesh> Finish(ParsedMesh& p, const std::string& path, size_t bytes,
                                     const ReadOptions& options, ReadReport* report) {
  if (auto s = CheckIndices(p, path); !s.ok()) return s;
  if (p.mesh.tets.empty() && p.mesh.triangles.empty())
    return absl::InvalidArgumentError(
        absl::StrCat(path, ":", p.where_is_byte ? "byte 0" : "1",
                     ": the file has no tetrahedra and no triangles"));
  ValidateReport vr;
  if (!options.skip_validation) {
    std::optional<size_t> first;
    TetLocator where = [&](size_t t) {
      if (!first) first = t;
      return t < p.tet_where.size() ? io::WhereText(p, p.tet_where[t]) : std::string();
    };
    absl::Status s = ValidateAndOrient(p.mesh, options.validate, where, &vr,
                                       options.keep_neighbors && report ? &report->neighbors
                                                                        : nullptr);
    if (absl::IsCancelled(s)) return absl::CancelledError(absl::StrCat(path, ": ", s.message()));
    if (!s.ok()) {
      std::string at;
      if (first && *first < p.tet_where.size()) {
        const std::string w = io::WhereText(p, p.tet_where[*first]);
        at = p.where_is_byte ? w : w.substr(5);  // "line 12" -> "12"
      }
      return absl::InvalidArgumentError(
          at.empty() ? absl::StrCat(path, ": ", s.message())
                     : absl::StrCat(path, ":", at, ": ", s.message()));
    }
  }
  if (report) {
    report->format = p.format;
    report->bytes = bytes;
    report->reoriented = vr.reoriented;
    report->ignored = std::move(p.ignored);
  }
  return std::move(p.mesh);
}

absl::Status ParseBytes(MeshFormat f, absl::string_view bytes, const std::string& name,
                        io::DecodeBudget* budget, ParsedMesh* p) {
  if (bytes.empty())
    return absl::InvalidArgumentError(absl::StrCat(name, ":1: empty file"));
  p->format = f;
  switch (f) {
    case MeshFormat::kMedit:
      return io::ParseMedit(bytes, name, p);
    case MeshFormat::kMeditBinary:
      return io::ParseMeditBinary(bytes, name, p);
    case MeshFormat::kGmsh22:
    case MeshFormat::kGmsh41:
      return io::ParseGmsh(bytes, name, p);
    case MeshFormat::kVtu:
      return io::ParseVtu(bytes, name, p, budget);
    case MeshFormat::kVtk:
      return io::ParseVtk(bytes, name, p);
    case MeshFormat::kTetgen:
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": TetGen meshes are two files (.node + .ele); read them by path"));
    case MeshFormat::kAuto:
      break;
  }
  return absl::InvalidArgumentError(absl::StrCat(name, ": unknown mesh format"));
}

absl::StatusOr<MeshFormat> ResolveFormat(MeshFormat f, absl::string_view name,
                                         absl::string_view bytes) {
  if (f != MeshFormat::kAuto) return f;
  f = FormatFromPath(name);
  if (f != MeshFormat::kAuto) return f;
  if (auto s = SniffFormat(bytes)) return *s;
  return absl::InvalidArgumentError(absl::StrCat(
      name, ": cannot tell the mesh format from the name or the content; use one of the "
            "extensions .mesh .meshb .msh .vtu .vtk .node .ele (optionally .gz) or name the "
            "format"));
}

// Stem of a TetGen path: "a/b.1.node" -> "a/b.1"; a path without .node/.ele is the stem.
std::string TetgenStem(absl::string_view path) {
  absl::string_view p = StripGz(path);
  if (absl::EndsWithIgnoreCase(p, ".node")) p.remove_suffix(5);
  else if (absl::EndsWithIgnoreCase(p, ".ele")) p.remove_suffix(4);
  else if (absl::EndsWithIgnoreCase(p, ".face")) p.remove_suffix(5);
  return std::string(p);
}

// Reads STEM+ext or STEM+ext+".gz", whichever exists (the first). "" path when neither.
absl::Status ReadTetgenPart(const std::string& stem, const char* ext, bool required,
                            io::DecodeBudget* budget, std::string* used_path, FileBytes* out) {
  for (const std::string& c : {absl::StrCat(stem, ext), absl::StrCat(stem, ext, ".gz")}) {
    if (::access(c.c_str(), F_OK) == 0) {
      *used_path = c;
      return out->Read(c, budget);
    }
  }
  used_path->clear();
  out->Release();
  if (!required) return absl::OkStatus();
  return absl::NotFoundError(
      absl::StrCat(stem, ext, ": cannot open: No such file or directory (TetGen meshes need "
                   "both .node and .ele)"));
}

absl::StatusOr<SegmentedMesh> ReadTetgen(const std::string& path, const ReadOptions& options,
                                         ReadReport* report) {
  const std::string stem = TetgenStem(path);
  std::string node_path, ele_path, face_path;
  FileBytes node, ele, face;
  io::DecodeBudget budget(options.max_decoded_bytes);
  if (auto s = ReadTetgenPart(stem, ".node", true, &budget, &node_path, &node); !s.ok()) return s;
  if (auto s = ReadTetgenPart(stem, ".ele", true, &budget, &ele_path, &ele); !s.ok()) return s;
  if (auto s = ReadTetgenPart(stem, ".face", false, &budget, &face_path, &face); !s.ok()) return s;
  ParsedMesh p;
  p.format = MeshFormat::kTetgen;
  if (auto s = io::ParseTetgen(node.view(), node_path, ele.view(), ele_path, face.view(),
                               face_path, &p);
      !s.ok())
    return s;
  const size_t bytes = node.size() + ele.size() + face.size();
  node.Release();
  ele.Release();
  face.Release();
  return Finish(p, ele_path, bytes, options, report);
}

// Writes `parts` (name suffix -> bytes) atomically: each goes to a temporary in the target's
// directory and is renamed over the target only when fully written.
absl::Status WriteFileAtomically(const std::string& path, absl::string_view bytes, bool gzip) {
  std::string tmpl = absl::StrCat(path, ".tmp-XXXXXX");
  const int fd = ::mkstemp(tmpl.data());
  if (fd < 0) return FileError(path, "cannot create a temporary file beside it", errno);
  const std::string tmp = tmpl;
  auto fail = [&](absl::Status s) {
    ::unlink(tmp.c_str());
    return s;
  };
  struct stat st;
  const mode_t mode = (::stat(path.c_str(), &st) == 0) ? (st.st_mode & 07777) : 0644;
  ::fchmod(fd, mode);
  if (gzip) {
    gzFile gz = gzdopen(fd, "wb6");
    if (gz == nullptr) {
      ::close(fd);
      return fail(FileError(path, "cannot start gzip output", errno));
    }
    gzbuffer(gz, 1 << 18);
    size_t done = 0;
    while (done < bytes.size()) {
      const unsigned n = static_cast<unsigned>(std::min<size_t>(bytes.size() - done, 1u << 30));
      const int w = gzwrite(gz, bytes.data() + done, n);
      if (w <= 0) {
        int errnum = 0;
        const std::string msg = gzerror(gz, &errnum);
        const int e = errno;
        gzclose(gz);
        return fail(errnum == Z_ERRNO ? FileError(path, "write error", e)
                                      : absl::InternalError(absl::StrCat(path, ": gzip: ", msg)));
      }
      done += static_cast<size_t>(w);
    }
    const int rc = gzclose(gz);
    if (rc != Z_OK) return fail(FileError(path, "write error (gzip close)", errno ? errno : EIO));
  } else {
    size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t w = ::write(fd, bytes.data() + done, bytes.size() - done);
      if (w < 0) {
        if (errno == EINTR) continue;
        const int e = errno;
        ::close(fd);
        return fail(FileError(path, "write error", e));
      }
      done += static_cast<size_t>(w);
    }
    if (::close(fd) != 0) return fail(FileError(path, "write error (close)", errno));
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0)
    return fail(FileError(path, "cannot rename the temporary file onto it", errno));
  return absl::OkStatus();
}

absl::StatusOr<std::string> Serialize(const SegmentedMesh& mesh, MeshFormat f,
                                      const WriteOptions& o) {
  switch (f) {
    case MeshFormat::kMedit:
      return io::WriteMedit(mesh);
    case MeshFormat::kMeditBinary:
      return io::WriteMeditBinary(mesh);
    case MeshFormat::kGmsh22:
      return io::WriteGmsh22(mesh, o.binary);
    case MeshFormat::kGmsh41:
      return io::WriteGmsh41(mesh, o.binary);
    case MeshFormat::kVtu:
      return io::WriteVtu(mesh, o.binary || o.compress, o.compress);
    case MeshFormat::kVtk:
      return io::WriteVtk(mesh, o.binary);
    case MeshFormat::kTetgen:
      return absl::InvalidArgumentError("TetGen meshes are two files; write them by path");
    case MeshFormat::kAuto:
      break;
  }
  return absl::InvalidArgumentError("no output format given");
}

absl::Status CheckWritable(const SegmentedMesh& mesh, const std::string& path) {
  if (mesh.labels.size() != mesh.tets.size() ||
      mesh.triangle_labels.size() != mesh.triangles.size())
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot write: the label arrays do not match the element arrays"));
  return absl::OkStatus();
}

}  // namespace

namespace io {
std::string WhereText(const ParsedMesh& p, uint64_t where) {
  return absl::StrCat(p.where_is_byte ? "byte " : "line ", where);
}
}  // namespace io

absl::StatusOr<MeshFormat> ParseFormatName(absl::string_view name) {
  const std::string n = absl::AsciiStrToLower(name);
  if (n == "mesh" || n == "medit") return MeshFormat::kMedit;
  if (n == "meshb") return MeshFormat::kMeditBinary;
  if (n == "msh" || n == "msh4" || n == "msh41" || n == "gmsh") return MeshFormat::kGmsh41;
  if (n == "msh2" || n == "msh22") return MeshFormat::kGmsh22;
  if (n == "vtu") return MeshFormat::kVtu;
  if (n == "vtk") return MeshFormat::kVtk;
  if (n == "tetgen" || n == "node" || n == "ele") return MeshFormat::kTetgen;
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown mesh format '", name, "' (known: mesh meshb msh msh2 msh4 vtu vtk tetgen)"));
}

std::string FormatName(MeshFormat f) {
  switch (f) {
    case MeshFormat::kAuto: return "auto";
    case MeshFormat::kMedit: return "mesh";
    case MeshFormat::kMeditBinary: return "meshb";
    case MeshFormat::kGmsh22: return "msh2";
    case MeshFormat::kGmsh41: return "msh4";
    case MeshFormat::kVtu: return "vtu";
    case MeshFormat::kVtk: return "vtk";
    case MeshFormat::kTetgen: return "tetgen";
  }
  return "unknown";
}

MeshFormat FormatFromPath(absl::string_view path) {
  const absl::string_view p = StripGz(path);
  const size_t slash = p.find_last_of('/');
  const absl::string_view base = slash == absl::string_view::npos ? p : p.substr(slash + 1);
  const size_t dot = base.find_last_of('.');
  if (dot == absl::string_view::npos) return MeshFormat::kAuto;
  const absl::string_view ext = base.substr(dot + 1);
  auto f = ParseFormatName(ext);
  if (!f.ok() || absl::EqualsIgnoreCase(ext, "tetgen") || absl::EqualsIgnoreCase(ext, "gmsh") ||
      absl::EqualsIgnoreCase(ext, "medit"))
    return MeshFormat::kAuto;
  return *f;
}

absl::StatusOr<SegmentedMesh> ReadMesh(const std::string& path, const ReadOptions& options,
                                       ReadReport* report) {
  MeshFormat f = options.format;
  if (f == MeshFormat::kAuto) f = FormatFromPath(path);
  if (f == MeshFormat::kTetgen) return ReadTetgen(path, options, report);
  FileBytes bytes;
  io::DecodeBudget budget(options.max_decoded_bytes);
  if (auto s = bytes.Read(path, &budget); !s.ok()) return s;
  auto rf = ResolveFormat(f, path, bytes.view());
  if (!rf.ok()) return rf.status();
  ParsedMesh p;
  if (auto s = ParseBytes(*rf, bytes.view(), path, &budget, &p); !s.ok()) return s;
  const size_t n = bytes.size();
  bytes.Release();
  return Finish(p, path, n, options, report);
}

absl::StatusOr<SegmentedMesh> ReadMeshFromBytes(absl::string_view bytes, absl::string_view name,
                                                const ReadOptions& options, ReadReport* report) {
  const std::string n(name);
  std::string inflated;
  io::DecodeBudget budget(options.max_decoded_bytes);
  if (HasGzipMagic(bytes)) {
    if (auto s = Gunzip(bytes, n, &budget, &inflated); !s.ok()) return s;
    bytes = inflated;
  }
  auto rf = ResolveFormat(options.format, name, bytes);
  if (!rf.ok()) return rf.status();
  ParsedMesh p;
  if (auto s = ParseBytes(*rf, bytes, n, &budget, &p); !s.ok()) return s;
  return Finish(p, n, bytes.size(), options, report);
}

absl::Status WriteMesh(const SegmentedMesh& mesh, const std::string& path,
                       const WriteOptions& options) {
  if (auto s = CheckWritable(mesh, path); !s.ok()) return s;
  MeshFormat f = options.format == MeshFormat::kAuto ? FormatFromPath(path) : options.format;
  if (f == MeshFormat::kAuto)
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": cannot tell the output format from the extension; use .mesh .meshb .msh .vtu "
              ".vtk .node/.ele (optionally .gz) or name the format"));
  const bool gzip = options.gzip || absl::EndsWithIgnoreCase(path, ".gz");
  if (f == MeshFormat::kTetgen) {
    const std::string stem = TetgenStem(path);
    const io::TetgenFiles t = io::WriteTetgen(mesh);
    const char* gz = gzip ? ".gz" : "";
    if (auto s = WriteFileAtomically(absl::StrCat(stem, ".node", gz), t.node, gzip); !s.ok())
      return s;
    if (auto s = WriteFileAtomically(absl::StrCat(stem, ".ele", gz), t.ele, gzip); !s.ok())
      return s;
    if (!t.face.empty())
      return WriteFileAtomically(absl::StrCat(stem, ".face", gz), t.face, gzip);
    return absl::OkStatus();
  }
  auto bytes = Serialize(mesh, f, options);
  if (!bytes.ok())
    return absl::Status(bytes.status().code(), absl::StrCat(path, ": ", bytes.status().message()));
  return WriteFileAtomically(path, *bytes, gzip);
}

absl::StatusOr<std::string> WriteMeshToBytes(const SegmentedMesh& mesh, MeshFormat format,
                                             const WriteOptions& options) {
  if (auto s = CheckWritable(mesh, "(memory)"); !s.ok()) return s;
  if (format == MeshFormat::kAuto) format = options.format;
  auto bytes = Serialize(mesh, format, options);
  if (!bytes.ok() || !options.gzip) return bytes;
  z_stream zs{};
  if (deflateInit2(&zs, 6, Z_DEFLATED, 16 + MAX_WBITS, 8, Z_DEFAULT_STRATEGY) != Z_OK)
    return absl::InternalError("zlib deflateInit2 failed");
  std::string out(deflateBound(&zs, bytes->size()), '\0');
  zs.next_in = reinterpret_cast<Bytef*>(bytes->data());
  zs.avail_in = static_cast<uInt>(bytes->size());
  zs.next_out = reinterpret_cast<Bytef*>(out.data());
  zs.avail_out = static_cast<uInt>(out.size());
  const int rc = deflate(&zs, Z_FINISH);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  if (rc != Z_STREAM_END) return absl::InternalError("zlib deflate failed");
  return out;
}

}  // namespace tetflow
