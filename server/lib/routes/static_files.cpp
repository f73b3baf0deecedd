// The front end's files (web/dist, option web_root) for every path outside the API: GET and
// HEAD only, no "." or ".." segments, never a file outside the root.
#include "lab.h"

#include <fstream>
#include <sstream>

namespace maglev::server {

Answer static_file(const Lab& lab, const Call& call, const std::string& path, const std::vector<std::string>& segs) {
  const Request& req = call.req;
  if (req.method() != http::verb::get && req.method() != http::verb::head)
    throw HttpError{http::status::method_not_allowed, "static files: only GET"};
  for (const auto& s : segs)
    if (s == ".." || s == "." || s.find('\\') != std::string::npos)
      throw HttpError{http::status::bad_request, "request path: " + echoed(s) + " segments are not allowed"};
  const fs::path root = lab.options.web_root;
  fs::path file = root;
  for (const auto& s : segs) file /= s;
  std::error_code ec;
  if (segs.empty() || fs::is_directory(file, ec)) file /= "index.html";
  const auto canon_root = fs::weakly_canonical(root, ec);
  const auto canon = fs::weakly_canonical(file, ec);
  const auto rel = canon.lexically_relative(canon_root);
  if (ec || rel.empty() || *rel.begin() == "..") throw HttpError{http::status::not_found, "not found: " + echoed(path, 80)};
  std::ifstream in(canon, std::ios::binary);
  if (!in) {
    if (segs.empty())
      return make_response(req, http::status::ok,
                           "<!doctype html><title>maglev-lab</title><h1>maglev-lab</h1><p>The front end is not "
                           "built (web/dist is missing). The API is at <a href=\"/api/openapi.json\">/api/openapi.json</a>.</p>",
                           "text/html; charset=utf-8");
    throw HttpError{http::status::not_found, "not found: " + echoed(path, 80)};
  }
  std::ostringstream body;
  body << in.rdbuf();
  auto res = make_response(req, http::status::ok, body.str(), mime_type(canon));
  res.set(http::field::cache_control, canon.filename() == "index.html" ? "no-cache" : "public, max-age=3600");
  return res;
}

}  // namespace maglev::server
