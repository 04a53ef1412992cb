// Shared pieces of the remote verbs (see remote_common.h). Named cmd_remote_* so that it is
// compiled only with the client library, like the verbs.
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>

#include "absl/strings/str_split.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/strip.h"
#include "client/cpp/cli/progress_bar.h"
#include "client/cpp/cli/remote_common.h"
#include "core/quality/stats.h"

namespace tetflow::cli {

std::vector<std::string> RemoteBooleanFlags(std::vector<std::string> more) {
  more.insert(more.end(), {"tls", "help", "json"});
  return more;
}

const std::set<std::string>& ConnectionFlags() {
  static const std::set<std::string> f = {"server", "token-file", "tls", "tls-ca", "deadline",
                                          "retry-seconds", "help", "json", "set"};
  return f;
}

const char* ConnectionUsage() {
  return "  --server ADDR      server host:port (or env TETFLOW_SERVER)\n"
         "  --token-file F     file holding the bearer token (or env TETFLOW_TOKEN)\n"
         "  --tls              TLS with the system roots; --tls-ca F: trust the CA in F (PEM)\n"
         "  --deadline S       seconds per call (60); --retry-seconds S: retry budget (30)\n";
}

namespace {
absl::StatusOr<std::string> ReadWholeFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot read"));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

bool ParseSeconds(const std::string& text, double* out) {
  char* end = nullptr;
  *out = std::strtod(text.c_str(), &end);
  return end != text.c_str() && *end == '\0' && *out >= 0;
}
}  // namespace

std::unique_ptr<client::Client> ConnectFromArgs(const ParsedArgs& p, const std::string& verb,
                                                int* exit_code) {
  client::ConnectOptions o;
  o.address = p.get("server");
  if (o.address.empty() && std::getenv("TETFLOW_SERVER")) o.address = std::getenv("TETFLOW_SERVER");
  if (o.address.empty()) {
    std::fprintf(stderr, "tetflow %s: no server: give --server HOST:PORT (or set TETFLOW_SERVER)\n",
                 verb.c_str());
    *exit_code = kUsage;
    return nullptr;
  }
  if (p.has("token-file")) {
    auto t = ReadWholeFile(p.get("token-file"));
    if (!t.ok()) {
      std::fprintf(stderr, "tetflow %s: --token-file %s\n", verb.c_str(),
                   std::string(t.status().message()).c_str());
      *exit_code = kIoError;
      return nullptr;
    }
    // The server's token file has lines "TOKEN [TENANT]": take the first word of the first
    // line that is not blank or a comment, so one file serves both.
    o.token.clear();
    for (absl::string_view line : absl::StrSplit(*t, '\n')) {
      line = absl::StripAsciiWhitespace(line);
      if (line.empty() || line[0] == '#') continue;
      o.token = std::string(line.substr(0, line.find_first_of(" \t")));
      break;
    }
  } else if (const char* env = std::getenv("TETFLOW_TOKEN")) {
    o.token = std::string(absl::StripAsciiWhitespace(env));
  }
  o.tls = p.has("tls");
  if (p.has("tls-ca")) {
    auto pem = ReadWholeFile(p.get("tls-ca"));
    if (!pem.ok()) {
      std::fprintf(stderr, "tetflow %s: --tls-ca %s\n", verb.c_str(),
                   std::string(pem.status().message()).c_str());
      *exit_code = kIoError;
      return nullptr;
    }
    o.tls_ca_pem = *pem;
    o.tls = true;
  }
  for (const char* name : {"deadline", "retry-seconds"}) {
    if (!p.has(name)) continue;
    double v = 0;
    if (!ParseSeconds(p.get(name), &v)) {
      std::fprintf(stderr, "tetflow %s: --%s needs a number of seconds, not '%s'\n", verb.c_str(),
                   name, p.get(name).c_str());
      *exit_code = kUsage;
      return nullptr;
    }
    (std::string(name) == "deadline" ? o.deadline_seconds : o.retry_seconds) = v;
  }
  auto c = client::Client::Connect(o);
  if (!c.ok()) {
    *exit_code = ReportError(verb, c.status());
    return nullptr;
  }
  return std::move(*c);
}

absl::StatusOr<std::map<std::string, std::string>> EngineOptionsFromArgs(
    const ParsedArgs& p, const std::set<std::string>& known) {
  std::map<std::string, std::string> out;
  for (const auto& [k, v] : p.flags) {
    if (k == "set") {
      const size_t eq = v.find('=');
      if (eq == std::string::npos || eq == 0)
        return absl::InvalidArgumentError(absl::StrCat("--set needs NAME=VALUE, not '", v, "'"));
      out[absl::StrReplaceAll(v.substr(0, eq), {{"-", "_"}})] = v.substr(eq + 1);
      continue;
    }
    if (known.count(k) || ConnectionFlags().count(k)) continue;
    out[absl::StrReplaceAll(k, {{"-", "_"}})] = v;  // the server validates names and values
  }
  return out;
}

int ReportError(const std::string& verb, const absl::Status& s) {
  int code = kServerError;
  const char* who = "server";
  switch (s.code()) {
    case absl::StatusCode::kInvalidArgument:
    case absl::StatusCode::kNotFound:
    case absl::StatusCode::kFailedPrecondition:
    case absl::StatusCode::kOutOfRange:
    case absl::StatusCode::kAlreadyExists:
      code = kBadInput;
      break;
    case absl::StatusCode::kUnavailable:
      who = "server unreachable";
      break;
    default:
      break;
  }
  std::fprintf(stderr, "tetflow %s: %s: %s: %s\n", verb.c_str(), who,
               absl::StatusCodeToString(s.code()).c_str(), std::string(s.message()).c_str());
  return code;
}

int ExitCodeForJob(const std::string& verb, const v1::Job& job) {
  switch (job.state()) {
    case v1::SUCCEEDED:
      return kOk;
    case v1::FAILED:
      std::fprintf(stderr, "tetflow %s: job %s failed: %s\n", verb.c_str(), job.job_id().c_str(),
                   job.error().message().c_str());
      return kJobFailed;
    case v1::CANCELLED:
      std::fprintf(stderr, "tetflow %s: job %s was cancelled%s%s\n", verb.c_str(),
                   job.job_id().c_str(), job.error().message().empty() ? "" : ": ",
                   job.error().message().c_str());
      return kJobCancelled;
    default:
      std::fprintf(stderr, "tetflow %s: job %s is %s\n", verb.c_str(), job.job_id().c_str(),
                   client::StateName(job.state()).c_str());
      return kServerError;
  }
}

std::string StepLine(const v1::StepEvent& st) { return StepReportOneLine(client::StepFromProto(st)); }

nlohmann::json StepToJson(const v1::StepEvent& st) {
  nlohmann::json j = StepReportToJson(client::StepFromProto(st));
  for (const char* k : {"surface_only", "triangle_q_min",
                        "triangle_q_avg", "triangle_angle_min", "triangle_angle_max"})
    j.erase(k);
  return j;
}

namespace {
std::string TimeText(const google::protobuf::Timestamp& t) {
  if (t.seconds() == 0 && t.nanos() == 0) return "";
  const time_t secs = time_t(t.seconds());
  struct tm tm;
  gmtime_r(&secs, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}
}  // namespace

nlohmann::json EventToJson(const v1::JobEvent& e) {
  nlohmann::json j;
  j["job_id"] = e.job_id();
  j["sequence"] = e.sequence();
  j["time"] = TimeText(e.time());
  if (e.has_state_change()) {
    j["type"] = "state";
    j["state"] = client::StateName(e.state_change().state());
    j["reason"] = e.state_change().reason();
    if (!e.state_change().error().message().empty()) j["error"] = e.state_change().error().message();
  } else {
    const auto& st = e.step();
    j["type"] = "step";
    j["step"] = st.step();
    j["iteration"] = st.iteration();
    j["elapsed_seconds"] = st.elapsed_seconds();
    j["step_seconds"] = st.step_seconds();
    j["max_volume_drift"] = st.max_volume_drift();
    j["max_displacement"] = st.max_displacement();
    j["max_interface_distance_over_h"] = st.max_interface_distance();
    j["progress"] = st.progress();
    j["remaining_seconds"] = st.remaining_seconds();
    nlohmann::json counters = nlohmann::json::object();
    for (const auto& [k, v] : st.counters()) counters[k] = v;
    j["counters"] = counters;
    j["stats"] = StatsToJson(client::StatsFromProto(st.stats()), false);
  }
  return j;
}

nlohmann::json JobToJson(const v1::Job& job) {
  nlohmann::json j;
  j["job_id"] = job.job_id();
  j["state"] = client::StateName(job.state());
  j["name"] = job.name();
  j["request_id"] = job.request_id();
  nlohmann::json opts = nlohmann::json::object();
  for (const auto& [k, v] : job.options()) opts[k] = v;
  j["options"] = opts;
  j["create_time"] = TimeText(job.create_time());
  j["start_time"] = TimeText(job.start_time());
  j["end_time"] = TimeText(job.end_time());
  if (!job.error().message().empty() || job.error().code() != 0) {
    j["error"] = {{"code", job.error().code()}, {"message", job.error().message()}};
  }
  j["input_vertices"] = job.input_vertices();
  j["input_tets"] = job.input_tets();
  j["last_sequence"] = job.last_sequence();
  j["attempts"] = job.attempts();
  j["current_step"] = job.current_step();
  j["current_iteration"] = job.current_iteration();
  j["input_format"] = job.input_format();
  j["progress"] = job.progress();
  j["remaining_seconds"] = job.remaining_seconds();
  if (job.has_initial_stats())
    j["initial_stats"] = StatsToJson(client::StatsFromProto(job.initial_stats()), false);
  if (job.has_final_stats())
    j["final_stats"] = StatsToJson(client::StatsFromProto(job.final_stats()), false);
  return j;
}

std::string JobLine(const v1::Job& j) {
  std::string quality;
  if (j.has_final_stats() && j.has_initial_stats()) {
    quality = absl::StrFormat("Qmin %.4f -> %.4f", j.initial_stats().q_min(), j.final_stats().q_min());
  } else if (j.has_initial_stats()) {
    quality = absl::StrFormat("Qmin %.4f", j.initial_stats().q_min());
  }
  std::string where = j.state() == v1::RUNNING
                          ? absl::StrFormat("%s it %d", j.current_step(), j.current_iteration())
                          : "";
  return absl::StrFormat("%-34s %-10s %-24s %-20s %-26s %s", j.job_id(),
                         client::StateName(j.state()), j.name(), TimeText(j.create_time()), where,
                         quality);
}

absl::StatusOr<v1::Job> WatchAndPrint(client::Client& c, const std::string& job_id, bool json,
                                      int64_t after_sequence, WatchStyle style, bool quiet,
                                      int* steps, int* rounds) {
  // Each event is printed once, on stdout; a terminal also gets a bar on stderr (the job's
  // progress and remaining time as the server estimates them).
  ProgressBar bar(!quiet && !(json && style == WatchStyle::kWatch));
  int nsteps = 0, nrounds = 0;
  auto r = c.Wait(
      job_id,
      [&](const v1::JobEvent& e) {
        bar.Clear();
        if (e.has_step()) {
          ++nsteps;
          nrounds = std::max(nrounds, e.step().iteration());
        }
        if (style == WatchStyle::kWatch) {
          if (json) {
            std::cout << EventToJson(e).dump() << std::endl;
          } else if (e.has_step()) {
            std::cout << StepLine(e.step()) << std::endl;
          } else {
            std::cout << "# " << client::StateName(e.state_change().state())
                      << (e.state_change().reason().empty() ? "" : ": ")
                      << e.state_change().reason() << std::endl;
          }
        } else if (e.has_step()) {
          std::cout << (json ? StepToJson(e.step()).dump() : StepLine(e.step())) << std::endl;
        }
        if (e.has_step())
          bar.Draw(e.step().progress(), e.step().remaining_seconds(),
                   absl::StrFormat("%s it %d Qmin %.3f", e.step().step(), e.step().iteration(),
                                   e.step().stats().q_min()));
        return true;
      },
      after_sequence);
  bar.Clear();
  if (steps) *steps = nsteps;
  if (rounds) *rounds = nrounds;
  return r;
}

absl::StatusOr<ParsedArgs> ReparseWithServerBooleans(client::Client& c,
                                                     const std::vector<std::string>& args,
                                                     std::vector<std::string> booleans) {
  auto opts = c.DescribeOptions();
  if (!opts.ok()) return opts.status();
  for (const auto& o : opts->options()) {
    if (o.type() != v1::OptionDescription::BOOL) continue;
    booleans.push_back(o.name());
    booleans.push_back(absl::StrReplaceAll(o.name(), {{"_", "-"}}));
  }
  return ParseArgs(args, RemoteBooleanFlags(booleans));
}

}  // namespace tetflow::cli
