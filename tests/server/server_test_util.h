// Helpers for the server tests: meshes to and from the wire, thin calls over the stub, store
// records (tetflow-server as a child process: support/server_process.h).
#pragma once

#include <sys/types.h>

#include <map>
#include <memory>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "core/mesh/segmented_mesh.h"
#include "server/job_store.h"
#include "support/server_process.h"
#include "tetflow/v1/tetflow.grpc.pb.h"

namespace tetflow::testing {

std::unique_ptr<v1::Tetflow::Stub> Connect(const std::string& address);
// A context with `authorization: Bearer TOKEN` when token is non-empty, and a deadline.
std::unique_ptr<grpc::ClientContext> Ctx(const std::string& token = "", int timeout_s = 60);

struct SubmitArgs {
  std::map<std::string, std::string> options;
  std::string request_id;
  std::string token;
  size_t chunk_bytes = 64 << 10;  // small, so the tests exercise several chunks
};
// Streams `mesh` as arrays; returns the gRPC status and the job.
grpc::Status SubmitMesh(v1::Tetflow::Stub& stub, const SegmentedMesh& mesh, const SubmitArgs& args,
                        v1::Job* job);
// Streams raw file bytes in `format`.
grpc::Status SubmitFile(v1::Tetflow::Stub& stub, const std::string& bytes, const std::string& file_name,
                        const std::string& format, const SubmitArgs& args, v1::Job* job);
// Watches until the stream ends; returns its status and appends the events.
grpc::Status WatchAll(v1::Tetflow::Stub& stub, const std::string& job_id, int64_t after,
                      std::vector<v1::JobEvent>* events, const std::string& token = "",
                      int max_events = -1);
// Fetches the result as arrays.
grpc::Status FetchMesh(v1::Tetflow::Stub& stub, const std::string& job_id, SegmentedMesh* mesh,
                       v1::ResultHeader* header, const std::string& token = "");
// Polls GetJob until the job is terminal or `timeout_s` passes.
v1::Job WaitTerminal(v1::Tetflow::Stub& stub, const std::string& job_id, double timeout_s,
                     const std::string& token = "");

// Exact equality of points, tets and labels.
bool SameMesh(const SegmentedMesh& a, const SegmentedMesh& b, std::string* why);
// GetJob over the stub (the job as it is; `status` gets the call's status when given).
v1::Job GetJob(v1::Tetflow::Stub& stub, const std::string& job_id, grpc::Status* status = nullptr);
// Two labels in slabs of a CubeGrid: x < 2 and the rest.
int TwoLabels(int i, int j, int k);

// A store record as the stores' tests write it: QUEUED, owned by `owner`, one option.
server::StoredJob MakeJob(const std::string& id, const std::string& owner = "", const std::string& req = "");
// A record as the job manager's tests submit it: the id and request id alone.
server::StoredJob NewJob(const std::string& id, const std::string& req = "");
// A step event of `id` with sequence `seq`.
v1::JobEvent StepEvent(const std::string& id, int64_t seq, const std::string& step);

}  // namespace tetflow::testing
