#include "server/http_server.h"

#include <httplib.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "server/http_assets.h"
#include "server/job_access.h"
#include <google/protobuf/util/json_util.h>

namespace tetflow::server {
namespace {

std::string ToJson(const google::protobuf::Message& m) {
  google::protobuf::util::JsonPrintOptions o;
  o.always_print_primitive_fields = true;  // progress 0, empty names: the page needs every field
  o.preserve_proto_field_names = true;
  std::string out;
  if (!google::protobuf::util::MessageToJsonString(m, &out, o).ok()) return "{}";
  return out;
}

std::string JsonString(const std::string& s) {
  std::string out = "\"";
  for (unsigned char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += char(c);
    } else if (c < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      out += buf;
    } else {
      out += char(c);
    }
  }
  return out + "\"";
}

int HttpStatus(const absl::Status& s) {
  switch (s.code()) {
    case absl::StatusCode::kOk: return 200;
    case absl::StatusCode::kInvalidArgument:
    case absl::StatusCode::kOutOfRange: return 400;
    case absl::StatusCode::kUnauthenticated: return 401;
    case absl::StatusCode::kPermissionDenied: return 403;
    case absl::StatusCode::kNotFound: return 404;
    case absl::StatusCode::kFailedPrecondition:
    case absl::StatusCode::kAlreadyExists:
    case absl::StatusCode::kAborted: return 409;
    case absl::StatusCode::kResourceExhausted: return 429;
    case absl::StatusCode::kUnavailable: return 503;
    case absl::StatusCode::kDeadlineExceeded: return 504;
    default: return 500;
  }
}

void Error(httplib::Response& res, const absl::Status& s) {
  res.status = HttpStatus(s);
  if (s.code() == absl::StatusCode::kUnauthenticated) res.set_header("WWW-Authenticate", "Bearer");
  res.set_content(absl::StrCat("{\"error\":{\"code\":", JsonString(absl::StatusCodeToString(s.code())),
                               ",\"message\":", JsonString(std::string(s.message())), "}}"),
                  "application/json");
}

void Json(httplib::Response& res, std::string body) { res.set_content(std::move(body), "application/json"); }

// A non-negative integer query parameter (or `fallback` when absent).
absl::StatusOr<int64_t> IntParam(const httplib::Request& req, const char* name, int64_t fallback) {
  if (!req.has_param(name)) return fallback;
  int64_t v = 0;
  const std::string text = req.get_param_value(name);
  if (!absl::SimpleAtoi(text, &v) || v < 0)
    return absl::InvalidArgumentError(absl::StrCat("query parameter '", name, "': '", text,
                                                   "' is not a non-negative integer"));
  return v;
}

bool BoolParam(const httplib::Request& req, const char* name) {
  const std::string v = req.get_param_value(name);
  return v == "1" || v == "true" || v == "yes";
}

// One Server-Sent Event: `id` is the job's event sequence, `event` its kind.
std::string SseEvent(const v1::JobEvent& e) {
  return absl::StrCat("id: ", e.sequence(), "\nevent: ", e.has_step() ? "step" : "state", "\ndata: ", ToJson(e),
                      "\n\n");
}

}  // namespace

