// The dashboard page's files (server/http_page/), embedded at build time by http_embed.cmake.
#pragma once

#include <string_view>

namespace tetflow::server {

// The bytes of the page file `name` ("index.html", "page.js", "page.css"); empty when unknown.
std::string_view HttpAsset(std::string_view name);

}  // namespace tetflow::server
