// `tetflow stats FILE [--json] [--format F] [--allow-degenerate]`: the statistics record.
#include <chrono>
#include <cstdio>
#include <ctime>
#include <iostream>

#include "client/cpp/cli/command.h"
#include "client/cpp/cli/cli_io.h"
#include "core/mesh/validate.h"
#include "core/quality/stats.h"

namespace tetflow::cli {
namespace {

double ProcessCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + ts.tv_nsec * 1e-9;
}

int RunStats(const std::vector<std::string>& args) {
  ParsedArgs p = ParseArgs(args, {"json", "allow-degenerate", "help", "no-histogram"});
  if (p.has("help") || p.positional.size() != 1) {
    std::fprintf(p.has("help") ? stdout : stderr,
                 "usage: tetflow stats FILE [--json] [--no-histogram] [--format FORMAT] "
                 "[--allow-degenerate]\n");
    return p.has("help") ? kOk : kUsage;
  }
  ReadReport report;
  // A tangled mesh is read (not refused) and its tangle reported with the statistics.
  auto mesh = ReadMeshForCli(p.positional[0], p, &report, /*keep_neighbors=*/true,
                             /*allow_tangled=*/true);
  if (!mesh.ok()) return ReportReadError(mesh.status());
  // The statistics take the neighbours validation built while reading.
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = ProcessCpuSeconds();
  const QualityStats s = ComputeStats(*mesh, &report.neighbors);
  const double cpu = ProcessCpuSeconds() - c0;
  const TangleReport tangle = FindTangle(*mesh, report.neighbors);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (p.has("json")) {
    auto j = StatsToJson(s, !p.has("no-histogram"));
    j["file"] = p.positional[0];
    j["stats_seconds"] = secs;
    j["stats_cpu_seconds"] = cpu;  // all threads: shows the cost when the machine is shared
    if (tangle.tangled()) {
      std::vector<int64_t> first;
      for (int32_t t : tangle.first_inverted) first.push_back(int64_t(t) + 1);
      j["tangle"] = {{"inverted", tangle.inverted},
                     {"folded_faces", tangle.folded_faces},
                     {"degenerate", tangle.degenerate},
                     {"first_inverted_tets", first},
                     {"message", DescribeTangle(*mesh, tangle)}};
    }
    std::cout << j.dump(1) << "\n";
  } else {
    std::cout << p.positional[0] << "\n" << StatsToText(s);
    if (tangle.tangled()) std::cout << DescribeTangle(*mesh, tangle) << "\n";
  }
  return kOk;
}

}  // namespace

TETFLOW_REGISTER_COMMAND("stats", "stats FILE [--json]", "print the quality and interface statistics",
                         RunStats);

}  // namespace tetflow::cli
