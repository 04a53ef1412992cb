// Bearer-token authentication. Tokens come from a file, one per line:
//     TOKEN [TENANT]
// (blank lines and lines starting with '#' are ignored). Jobs belong to the tenant; a token
// without a tenant name is its own tenant. Clients send `authorization: Bearer TOKEN`.
#pragma once

#include <map>
#include <string>

#include "absl/status/statusor.h"
#include <grpcpp/server_context.h>

namespace tetflow::server {

class TokenAuth {
 public:
  TokenAuth() = default;  // disabled: every caller is tenant ""
  static absl::StatusOr<TokenAuth> FromFile(const std::string& path);
  static TokenAuth FromMap(std::map<std::string, std::string> token_to_tenant);

  bool enabled() const { return !tokens_.empty(); }
  // The caller's tenant, or UNAUTHENTICATED.
  absl::StatusOr<std::string> Authenticate(const grpc::ServerContext& context) const;
  // The same from an `authorization` header value (gRPC metadata or HTTP), nullptr when absent.
  absl::StatusOr<std::string> AuthenticateHeader(const absl::string_view* authorization) const;

 private:
  std::map<std::string, std::string> tokens_;  // token -> tenant
};

}  // namespace tetflow::server
