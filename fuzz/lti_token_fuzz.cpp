// libFuzzer target: what an LMS sends the lab's LTI tool before anything is trusted — the
// id_token (jwt_header, verify_jwt against a key set whose private key the input never has) and
// the claims of a verified one (check_launch_claims against a registered platform).
//
// Input: text starting with '{' is a claims object (as if its signature had verified); anything
// else is a compact JWS. Properties: verify_jwt never accepts (no input can hold a signature of
// the fuzzer's unknown key); every refusal is JwtError or LtiError with a short, valid UTF-8
// message; an accepted launch has its required fields non-empty and bounded.
// Planted bug: a refusal that names a message type holding "planted-bug".
#include "fuzz_common.h"

#include "maglev/server/jwt.h"
#include "maglev/server/lti.h"

#include <nlohmann/json.hpp>

#include <cstddef>
#include <cstdint>

namespace {

constexpr std::int64_t kNow = 1'900'000'000;

const maglev::server::Jwks& keys() {
  static const maglev::server::Jwks set = [] {
    const auto key = maglev::server::RsaKey::generate(2048);
    return maglev::server::Jwks::parse({{"keys", {key.public_jwk("k1")}}});
  }();
  return set;
}

const maglev::server::LtiPlatform& platform() {
  static const maglev::server::LtiPlatform p = [] {
    maglev::server::LtiPlatform q;
    q.id = 1;
    q.name = "Test LMS";
    q.issuer = "https://lms.example";
    q.client_id = "client-1";
    q.deployment_ids = {"dep-1"};
    return q;
  }();
  return p;
}

void check_launch(const maglev::server::LtiLaunch& l) {
  using maglev_fuzz::check;
  check(!l.subject.empty() && l.subject.size() <= 255, "an accepted launch without a bounded sub");
  check(!l.deployment_id.empty(), "an accepted launch without a deployment");
  check(l.message_type == "LtiResourceLinkRequest" || l.message_type == "LtiDeepLinkingRequest", "an unknown message type accepted");
  check(l.message_type != "LtiResourceLinkRequest" || !l.resource_link_id.empty(), "a resource link launch without its link");
  check(l.roles.size() <= 50 && l.context_id.size() <= 255, "unbounded roles or context");
  check(maglev::config::valid_utf8(l.name) && l.name.size() <= 200, "a name that is not bounded UTF-8");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  if (!text.empty() && text.front() == '{') {
    const auto claims = nlohmann::json::parse(text, nullptr, false);
    if (claims.is_discarded()) return 0;
    try {
      check_launch(maglev::server::check_launch_claims(claims, platform(), "n-1", kNow));
    } catch (const maglev::server::LtiError& e) {
      maglev_fuzz::check_message(e.what(), 2000);
      if (maglev_fuzz::planted() && maglev_fuzz::holds_text(e.what(), "message type planted-bug")) maglev_fuzz::planted_bug();
    }
    return 0;
  }
  try {
    (void)maglev::server::jwt_header(text);
  } catch (const maglev::server::JwtError& e) {
    maglev_fuzz::check_message(e.what(), 2000);
  }
  try {
    bool unknown_kid = false;
    (void)maglev::server::verify_jwt(text, keys(), &unknown_kid);
    maglev_fuzz::broken("a token no key of the set signed was accepted");
  } catch (const maglev::server::JwtError& e) {
    maglev_fuzz::check_message(e.what(), 2000);
  }
  return 0;
}
