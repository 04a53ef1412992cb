// The parts of the client that read or write mesh files (core/io).
#include <cstdio>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "client/cpp/lib/tetflow_client.h"

namespace tetflow::client {

absl::StatusOr<v1::Job> Client::SubmitFile(const std::string& path, const SubmitOptions& options) {
  MeshFormat f = MeshFormat::kAuto;
  if (!options.format.empty()) {
    auto parsed = ParseFormatName(options.format);
    if (!parsed.ok()) return parsed.status();
    f = *parsed;
  } else {
    f = FormatFromPath(path);
  }
  SubmitOptions o = options;
  // The file's own name tells the server its format (and names it in errors); `name` is only
  // the job's label, the file name when not given.
  const size_t slash = path.find_last_of('/');
  const std::string file_name = slash == std::string::npos ? path : path.substr(slash + 1);
  if (o.name.empty()) o.name = file_name;
  if (f == MeshFormat::kTetgen || options.read_locally) {
    ReadOptions ro;
    ro.format = f;
    // A tangled mesh is sent only when the job asks for untangling (the server checks again).
    if (auto it = options.engine_options.find("untangle"); it != options.engine_options.end())
      ro.validate.allow_tangled = it->second == "true" || it->second == "1" || it->second == "yes" ||
                                  it->second == "on";
    auto mesh = ReadMesh(path, ro);
    if (!mesh.ok()) return mesh.status();
    return Submit(*mesh, o);
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  in.seekg(0, std::ios::end);
  const int64_t size = int64_t(in.tellg());
  v1::SubmitHeader h;
  for (const auto& [k, v] : o.engine_options) (*h.mutable_options())[k] = v;
  h.set_name(o.name);
  h.set_encoding(v1::MESH_ENCODING_FILE);
  h.set_format(options.format);
  h.set_file_name(file_name);
  h.set_expected_bytes(size);
  h.set_request_id(o.request_id.empty() ? NewRequestId() : o.request_id);
  std::string buf(options_.chunk_bytes, '\0');
  return SubmitStream(
      h,
      [&](v1::MeshChunk& c) {
        in.read(buf.data(), std::streamsize(buf.size()));
        const std::streamsize n = in.gcount();
        if (n <= 0) return false;
        c.set_file_data(buf.data(), size_t(n));
        return true;
      },
      [&] {
        in.clear();
        in.seekg(0);
      });
}

absl::Status Client::FetchResultToFile(const std::string& job_id, const std::string& path,
                                       const WriteOptions& options) {
  MeshFormat f = options.format == MeshFormat::kAuto ? FormatFromPath(path) : options.format;
  if (f == MeshFormat::kAuto) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot tell the format from the name (give a format)"));
  }
  const bool gz = options.gzip || (path.size() > 3 && path.compare(path.size() - 3, 3, ".gz") == 0);
  if (f == MeshFormat::kTetgen || options.compress) {
    // Formats the server cannot send as one stream of bytes: fetch arrays, write here.
    auto fetched = FetchResult(job_id);
    if (!fetched.ok()) return fetched.status();
    WriteOptions wo = options;
    wo.format = f;
    return WriteMesh(fetched->mesh, path, wo);
  }
  auto bytes = FetchResultBytes(job_id, FormatName(f), options.binary, gz);
  if (!bytes.ok()) return bytes.status();
  const std::string tmp = path + ".part";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return absl::PermissionDeniedError(absl::StrCat(path, ": cannot write"));
    out.write(bytes->data(), std::streamsize(bytes->size()));
    out.close();
    if (!out) {
      std::remove(tmp.c_str());
      return absl::DataLossError(absl::StrCat(path, ": write failed"));
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return absl::PermissionDeniedError(absl::StrCat(path, ": cannot rename into place"));
  }
  return absl::OkStatus();
}

}  // namespace tetflow::client
