// `tetflow bench-io FILE...`: reading and writing speed of every mesh format. For each file:
// read (parse only, and parse + validation), then write it in every format variant to a
// temporary directory and read each back, printing format, bytes, seconds, MB/s and tets/s.
// Best of --repeat runs (default 3).
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <ctime>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <string>

#include "absl/strings/str_cat.h"
#include "client/cpp/cli/cli_io.h"
#include "client/cpp/cli/command.h"
#include "core/io/mesh_io.h"

namespace tetflow::cli {
namespace {

// Best of `repeat` runs: wall seconds and the process CPU seconds of that run (CPU time shows
// the cost when the machine is shared and the wall clock includes waiting for a core).
struct Timing {
  double wall = -1, cpu = -1;
};
double CpuNow() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + ts.tv_nsec * 1e-9;
}
Timing Best(int repeat, const std::function<bool()>& f) {
  Timing best{1e300, 1e300};
  for (int i = 0; i < repeat; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = CpuNow();
    if (!f()) return {};
    const double c = CpuNow() - c0;
    const double w = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    best.wall = std::min(best.wall, w);
    best.cpu = std::min(best.cpu, c);
  }
  return best;
}

uint64_t FileBytes(const std::string& p) {
  struct stat st;
  return ::stat(p.c_str(), &st) == 0 ? static_cast<uint64_t>(st.st_size) : 0;
}

void Row(const std::string& file, const std::string& variant, const char* op, uint64_t bytes,
         Timing t, size_t tets) {
  std::printf("%-24s %-11s %-14s %10llu %8.4f %8.1f %11.0f %8.4f %9.1f %11.0f\n", file.c_str(),
              variant.c_str(), op, static_cast<unsigned long long>(bytes), t.wall,
              bytes / 1e6 / t.wall, tets / t.wall, t.cpu, bytes / 1e6 / t.cpu, tets / t.cpu);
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
  std::printf("%-24s %-11s %-14s %10s %8s %8s %11s %8s %9s %11s\n", "file", "variant", "op",
              "bytes", "wall s", "MB/s", "tets/s", "cpu s", "MB/cpu-s", "tets/cpu-s");
  int rc = kOk;
  for (const std::string& file : p.positional) {
    const std::string base = std::filesystem::path(file).filename().string();
    ReadReport rep;
    auto mesh = ReadMesh(file, {}, &rep);
    if (!mesh.ok()) {
      rc = ReportReadError(mesh.status());  // 3 bad content, 4 the file cannot be read
      continue;
    }
    const size_t nt = mesh->tets.size() ? mesh->tets.size() : mesh->triangles.size();
    ReadOptions parse_only;
    parse_only.skip_validation = true;
    auto timed_read = [&](const std::string& path, const ReadOptions& ro, const std::string& name,
                          const char* op) {
      uint64_t bytes = 0;
      const Timing s = Best(repeat, [&] {
        ReadReport r;
        auto m = ReadMesh(path, ro, &r);
        bytes = r.bytes;
        return m.ok();
      });
      if (s.wall < 0) {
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
      const Timing ws = Best(repeat, [&] { return WriteMesh(*mesh, out, wo).ok(); });
      if (ws.wall < 0) {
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
              "best of %d runs; cpu = process CPU time, which excludes waiting for a core on a shared "
              "machine; tets/s counts triangles for surface meshes)\n", repeat);
  return rc;
}

}  // namespace

TETFLOW_REGISTER_COMMAND("bench-io", "bench-io FILE... [--repeat N]",
                         "time reading and writing in every mesh format", RunBenchIo);

}  // namespace tetflow::cli
