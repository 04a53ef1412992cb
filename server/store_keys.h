// The keys both job stores share: job ids and blob names that are safe as file names and SQL
// keys, and ListJobs' page tokens.
#pragma once

#include <string>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"

namespace tetflow::server {

// 1 to 128 characters of [A-Za-z0-9_-].
inline bool SafeName(const std::string& s) {
  if (s.empty() || s.size() > 128) return false;
  for (char c : s)
    if (!(absl::ascii_isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_')) return false;
  return true;
}

// A page token names the last job of the previous page (web-safe base64 of its id), not a row
// number: it says nothing about other tenants' jobs and only resumes the caller's list.
inline std::string PageToken(const std::string& last_job_id) { return absl::WebSafeBase64Escape(last_job_id); }

// What a token that cannot be decoded, or names no job of the caller's, is answered with.
inline absl::Status BadPageToken(const std::string& token) {
  return absl::InvalidArgumentError(
      absl::StrCat("bad or expired page_token '", token.substr(0, 64), "' (list again from the start)"));
}

// The job id a page token names, or BadPageToken.
inline absl::Status DecodePageToken(const std::string& token, std::string* last_job_id) {
  if (token.size() > 256 || !absl::WebSafeBase64Unescape(token, last_job_id) || !SafeName(*last_job_id))
    return BadPageToken(token);
  return absl::OkStatus();
}

}  // namespace tetflow::server
