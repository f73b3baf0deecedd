// Accounts, for an admin: list them and create one with a role.
#include "lab.h"

namespace maglev::server {
namespace {

Answer list_users(Lab& lab, Call& call) {
  call.need_role(Role::admin);
  json out = json::array();
  for (const auto& u : lab.store.list_users()) out.push_back(user_json(u));
  return reply(call, {{"users", out}});
}

Answer create_user(Lab& lab, Call& call) {
  call.need_role(Role::admin);
  const json body = object_with(parse_body(call.req), {"username", "password", "role"}, "body");
  const std::string name = string_field(body, "username", "body");
  const std::string pw = string_field(body, "password", "body");
  const std::string role_text = string_field(body, "role", "body");
  if (auto e = check_username_rules(name); !e.empty()) throw HttpError{http::status::bad_request, "body.username: " + e};
  if (auto e = check_password_rules(pw); !e.empty()) throw HttpError{http::status::bad_request, "body.password: " + e};
  auto role = parse_role(role_text);
  if (!role)
    throw HttpError{http::status::bad_request, "body.role = " + echoed(role_text) + ": must be student, instructor or admin"};
  if (lab.store.find_user(name)) throw HttpError{http::status::conflict, "body.username: '" + name + "' is taken"};
  const auto id = lab.store.create_user(name, *role, hash_password(pw, lab.options.hash_cost()), unix_ms());
  return reply(call, user_json(*lab.store.find_user(id)), http::status::created);
}

}  // namespace

std::vector<Route> user_routes() {
  using v = http::verb;
  return {
      {v::get, "/api/users", "list users (admin)", list_users},
      {v::post, "/api/users", "create a user (admin)", create_user},
  };
}

}  // namespace maglev::server