absl::StatusOr<std::unique_ptr<HttpFrontend>> HttpFrontend::Start(const HttpOptions& options, JobManager* jobs,
                                                                  const TokenAuth* auth, Metrics* metrics,
                                                                  v1::ServerInfo info) {
  const size_t colon = options.listen.rfind(':');
  int port = -1;
  if (colon == std::string::npos || !absl::SimpleAtoi(options.listen.substr(colon + 1), &port) || port < 0 ||
      port > 65535)
    return absl::InvalidArgumentError(absl::StrCat("--http '", options.listen, "': expected HOST:PORT"));
  std::string host = options.listen.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
  if (host.empty()) host = "0.0.0.0";

  std::unique_ptr<HttpFrontend> f(new HttpFrontend());
  f->jobs_ = jobs;
  f->auth_ = auth;
  f->metrics_ = metrics;
  f->info_ = std::move(info);
  if (!options.tls_cert_file.empty() && !options.tls_key_file.empty()) {
    auto ssl = std::make_unique<httplib::SSLServer>(options.tls_cert_file.c_str(), options.tls_key_file.c_str());
    if (!ssl->is_valid())
      return absl::InvalidArgumentError(absl::StrCat("--http: cannot use the TLS certificate ", options.tls_cert_file,
                                                     " with key ", options.tls_key_file));
    f->http_ = std::move(ssl);
    f->tls_ = true;
  } else {
    f->http_ = std::make_unique<httplib::Server>();
  }
  const int threads = std::max(4, options.threads);
  f->http_->new_task_queue = [threads] { return new httplib::ThreadPool(size_t(threads)); };
  f->Routes();
  f->port_ = port == 0 ? f->http_->bind_to_any_port(host) : (f->http_->bind_to_port(host, port) ? port : -1);
  if (f->port_ <= 0) return absl::UnavailableError(absl::StrCat("--http: cannot listen on ", options.listen));
  f->thread_ = std::thread([p = f.get()] { p->http_->listen_after_bind(); });
  // Running before Start() returns, so that an early Stop() cannot miss it (stop() is a no-op
  // on a server that is not running yet).
  for (int i = 0; i < 5000 && !f->http_->is_running(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  return f;
}

HttpFrontend::~HttpFrontend() { Stop(); }

void HttpFrontend::Stop() {
  stopping_ = true;
  if (http_) http_->stop();
  if (thread_.joinable()) thread_.join();
}

void HttpFrontend::Routes() {
  httplib::Server& s = *http_;
  // Every handler: authenticated tenant (or the 401 answer), then the route's work; each request
  // is counted by its route pattern.
  using Body = std::function<void(const std::string& owner, const httplib::Request&, httplib::Response&)>;
  auto route = [this](const char* name, bool needs_auth, Body body) {
    return [this, name, needs_auth, body](const httplib::Request& req, httplib::Response& res) {
      std::string owner;
      if (needs_auth) {
        const bool has = req.has_header("Authorization");
        const std::string header = req.get_header_value("Authorization");
        const absl::string_view view(header);
        auto o = auth_->AuthenticateHeader(has ? &view : nullptr);
        if (!o.ok()) {
          Error(res, o.status());
          metrics_->OnHttpRequest(name, res.status, int64_t(req.body.size()), int64_t(res.body.size()));
          return;
        }
        owner = *o;
      }
      body(owner, req, res);
      metrics_->OnHttpRequest(name, res.status < 0 ? 200 : res.status, int64_t(req.body.size()),
                              int64_t(res.body.size()));
    };
  };

  // The page: its files need no token (the page asks for one and sends it with every call).
  auto asset = [](const char* file, const char* type) {
    return [file, type](const std::string&, const httplib::Request&, httplib::Response& res) {
      const std::string_view a = HttpAsset(file);
      res.set_content(std::string(a), type);
      res.set_header("Cache-Control", "no-cache");
    };
  };
  s.Get("/", route("/", false, asset("index.html", "text/html; charset=utf-8")));
  s.Get("/page.js", route("/page.js", false, asset("page.js", "application/javascript; charset=utf-8")));
  s.Get("/page.css", route("/page.css", false, asset("page.css", "text/css; charset=utf-8")));

  s.Get("/api/info", route("/api/info", true, [this](const std::string&, const httplib::Request&,
                                                     httplib::Response& res) { Json(res, ToJson(info_)); }));

  s.Get("/api/jobs", route("/api/jobs", true, [this](const std::string& owner, const httplib::Request& req,
                                                     httplib::Response& res) {
          std::vector<v1::JobState> states;
          if (req.has_param("state")) {
            for (absl::string_view name : absl::StrSplit(req.get_param_value("state"), ',', absl::SkipEmpty())) {
              v1::JobState st;
              if (!v1::JobState_Parse(std::string(name), &st) || st == v1::JOB_STATE_UNSPECIFIED)
                return Error(res, absl::InvalidArgumentError(absl::StrCat("state: unknown job state '", name, "'")));
              states.push_back(st);
            }
          }
          auto size = IntParam(req, "page_size", 200);
          if (!size.ok()) return Error(res, size.status());
          auto page = jobs_->store()->ListJobs(owner, states, req.get_param_value("page_token"),
                                               int(std::clamp<int64_t>(*size, 1, 1000)));
          if (!page.ok()) return Error(res, page.status());
          v1::ListJobsResponse r;
          for (StoredJob& j : page->jobs) *r.add_jobs() = std::move(j.job);
          r.set_next_page_token(page->next_page_token);
          Json(res, ToJson(r));
        }));

  s.Get(R"(/api/jobs/([^/]+))", route("/api/jobs/:id", true, [this](const std::string& owner,
                                                                    const httplib::Request& req,
                                                                    httplib::Response& res) {
          auto j = VisibleJob(*jobs_->store(), owner, req.matches[1]);
          if (!j.ok()) return Error(res, j.status());
          Json(res, ToJson(j->job));
        }));

  s.Post(R"(/api/jobs/([^/]+)/cancel)", route("/api/jobs/:id/cancel", true, [this](const std::string& owner,
                                                                                  const httplib::Request& req,
                                                                                  httplib::Response& res) {
           auto j = VisibleJob(*jobs_->store(), owner, req.matches[1]);
           if (!j.ok()) return Error(res, j.status());
           auto c = jobs_->Cancel(j->job.job_id());
           if (!c.ok()) return Error(res, c.status());
           Json(res, ToJson(c->job));
         }));

  s.Get(R"(/api/jobs/([^/]+)/events)", route("/api/jobs/:id/events", true, [this](const std::string& owner,
                                                                                 const httplib::Request& req,
                                                                                 httplib::Response& res) {
          auto j = VisibleJob(*jobs_->store(), owner, req.matches[1]);
          if (!j.ok()) return Error(res, j.status());
          auto after = IntParam(req, "after", 0);
          if (!after.ok()) return Error(res, after.status());
          auto limit = IntParam(req, "limit", 10000);
          if (!limit.ok()) return Error(res, limit.status());
          auto events = jobs_->store()->ReadEvents(j->job.job_id(), *after, int(std::clamp<int64_t>(*limit, 1, 10000)));
          if (!events.ok()) return Error(res, events.status());
          std::string body = "{\"events\":[";
          for (size_t i = 0; i < events->size(); ++i) absl::StrAppend(&body, i ? "," : "", ToJson((*events)[i]));
          Json(res, body + "]}");
        }));

  s.Get(R"(/api/jobs/([^/]+)/stream)", route("/api/jobs/:id/stream", true, [this](const std::string& owner,
                                                                                 const httplib::Request& req,
                                                                                 httplib::Response& res) {
          auto j = VisibleJob(*jobs_->store(), owner, req.matches[1]);
          if (!j.ok()) return Error(res, j.status());
          // Resume after the last event the client saw: the header a reconnecting EventSource
          // sends, else ?after=.
          int64_t after = 0;
          if (req.has_header("Last-Event-ID")) {
            if (!absl::SimpleAtoi(req.get_header_value("Last-Event-ID"), &after) || after < 0)
              return Error(res, absl::InvalidArgumentError(absl::StrCat(
                                    "Last-Event-ID: '", req.get_header_value("Last-Event-ID"),
                                    "' is not an event sequence")));
          } else {
            auto a = IntParam(req, "after", 0);
            if (!a.ok()) return Error(res, a.status());
            after = *a;
          }
          if (IsTerminal(j->job.state()) && after >= j->job.last_sequence()) {
            res.status = 204;  // nothing will follow: tells an EventSource not to reconnect
            return;
          }
          res.set_header("Cache-Control", "no-cache");
          res.set_header("X-Accel-Buffering", "no");
          const std::string id = j->job.job_id();
          res.set_chunked_content_provider(
              "text/event-stream", [this, id, after](size_t, httplib::DataSink& sink) {
                auto write = [&](const std::string& text) {
                  if (!sink.write(text.data(), text.size())) return false;
                  metrics_->OnHttpBytesSent(int64_t(text.size()));
                  return true;
                };
                write("retry: 1000\n\n");
                int idle = 0;
                absl::Status s = FollowJobEvents(
                    *jobs_, id, after, [&](const v1::JobEvent& e) { return write(SseEvent(e)); },
                    [&]() -> absl::Status {
                      if (stopping_) return absl::UnavailableError("server shutting down");
                      if (!sink.is_writable()) return absl::CancelledError("watcher went away");
                      if (++idle % 60 == 0 && !write(": waiting\n\n"))  // every 15 s: keeps proxies from closing
                        return absl::CancelledError("watcher went away");
                      return absl::OkStatus();
                    });
                if (!s.ok() && !absl::IsCancelled(s))
                  write(absl::StrCat("event: error\ndata: {\"code\":", JsonString(absl::StatusCodeToString(s.code())),
                                     ",\"message\":", JsonString(std::string(s.message())), "}\n\n"));
                sink.done();
                return true;
              });
        }));

  s.Get(R"(/api/jobs/([^/]+)/result)", route("/api/jobs/:id/result", true, [this](const std::string& owner,
                                                                                 const httplib::Request& req,
                                                                                 httplib::Response& res) {
          auto j = VisibleJob(*jobs_->store(), owner, req.matches[1]);
          if (!j.ok()) return Error(res, j.status());
          const bool gzip = BoolParam(req, "gzip");
          auto file = ReadResultFile(*jobs_->store(), *j, req.get_param_value("format"), BoolParam(req, "binary"), gzip);
          if (!file.ok()) return Error(res, file.status());
          std::string name = j->job.job_id();
          if (!j->job.name().empty()) {
            name = j->job.name();
            const size_t dot = name.find('.');
            if (dot != std::string::npos && dot > 0) name = name.substr(0, dot);
            for (char& c : name)
              if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_')) c = '_';
            name += "-improved";
          }
          // The file's extension: Gmsh 2.2 and 4.1 are both .msh.
          const std::string ext = file->format.rfind("msh", 0) == 0 ? "msh" : file->format;
          absl::StrAppend(&name, ".", ext, gzip ? ".gz" : "");
          res.set_header("Content-Disposition", absl::StrCat("attachment; filename=\"", name, "\""));
          res.set_content(std::move(file->bytes), "application/octet-stream");
        }));

  s.Get("/metrics", route("/metrics", true, [this](const std::string&, const httplib::Request&,
                                                   httplib::Response& res) {
          res.set_content(metrics_->Scrape(*jobs_), "text/plain; version=0.0.4; charset=utf-8");
        }));
}

}  // namespace tetflow::server
