// tetflow-healthcheck: the container's HEALTHCHECK. Calls grpc.health.v1.Health/Check on the
// server and exits 0 when it answers SERVING, 1 otherwise (the exit codes HEALTHCHECK expects).
//
//   tetflow-healthcheck [ADDR] [--service NAME] [--timeout SECONDS]
//   ADDR defaults to 127.0.0.1:50051; the service name defaults to "" (the whole server).
//
// The health service needs no token (proto/tetflow/v1/tetflow.proto), so none is sent.
// grpc.health.v1's two messages are tiny and Debian ships no health.proto, so they are encoded
// by hand and sent through grpc::GenericStub: no generated code, no protobuf library.
//   HealthCheckRequest  { string service = 1; }
//   HealthCheckResponse { ServingStatus status = 1; }  UNKNOWN 0, SERVING 1, NOT_SERVING 2,
//                                                      SERVICE_UNKNOWN 3
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

namespace {

grpc::ByteBuffer EncodeRequest(const std::string& service) {
  std::string bytes;
  if (!service.empty()) {
    bytes.push_back(0x0a);  // field 1, length-delimited
    uint64_t n = service.size();
    while (n >= 0x80) {
      bytes.push_back(static_cast<char>((n & 0x7f) | 0x80));
      n >>= 7;
    }
    bytes.push_back(static_cast<char>(n));
    bytes += service;
  }
  grpc::Slice slice(bytes);
  return grpc::ByteBuffer(&slice, 1);
}

// Returns the status field (0 when absent), or -1 if the bytes are not a HealthCheckResponse.
int DecodeStatus(const grpc::ByteBuffer& buffer) {
  std::vector<grpc::Slice> slices;
  if (!buffer.Dump(&slices).ok()) return -1;
  std::string bytes;
  for (const auto& s : slices) bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  int status = 0;
  size_t i = 0;
  auto varint = [&](uint64_t* v) {
    *v = 0;
    for (int shift = 0; i < bytes.size() && shift < 64; shift += 7) {
      uint8_t b = static_cast<uint8_t>(bytes[i++]);
      *v |= static_cast<uint64_t>(b & 0x7f) << shift;
      if (!(b & 0x80)) return true;
    }
    return false;
  };
  while (i < bytes.size()) {
    uint64_t key, v;
    if (!varint(&key)) return -1;
    switch (key & 7) {
      case 0:
        if (!varint(&v)) return -1;
        if ((key >> 3) == 1) status = static_cast<int>(v);
        break;
      case 1: i += 8; break;
      case 2:
        if (!varint(&v)) return -1;
        i += v;
        break;
      case 5: i += 4; break;
      default: return -1;
    }
    if (i > bytes.size()) return -1;
  }
  return status;
}

const char* StatusName(int s) {
  switch (s) {
    case 0: return "UNKNOWN";
    case 1: return "SERVING";
    case 2: return "NOT_SERVING";
    case 3: return "SERVICE_UNKNOWN";
    default: return "?";
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string addr = "127.0.0.1:50051", service;
  double timeout = 3.0;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--service" && i + 1 < argc) {
      service = argv[++i];
    } else if (a == "--timeout" && i + 1 < argc) {
      timeout = std::atof(argv[++i]);
    } else if (a == "-h" || a == "--help") {
      std::printf("usage: tetflow-healthcheck [ADDR] [--service NAME] [--timeout SECONDS]\n");
      return 0;
    } else if (!a.empty() && a[0] != '-') {
      addr = a;
    } else {
      std::fprintf(stderr, "tetflow-healthcheck: unknown argument %s\n", a.c_str());
      return 2;
    }
  }
  auto channel = grpc::CreateChannel(addr, grpc::InsecureChannelCredentials());
  grpc::GenericStub stub(channel);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() +
                   std::chrono::milliseconds(static_cast<int64_t>(timeout * 1000)));
  grpc::CompletionQueue cq;
  auto call = stub.PrepareUnaryCall(&ctx, "/grpc.health.v1.Health/Check", EncodeRequest(service),
                                    &cq);
  call->StartCall();
  grpc::ByteBuffer reply;
  grpc::Status status;
  call->Finish(&reply, &status, reinterpret_cast<void*>(1));
  void* tag;
  bool ok;
  if (!cq.Next(&tag, &ok) || !ok) {
    std::printf("tetflow-healthcheck: %s: no reply\n", addr.c_str());
    return 1;
  }
  if (!status.ok()) {
    std::printf("tetflow-healthcheck: %s: %s (code %d)\n", addr.c_str(),
                status.error_message().c_str(), static_cast<int>(status.error_code()));
    return 1;
  }
  int s = DecodeStatus(reply);
  std::printf("tetflow-healthcheck: %s%s%s: %s\n", addr.c_str(), service.empty() ? "" : " ",
              service.c_str(), StatusName(s));
  return s == 1 ? 0 : 1;
}
