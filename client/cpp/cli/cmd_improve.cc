// `tetflow improve IN OUT [--name=value ...] [--json]`: runs the engine locally (Improve()),
// printing one line of statistics per step (one JSON object per line with --json) and a progress
// indicator on stderr, then writes OUT in any supported format. With --server ADDR it delegates
// to the remote verb (improve-remote) when the client library is built in.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <csignal>
#include <cstdio>
#include <iostream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "client/cpp/cli/cli_io.h"
#include "client/cpp/cli/command.h"
#include "client/cpp/cli/progress_bar.h"
#include "core/mesh/validate.h"
#include "core/pipeline/options.h"
#include "core/pipeline/pipeline.h"
#include "core/pipeline/schedule.h"

namespace tetflow::cli {
namespace {

std::atomic<bool> g_interrupted{false};
void OnSigint(int) { g_interrupted = true; }

std::string OptionHelp() {
  std::string s = "engine options (--name=value; defaults and ranges from the option table):\n";
  for (const OptionInfo& o : OptionTable()) {
    std::string range;
    switch (o.type) {
      case OptionInfo::Type::kBool: range = "bool"; break;
      case OptionInfo::Type::kInt: range = absl::StrFormat("int in [%g, %g]", o.min, o.max); break;
      case OptionInfo::Type::kDouble: range = absl::StrFormat("number in [%g, %g]", o.min, o.max); break;
      case OptionInfo::Type::kChoice: {
        range = "one of";
        for (const auto& c : o.choices) absl::StrAppend(&range, " ", c);
        break;
      }
    }
    absl::StrAppend(&s, absl::StrFormat("  --%s=%s  (%s)\n      %s\n", o.name, o.default_value, range, o.doc));
  }
  return s;
}

int RunImprove(const std::vector<std::string>& args) {
  std::vector<std::string> booleans = {"json", "allow-degenerate", "binary", "compress", "help", "quiet"};
  for (const OptionInfo& o : OptionTable())
    if (o.type == OptionInfo::Type::kBool) booleans.push_back(o.name);
  ParsedArgs p = ParseArgs(args, booleans);
  if (p.has("server")) {
    auto it = Registry().find("improve-remote");
    if (it == Registry().end()) {
      std::fprintf(stderr, "tetflow improve: --server needs the client library, which this build lacks\n");
      return kUsage;
    }
    return it->second.run(args);
  }
  if (p.has("help") || p.positional.size() != 2) {
    std::fprintf(p.has("help") ? stdout : stderr,
                 "usage: tetflow improve IN OUT [--json] [--quiet] [--format F] [--out-format F] "
                 "[--binary] [--compress] [--allow-degenerate] [--name=value ...]\n"
                 "  --json: one JSON object per step on stdout (else one line of statistics)\n"
                 "  fidelity vs fairing: --max_interface_distance (in input mean edge lengths) bounds\n"
                 "  how far interfaces may move: lower keeps them tight, higher lets fairing work harder\n%s",
                 p.has("help") ? OptionHelp().c_str() : "");
    return p.has("help") ? kOk : kUsage;
  }
  ImproveOptions options;
  static const std::vector<std::string> kCliFlags = {"json", "allow-degenerate", "binary", "compress",
                                                     "quiet", "format", "out-format"};
  for (const auto& [name, value] : p.flags) {
    if (std::find(kCliFlags.begin(), kCliFlags.end(), name) != kCliFlags.end()) continue;
    const std::string key = absl::StrReplaceAll(name, {{"-", "_"}});
    if (auto s = SetOption(options, key, value.empty() ? "true" : value); !s.ok()) {
      std::fprintf(stderr, "tetflow improve: %s\n", std::string(s.message()).c_str());
      return kBadInput;  // an option refused (unknown name, value out of range): README's 3
    }
  }
  auto mesh = ReadMeshForCli(p.positional[0], p);
  if (!mesh.ok()) return ReportReadError(mesh.status());
  const bool json = p.has("json"), quiet = p.has("quiet");
  std::signal(SIGINT, OnSigint);
  // Each step is printed once, on stdout; a terminal also gets a bar on stderr.
  ProgressBar bar(!quiet);
  ProgressEstimate progress(options);
  auto on_step = [&](const StepReport& r) {
    bar.Clear();
    if (json) {
      std::cout << StepReportToJson(r).dump() << std::endl;
    } else {
      std::cout << StepReportOneLine(r) << std::endl;
    }
    progress.Observe(r.step, r.iteration, r.step_seconds, r.elapsed_seconds, r.counters, r.surface_only);
    bar.Draw(progress.fraction(), progress.remaining_seconds(),
             absl::StrFormat("round %d %s, %.1fs", r.iteration, r.step, r.elapsed_seconds));
  };
  auto result = Improve(*mesh, options, on_step, [] { return g_interrupted.load(); });
  bar.Clear();
  if (!result.ok()) {
    std::fprintf(stderr, "tetflow improve: %s\n", std::string(result.status().message()).c_str());
    if (absl::IsCancelled(result.status())) {
      // Cancelled while untangling: the mesh is the tangled input, not worth writing.
      if (CountInverted(*mesh, 0).inverted > 0) {
        std::fprintf(stderr, "tetflow improve: nothing written\n");
        return kJobCancelled;
      }
      // The mesh is valid (no inverted tet): keep what was done.
      if (auto s = WriteMeshForCli(*mesh, p.positional[1], p); !s.ok()) return ReportWriteError(s);
      std::fprintf(stderr, "tetflow improve: wrote the partly improved mesh to %s\n", p.positional[1].c_str());
      return kJobCancelled;
    }
    return absl::IsInvalidArgument(result.status()) ? kBadInput : kInternal;
  }
  if (auto s = WriteMeshForCli(*mesh, p.positional[1], p); !s.ok()) return ReportWriteError(s);
  if (!quiet)
    std::fprintf(stderr, "tetflow: wrote %s (%zu vertices, %zu tets, %d steps in %d rounds)\n",
                 p.positional[1].c_str(), mesh->points.size(), mesh->tets.size(), result->steps,
                 result->iterations);
  return kOk;
}

}  // namespace

TETFLOW_REGISTER_COMMAND("improve", "improve IN OUT [--json] [--name=value ...]",
                         "improve a segmented mesh locally (the engine's geometric and topological steps)",
                         RunImprove);

}  // namespace tetflow::cli
