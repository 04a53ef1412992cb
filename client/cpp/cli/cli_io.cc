#include "client/cpp/cli/cli_io.h"

#include <cstdio>
#include <cstdlib>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

#include "core/pipeline/options.h"

namespace tetflow::cli {

absl::StatusOr<SegmentedMesh> ReadMeshForCli(const std::string& path, const ParsedArgs& args,
                                             ReadReport* report, bool keep_neighbors,
                                             bool allow_tangled) {
  ReadOptions ro;
  if (args.has("format")) {
    auto f = ParseFormatName(args.get("format"));
    if (!f.ok()) return f.status();
    ro.format = *f;
  }
  ro.validate.allow_degenerate = args.has("allow-degenerate");
  // --untangle (the engine option) lets a tangled mesh through, for the engine to repair.
  ro.validate.allow_tangled = allow_tangled;
  if (args.has("untangle")) {
    ImproveOptions o;
    const std::string v = args.get("untangle");
    ro.validate.allow_tangled |= SetOption(o, "untangle", v.empty() ? "true" : v).ok() && o.untangle;
  }
  ro.keep_neighbors = keep_neighbors && report != nullptr;
  // The decoded-size budget (gzip, VTU zlib/base64): the server's default unless
  // TETFLOW_MAX_DECODED_MB says otherwise.
  if (const char* e = std::getenv("TETFLOW_MAX_DECODED_MB"); e != nullptr && *e != '\0') {
    int64_t mb = 0;
    if (!absl::SimpleAtoi(e, &mb) || mb < 0)
      return absl::InvalidArgumentError(
          absl::StrCat("TETFLOW_MAX_DECODED_MB='", e, "': not a number of MiB (0 = no limit)"));
    ro.max_decoded_bytes = mb << 20;
  }
  ReadReport local;
  auto m = ReadMesh(path, ro, report ? report : &local);
  if (m.ok()) {
    const ReadReport& r = report ? *report : local;
    if (r.reoriented > 0)
      std::fprintf(stderr, "tetflow: %s: %zu tets were negatively oriented and were reordered\n",
                   path.c_str(), r.reoriented);
    for (const auto& line : r.ignored) std::fprintf(stderr, "tetflow: %s: %s\n", path.c_str(), line.c_str());
  }
  return m;
}

absl::Status WriteMeshForCli(const SegmentedMesh& mesh, const std::string& path,
                             const ParsedArgs& args) {
  WriteOptions wo;
  if (args.has("out-format")) {
    auto f = ParseFormatName(args.get("out-format"));
    if (!f.ok()) return f.status();
    wo.format = *f;
  }
  wo.binary = args.has("binary");
  wo.compress = args.has("compress");
  return WriteMesh(mesh, path, wo);
}

namespace {
int Report(const absl::Status& s) {
  std::fprintf(stderr, "tetflow: %s\n", std::string(s.message()).c_str());
  return s.code() == absl::StatusCode::kInvalidArgument ? kBadInput : kIoError;
}
}  // namespace

int ReportReadError(const absl::Status& s) { return Report(s); }
int ReportWriteError(const absl::Status& s) { return Report(s); }

}  // namespace tetflow::cli
