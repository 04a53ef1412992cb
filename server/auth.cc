#include "server/auth.h"

#include <algorithm>
#include <fstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"

namespace tetflow::server {
namespace {

// A stable tenant name for a token listed without one (the token itself is never stored).
std::string TenantOfToken(const std::string& token) {
  uint64_t h = 1469598103934665603ull;  // FNV-1a
  for (unsigned char c : token) h = (h ^ c) * 1099511628211ull;
  return absl::StrFormat("token-%016x", h);
}

// Equality in time that depends only on the lengths, not on where the first difference is.
bool ConstantTimeEquals(absl::string_view a, absl::string_view b) {
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  const size_t n = std::max(a.size(), b.size());
  for (size_t i = 0; i < n; ++i) {
    const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
    const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
    diff |= x ^ y;
  }
  return diff == 0;
}

}  // namespace

absl::StatusOr<TokenAuth> TokenAuth::FromFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open token file"));
  TokenAuth a;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    absl::string_view l = absl::StripAsciiWhitespace(line);
    if (l.empty() || l[0] == '#') continue;
    std::vector<std::string> parts = absl::StrSplit(l, absl::ByAnyChar(" \t"), absl::SkipEmpty());
    if (parts.size() > 2)
      return absl::InvalidArgumentError(
          absl::StrCat(path, ":", n, ": expected 'TOKEN [TENANT]', got ", parts.size(), " words"));
    if (a.tokens_.count(parts[0]))
      return absl::InvalidArgumentError(absl::StrCat(path, ":", n, ": duplicate token"));
    a.tokens_[parts[0]] = parts.size() == 2 ? parts[1] : TenantOfToken(parts[0]);
  }
  if (a.tokens_.empty()) return absl::InvalidArgumentError(absl::StrCat(path, ": no tokens"));
  return a;
}

TokenAuth TokenAuth::FromMap(std::map<std::string, std::string> token_to_tenant) {
  TokenAuth a;
  for (auto& [t, tenant] : token_to_tenant) a.tokens_[t] = tenant.empty() ? TenantOfToken(t) : tenant;
  return a;
}

absl::StatusOr<std::string> TokenAuth::Authenticate(const grpc::ServerContext& context) const {
  if (!enabled()) return std::string();
  const auto& md = context.client_metadata();
  auto it = md.find("authorization");
  if (it == md.end()) return AuthenticateHeader(nullptr);
  const absl::string_view v(it->second.data(), it->second.size());
  return AuthenticateHeader(&v);
}

absl::StatusOr<std::string> TokenAuth::AuthenticateHeader(const absl::string_view* authorization) const {
  if (!enabled()) return std::string();
  if (authorization == nullptr)
    return absl::UnauthenticatedError("missing 'authorization: Bearer TOKEN' metadata");
  const absl::string_view v = absl::StripAsciiWhitespace(*authorization);
  if (!absl::StartsWithIgnoreCase(v, "bearer "))
    return absl::UnauthenticatedError("authorization metadata is not 'Bearer TOKEN'");
  const absl::string_view token = absl::StripAsciiWhitespace(v.substr(7));
  // Every token is compared, each in constant time: how long the check takes says nothing
  // about how much of a guess was right.
  const std::string* tenant = nullptr;
  for (const auto& [t, who] : tokens_)
    if (ConstantTimeEquals(t, token) && tenant == nullptr) tenant = &who;
  if (tenant == nullptr) return absl::UnauthenticatedError("invalid token");
  return *tenant;
}

}  // namespace tetflow::server
