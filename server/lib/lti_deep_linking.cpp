// LTI Deep Linking 2.0 (lti.h, docs/lti.md): an instructor adds a lab assignment to the LMS
// ("add an activity"), and a later launch of that link opens it.
//
// 1. The platform's LtiDeepLinkingRequest launch signs the instructor in; begin_deep_link keeps
//    the request (its settings: return URL, what the platform accepts, its opaque data) under a
//    random token, and the page shows the course's assignments at /#/deep-link/<token>.
// 2. The instructor picks one (or makes one first); answer_deep_link signs the response: an
//    ltiResourceLink content item whose custom parameter names the assignment, with a line item
//    (tag and resource id lti_tag(id), so that the score outbox finds it), and the request's data
//    echoed. The browser posts it to the return URL.
// 3. The platform's later LtiResourceLinkRequest for that link carries the custom parameter:
//    launch_assignment finds the assignment (if it is one of the launch's course), records the
//    link and the line item the platform made for it.
#include "maglev/server/lti.h"

#include "maglev/config/json_text.h"
#include "maglev/server/auth.h"

#include <algorithm>

namespace maglev::server {

using nlohmann::json;

std::string lti_tag(std::int64_t assignment_id) { return "maglev-assignment-" + std::to_string(assignment_id); }

namespace {

bool accepts(const json& settings, const char* key, const std::string& value) {
  if (!settings.contains(key)) return true;   // the platform said nothing: take it as accepted
  const json& list = settings[key];
  if (!list.is_array()) return false;
  return std::any_of(list.begin(), list.end(), [&](const json& v) { return v.is_string() && v == value; });
}

constexpr std::size_t kMaxSettingsBytes = 8192;   // what is kept of a request (its data included)
constexpr int kMaxPendingPerUser = 20;             // an instructor's requests waiting at once

bool flag(const json& settings, const char* key, bool absent) {
  return settings.contains(key) && settings[key].is_boolean() ? settings[key].get<bool>() : absent;
}

std::optional<std::int64_t> id_of(const json& v) {
  std::string text;
  if (v.is_string()) text = v.get<std::string>();
  else if (v.is_number_integer()) text = std::to_string(v.get<std::int64_t>());
  if (text.empty() || text.size() > 18 || !std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; }))
    return std::nullopt;
  return std::stoll(text);
}

}  // namespace

std::string LtiTool::begin_deep_link(const LtiLaunch& l, const LtiSignIn& who, std::int64_t now_ms) {
  if (l.role() != LaunchRole::instructor)
    throw LtiError("only an instructor of the course adds lab activities to it (this launch's roles give no instructor role)");
  if (!who.course_id) throw LtiError("add the lab activity from inside a course: this request came with no course (context)");
  const json& s = l.deep_linking_settings;
  if (!s.is_object()) throw LtiError("the deep linking settings are not an object");
  if (!accepts(s, "accept_types", "ltiResourceLink"))
    throw LtiError("the LMS does not accept an LTI resource link here (accept_types), and that is what the lab adds");
  for (const char* key : {"accept_lineitem", "accept_multiple", "auto_create"})
    if (s.contains(key) && !s[key].is_boolean()) throw LtiError(std::string("the deep linking settings' ") + key + " is not true or false");
  if (s.contains("title") && !s["title"].is_string()) throw LtiError("the deep linking settings' title is not a text");
  if (s.dump().size() > kMaxSettingsBytes)
    throw LtiError("the deep linking settings are longer than " + std::to_string(kMaxSettingsBytes) + " bytes");
  const std::string return_url = s.value("deep_link_return_url", "");
  if (const std::string why = check_outgoing_url(return_url, split_list(options_.lti_insecure_platform_hosts)); !why.empty())
    throw LtiError("the deep linking request's return URL is refused: " + why);
  if (url_origin(return_url).empty())
    throw LtiError("the deep linking request's return URL has a host a page cannot post to");
  store_.lti().purge_deep_links(now_ms);
  store_.lti().trim_deep_links(who.user_id, kMaxPendingPerUser - 1);
  const std::string token = new_token();
  LtiDeepLink d;
  d.token_hash = token_hash(token);
  d.user_id = who.user_id;
  d.platform_id = l.platform_id;
  d.deployment_id = l.deployment_id;
  d.course_id = who.course_id;
  d.settings = s;
  d.created_at_ms = now_ms;
  d.expires_at_ms = now_ms + kDeepLinkLifetimeMs;
  store_.lti().save_deep_link(d);
  return token;
}

