// `tetflow bench-io FILE...`: reading and writing speed of every mesh format. For each file:
// read (parse only, and parse + validation), then write it in every format variant to a
// temporary directory and read each back, printing format, bytes, seconds, MB/s and tets/s.
// Best of --repeat runs (default 3).
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <string>

#include "absl/strings/str_cat.h"
#include "client/cpp/cli/command.h"
#include "core/io/mesh_io.h"

namespace tetflow::cli {
namespace {

double Best(int repeat, const std::function<bool()>& f) {
  double best = 1e300;
  for (int i = 0; i < repeat; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    if (!f()) return -1;
    best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  return best;
}

uint64_t FileBytes(const std::string& p) {
  struct stat st;
  return ::stat(p.c_str(), &st) == 0 ? static_cast<uint64_t>(st.st_size) : 0;
}

void Row(const std::string& file, const std::string& variant, const char* op, uint64_t bytes,
         double secs, size_t tets) {
  std::printf("%-28s %-12s %-15s %11llu %9.4f %9.1f %12.0f\n", file.c_str(), variant.c_str(), op,
              static_cast<unsigned long long>(bytes), secs, bytes / 1e6 / secs, tets / secs);
}

struct Variant {
  const char* name;
  const char* file;
  MeshFormat format;
  bool binary, compress;
};
constexpr Variant kVariants[] = {
    {"mesh", "x.mesh", MeshFormat::kMedit, false, false},
    {"meshb", "x.meshb", MeshFormat::kMeditBinary, false, false},
    {"msh2", "x2.msh", MeshFormat::kGmsh22, false, false},
    {"msh2-bin", "x2b.msh", MeshFormat::kGmsh22, true, false},
    {"msh4", "x4.msh", MeshFormat::kGmsh41, false, false},
    {"msh4-bin", "x4b.msh", MeshFormat::kGmsh41, true, false},
    {"vtu", "x.vtu", MeshFormat::kVtu, false, false},
    {"vtu-base64", "xb.vtu", MeshFormat::kVtu, true, false},
    {"vtu-zlib", "xz.vtu", MeshFormat::kVtu, true, true},
    {"vtk", "x.vtk", MeshFormat::kVtk, false, false},
    {"vtk-bin", "xb.vtk", MeshFormat::kVtk, true, false},
    {"tetgen", "x.node", MeshFormat::kTetgen, false, false},
    {"mesh.gz", "x.mesh.gz", MeshFormat::kMedit, false, false},
};

int RunBenchIo(const std::vector<std::string>& args) {
  ParsedArgs p = ParseArgs(args, {"help", "input-only"});
  if (p.has("help") || p.positional.empty()) {
    std::fprintf(p.has("help") ? stdout : stderr,
                 "usage: tetflow bench-io FILE... [--repeat N] [--tmp DIR] [--input-only]\n"
                 "prints, per file and per format variant: bytes, best-of-N seconds, MB/s and "
                 "tets/s for parse (no validation), read (parse + validation) and write\n");
    return p.has("help") ? kOk : kUsage;
  }
  const int repeat = std::max(1, std::atoi(p.get("repeat", "3").c_str()));
  std::string tmp = p.get("tmp");
  bool own_tmp = false;
  if (tmp.empty()) {
    tmp = (std::filesystem::temp_directory_path() / absl::StrCat("tetflow-bench-io-", getpid())).string();
    own_tmp = true;
  }
  std::filesystem::create_directories(tmp);
  std::printf("%-28s %-12s %-15s %11s %9s %9s %12s\n", "file", "variant", "op", "bytes", "seconds",
              "MB/s", "tets/s");
  int rc = kOk;
  for (const std::string& file : p.positional) {
    const std::string base = std::filesystem::path(file).filename().string();
    ReadReport rep;
    auto mesh = ReadMesh(file, {}, &rep);
    if (!mesh.ok()) {
      std::fprintf(stderr, "tetflow: %s\n", std::string(mesh.status().message()).c_str());
      rc = kBadInput;
      continue;
    }
    const size_t nt = mesh->tets.size() ? mesh->tets.size() : mesh->triangles.size();
    ReadOptions parse_only;
    parse_only.skip_validation = true;
    auto timed_read = [&](const std::string& path, const ReadOptions& ro, const std::string& name,
                          const char* op) {
      uint64_t bytes = 0;
      const double s = Best(repeat, [&] {
        ReadReport r;
        auto m = ReadMesh(path, ro, &r);
        bytes = r.bytes;
        return m.ok();
      });
      if (s < 0) {
        std::fprintf(stderr, "tetflow: %s: read back failed\n", path.c_str());
        rc = kInternal;
        return;
      }
      Row(base, name, op, bytes, s, nt);
    };
    const std::string fmt = FormatName(rep.format);
    timed_read(file, parse_only, absl::StrCat(fmt, "*"), "parse");
    timed_read(file, {}, absl::StrCat(fmt, "*"), "read+validate");
    for (const Variant& v : kVariants) {
      if (p.has("input-only")) break;
      const std::string out = absl::StrCat(tmp, "/", v.file);
      WriteOptions wo;
      wo.format = v.format;
      wo.binary = v.binary;
      wo.compress = v.compress;
      const double ws = Best(repeat, [&] { return WriteMesh(*mesh, out, wo).ok(); });
      if (ws < 0) {
        std::fprintf(stderr, "tetflow: %s: write failed\n", out.c_str());
        rc = kIoError;
        continue;
      }
      uint64_t wbytes = FileBytes(out);
      if (v.format == MeshFormat::kTetgen)
        wbytes += FileBytes(absl::StrCat(tmp, "/x.ele")) + FileBytes(absl::StrCat(tmp, "/x.face"));
      Row(base, v.name, "write", wbytes, ws, nt);
      timed_read(out, parse_only, v.name, "parse");
      timed_read(out, {}, v.name, "read+validate");
    }
  }
  if (own_tmp) std::filesystem::remove_all(tmp);
  std::printf("(MB/s: uncompressed bytes parsed or written per second; * = the input file; "
              "best of %d runs; tets/s counts triangles for surface meshes)\n", repeat);
  return rc;
}

}  // namespace

TETFLOW_REGISTER_COMMAND("bench-io", "bench-io FILE... [--repeat N]",
                         "time reading and writing in every mesh format", RunBenchIo);

}  // namespace tetflow::cli
