// libFuzzer target: the server's submit assembler (MeshAssembler) fed a stream of
// SubmitJobRequest messages: the input is a sequence of [1-byte length class][message bytes],
// the first one the header. Arrays or file bytes, checked and parsed as the server does.
#include <string>

#include "server/mesh_convert.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view in(reinterpret_cast<const char*>(data), size);
  size_t at = 0;
  auto next = [&](std::string* out) {
    if (at + 2 > in.size()) return false;
    const size_t n = (static_cast<uint8_t>(in[at]) << 8) | static_cast<uint8_t>(in[at + 1]);
    at += 2;
    *out = std::string(in.substr(at, n));
    at = std::min(in.size(), at + n);
    return true;
  };
  std::string bytes;
  if (!next(&bytes)) return 0;
  tetflow::v1::SubmitJobRequest first;
  if (!first.ParseFromString(bytes) || !first.has_header()) return 0;
  tetflow::server::MeshAssembler a(int64_t{16} << 20, int64_t{64} << 20);
  while (next(&bytes)) {
    tetflow::v1::SubmitJobRequest msg;
    if (!msg.ParseFromString(bytes)) return 0;
    if (!msg.has_chunk()) return 0;
    if (!a.Add(msg.chunk()).ok()) return 0;
  }
  std::string format;
  auto m = a.Finish(first.header(), &format);
  if (m.ok() && m->labels.size() != m->tets.size()) __builtin_trap();
  return 0;
}