LtiTool::DeepLinkAnswer LtiTool::answer_deep_link(const LtiDeepLink& d, const AssignmentRecord* a,
                                                   const std::string& tool_base, std::int64_t now_ms) {
  const auto platform = store_.lti().get_platform(d.platform_id);
  if (!platform) throw LtiError("the LMS of this request is no longer registered with the lab");
  const json& s = d.settings;
  DeepLinkAnswer out;
  out.return_url = s.value("deep_link_return_url", "");
  if (const std::string why = check_outgoing_url(out.return_url, split_list(options_.lti_insecure_platform_hosts)); !why.empty())
    throw LtiError("the deep linking request's return URL is refused: " + why);
  json items = json::array();
  if (a) {
    const std::string tag = lti_tag(a->id);
    json item = {{"type", "ltiResourceLink"},
                 {"title", a->title},
                 {"url", tool_base + "/"},
                 {"custom", {{kAssignmentParameter, std::to_string(a->id)}}}};
    if (flag(s, "accept_lineitem", true) && a->max_points > 0)   // AGS: scoreMaximum > 0
      item["lineItem"] = {{"scoreMaximum", a->max_points}, {"label", a->title}, {"resourceId", tag}, {"tag", tag}};
    items.push_back(std::move(item));
    out.message = "The lab assignment \u201c" + a->title + "\u201d was added.";
  } else {
    out.message = "No lab assignment was added.";
  }
  const std::int64_t now_s = now_ms / 1000;
  json claims = {{"iss", platform->client_id},
                 {"aud", platform->issuer},
                 {"iat", now_s},
                 {"exp", now_s + 600},
                 {"nonce", new_token()},
                 {lti_claim::message_type, "LtiDeepLinkingResponse"},
                 {lti_claim::version, "1.3.0"},
                 {lti_claim::deployment_id, d.deployment_id},
                 {lti_claim::content_items, items},
                 {lti_claim::dl_msg, out.message}};
  if (s.contains("data")) claims[lti_claim::dl_data] = s["data"];
  const auto [kid, key] = keys_.signing_key(now_ms);
  out.jwt = sign_jwt(claims, *key, kid);
  return out;
}

std::optional<std::int64_t> LtiTool::launch_assignment(const LtiLaunch& l, std::int64_t course_id) {
  if (l.message_type != "LtiResourceLinkRequest") return std::nullopt;
  std::optional<std::int64_t> id;
  if (l.custom.is_object() && l.custom.contains(kAssignmentParameter)) id = id_of(l.custom[kAssignmentParameter]);
  if (!id && !l.resource_link_id.empty()) id = store_.lti().resource_link_assignment(l.platform_id, l.resource_link_id);
  if (!id) return std::nullopt;
  const auto a = store_.courses().get_assignment(*id);
  if (!a || a->course_id != course_id) return std::nullopt;   // another course's: the launch opens its own course
  if (!l.resource_link_id.empty()) store_.lti().save_resource_link(l.platform_id, l.resource_link_id, a->id);
  // The LMS's column for the link, unless the assignment has one in that LMS already (made by the
  // lab by its tag, or an earlier link's): one column per assignment, not the latest link's.
  if (l.lineitem_url && !store_.lti().line_item(a->id, l.platform_id))
    store_.lti().save_line_item(a->id, l.platform_id, *l.lineitem_url);
  return a->id;
}

}  // namespace maglev::server
