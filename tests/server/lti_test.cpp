// The LTI 1.3 tool's own logic (lti.h) without a platform: the launch claims, one refusal per
// rule, the roles' mapping, and the tool's key rotation on a clock the test sets. The whole flow
// against an independent platform is tests/lti/launch.test.mjs.
#include "lab_client.h"

#include "maglev/server/auth.h"
#include "maglev/server/lti.h"
#include "maglev/server/lti_store.h"
#include "maglev/server/course_store.h"

#include "postgresql.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>

using namespace maglev::server;
using nlohmann::json;

namespace {

constexpr std::int64_t kNow = 1'900'000'000;   // seconds

LtiPlatform platform() {
  LtiPlatform p;
  p.id = 3;
  p.name = "Test LMS";
  p.issuer = "https://lms.example";
  p.client_id = "client-1";
  p.deployment_ids = {"dep-1", "dep-2"};
  return p;
}

// platform() with its endpoints, registered in the store (its id the store's).
LtiPlatform registered_platform(Store& store) {
  LtiPlatform p = platform();
  p.auth_endpoint = "https://lms.example/auth";
  p.token_endpoint = "https://lms.example/token";
  p.jwks_url = "https://lms.example/jwks";
  p.id = store.lti().create_platform(p);
  return p;
}

json claims() {
  return {{"iss", "https://lms.example"},
          {"aud", "client-1"},
          {"sub", "user-9"},
          {"exp", kNow + 300},
          {"iat", kNow - 5},
          {"nonce", "n-1"},
          {lti_claim::message_type, "LtiResourceLinkRequest"},
          {lti_claim::version, "1.3.0"},
          {lti_claim::deployment_id, "dep-2"},
          {lti_claim::target_link_uri, "https://lab.example/lti/launch"},
          {lti_claim::resource_link, {{"id", "rl-1"}, {"title", "Lab 1"}}},
          {lti_claim::roles, {"http://purl.imsglobal.org/vocab/lis/v2/membership#Learner"}},
          {lti_claim::context, {{"id", "ctx-1"}, {"title", "Maglev"}, {"label", "MAG"}}},
          {"name", "Ada"},
          {"email", "ada@example.invalid"},
          {lti_claim::ags, {{"lineitems", "https://lms.example/ags/ctx-1/lineitems"}}}};
}

std::string refusal(const json& c) {
  try {
    check_launch_claims(c, platform(), "n-1", kNow);
  } catch (const LtiError& e) {
    return e.what();
  }
  ADD_FAILURE() << "accepted: " << c.dump();
  return "";
}

bool has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

}  // namespace

TEST(LtiClaims, AWellFormedResourceLinkLaunchIsRead) {
  const LtiLaunch l = check_launch_claims(claims(), platform(), "n-1", kNow);
  EXPECT_EQ(l.platform_id, 3);
  EXPECT_EQ(l.subject, "user-9");
  EXPECT_EQ(l.deployment_id, "dep-2");
  EXPECT_EQ(l.context_id, "ctx-1");
  EXPECT_EQ(l.context_title, "Maglev");
  EXPECT_EQ(l.resource_link_id, "rl-1");
  EXPECT_EQ(l.role(), LaunchRole::learner);
  EXPECT_EQ(l.email, "ada@example.invalid");
  EXPECT_EQ(l.lineitems_url, "https://lms.example/ags/ctx-1/lineitems");
  EXPECT_FALSE(l.memberships_url);
}

TEST(LtiClaims, EachRuleRefusesWithTheClaimItNames) {
  auto with = [](const char* key, json v) {
    json c = claims();
    c[key] = std::move(v);
    return c;
  };
  auto without = [](const char* key) {
    json c = claims();
    c.erase(key);
    return c;
  };
  EXPECT_TRUE(has(refusal(with("iss", "https://evil.example")), "issuer")) << refusal(with("iss", "x"));
  EXPECT_TRUE(has(refusal(with("aud", "client-2")), "another tool"));
  EXPECT_TRUE(has(refusal(with("aud", json::array({"client-1", "client-2"}))), "azp"));
  EXPECT_NO_THROW(check_launch_claims(with("aud", json::array({"client-1"})), platform(), "n-1", kNow));
  json azp = with("aud", json::array({"client-1", "client-2"}));
  azp["azp"] = "client-2";
  EXPECT_TRUE(has(refusal(azp), "authorized party"));
  EXPECT_TRUE(has(refusal(with("exp", kNow - 61)), "expired"));
  EXPECT_NO_THROW(check_launch_claims(with("exp", kNow - 30), platform(), "n-1", kNow)) << "60 s of skew";
  EXPECT_TRUE(has(refusal(with("iat", kNow + 120)), "future"));
  EXPECT_TRUE(has(refusal(with("iat", kNow - 4000)), "more than an hour"));
  EXPECT_TRUE(has(refusal(with("exp", "soon")), "exp"));
  EXPECT_TRUE(has(refusal(with("nonce", "n-2")), "nonce"));
  EXPECT_TRUE(has(refusal(without("nonce")), "nonce"));
  EXPECT_TRUE(has(refusal(with(lti_claim::version, "1.1")), "1.3.0"));
  EXPECT_TRUE(has(refusal(without(lti_claim::version)), "LTI version"));
  EXPECT_TRUE(has(refusal(with(lti_claim::message_type, "LtiSubmissionReviewRequest")), "message type"));
  EXPECT_TRUE(has(refusal(with(lti_claim::deployment_id, "dep-9")), "not registered"));
  EXPECT_TRUE(has(refusal(without("sub")), "anonymous"));
  EXPECT_TRUE(has(refusal(with("sub", std::string(300, 'x'))), "longer than"));
  EXPECT_TRUE(has(refusal(without(lti_claim::roles)), "no roles"));
  EXPECT_TRUE(has(refusal(with(lti_claim::roles, json::array({1}))), "strings"));
  EXPECT_TRUE(has(refusal(without(lti_claim::resource_link)), "resource link"));
  EXPECT_TRUE(has(refusal(without(lti_claim::target_link_uri)), "target link"));
  EXPECT_TRUE(has(refusal(with(lti_claim::context, {{"title", "no id"}})), "context has no id"));
}

TEST(LtiClaims, ADeepLinkingRequestNeedsItsReturnUrl) {
  json c = claims();
  c[lti_claim::message_type] = "LtiDeepLinkingRequest";
  c.erase(lti_claim::resource_link);
  EXPECT_TRUE(has(refusal(c), "deep_link_return_url"));
  c[lti_claim::deep_linking] = {{"deep_link_return_url", "https://lms.example/dl"}, {"data", "opaque"}};
  const LtiLaunch l = check_launch_claims(c, platform(), "n-1", kNow);
  EXPECT_EQ(l.deep_linking_settings["data"], "opaque");
}

TEST(LtiClaims, RolesMapToTheCourseAndNeverAboveIt) {
  const std::string m = "http://purl.imsglobal.org/vocab/lis/v2/membership#";
  EXPECT_EQ(launch_role({m + "Learner"}), LaunchRole::learner);
  EXPECT_EQ(launch_role({m + "Instructor"}), LaunchRole::instructor);
  EXPECT_EQ(launch_role({"http://purl.imsglobal.org/vocab/lis/v2/membership/Instructor#TeachingAssistant"}),
            LaunchRole::assistant);
  EXPECT_EQ(launch_role({m + "Learner", m + "Instructor"}), LaunchRole::instructor);
  // A TA comes with the principal role Instructor beside the sub-role: a TA still.
  EXPECT_EQ(launch_role({m + "Instructor", "http://purl.imsglobal.org/vocab/lis/v2/membership/Instructor#TeachingAssistant"}),
            LaunchRole::assistant);
  EXPECT_EQ(launch_role({"Learner"}), LaunchRole::learner);   // LTI 1.1's short names
  // Institution and system roles give nothing in a course, whatever they say.
  EXPECT_EQ(launch_role({"http://purl.imsglobal.org/vocab/lis/v2/system/person#Administrator",
                         "http://purl.imsglobal.org/vocab/lis/v2/institution/person#Faculty"}),
            LaunchRole::none);
  EXPECT_EQ(launch_role({m + "ContentDeveloper"}), LaunchRole::none);
}

// The store tests here run on both engines (SQLite in memory, PostgreSQL on the test cluster).
class LtiKeys : public ::testing::TestWithParam<lab_test::Engine> {};
class LtiOutbox : public ::testing::TestWithParam<lab_test::Engine> {};
class LtiDeepLinking : public ::testing::TestWithParam<lab_test::Engine> {};
class LtiProvision : public ::testing::TestWithParam<lab_test::Engine> {};
INSTANTIATE_TEST_SUITE_P(Engines, LtiKeys, ::testing::Values(lab_test::Engine::sqlite, lab_test::Engine::postgresql),
                         lab_test::engine_name);
INSTANTIATE_TEST_SUITE_P(Engines, LtiOutbox, ::testing::Values(lab_test::Engine::sqlite, lab_test::Engine::postgresql),
                         lab_test::engine_name);
INSTANTIATE_TEST_SUITE_P(Engines, LtiDeepLinking, ::testing::Values(lab_test::Engine::sqlite, lab_test::Engine::postgresql),
                         lab_test::engine_name);
INSTANTIATE_TEST_SUITE_P(Engines, LtiProvision, ::testing::Values(lab_test::Engine::sqlite, lab_test::Engine::postgresql),
                         lab_test::engine_name);

TEST_P(LtiKeys, ARotatedKeyIsPublishedAtOnceSignsAfterTheLeadAndTheOldOneGoesAnHourLater) {
  lab_test::EngineDatabase database(GetParam(), ":memory:");
  auto store = open_store(database.database(), lab_test::migrations_dir());
  ToolKeys keys(store->lti(), std::chrono::seconds(600));
  const std::int64_t t0 = 1'000'000'000'000;
  const auto [first, first_key] = keys.signing_key(t0);
  ASSERT_FALSE(first.empty());
  EXPECT_EQ(first_key->bits(), 2048);
  EXPECT_EQ(keys.jwks(t0)["keys"].size(), 1u);
  EXPECT_EQ(keys.jwks(t0)["keys"][0]["kid"], first);
  EXPECT_FALSE(keys.jwks(t0)["keys"][0].contains("d"));

  const std::string second = keys.rotate(t0 + 1000);
  EXPECT_NE(second, first);
  EXPECT_EQ(keys.jwks(t0 + 2000)["keys"].size(), 2u) << "published before it signs";
  EXPECT_EQ(keys.signing_key(t0 + 2000).first, first) << "the old key signs during the lead";
  EXPECT_EQ(keys.signing_key(t0 + 1000 + 600'000).first, second) << "the new key signs after it";
  EXPECT_EQ(keys.jwks(t0 + 1000 + 600'000 + 1000)["keys"].size(), 2u) << "the old key stays listed an hour";
  const std::int64_t later = t0 + 1000 + 600'000 + ToolKeys::kKeepRetiredMs + 10'000;
  const json set = keys.jwks(later);
  ASSERT_EQ(set["keys"].size(), 1u);
  EXPECT_EQ(set["keys"][0]["kid"], second);

  // A restart (a new ToolKeys on the same store) keeps the keys.
  ToolKeys again(store->lti(), std::chrono::seconds(600));
  EXPECT_EQ(again.signing_key(later).first, second);
}

// The score outbox's order (lti_store.h): only the oldest pending score of each (assignment,
// student) is due, so one student's scores go out in order; a deferred one waits its time; a
// failed one no longer holds the next back.
TEST_P(LtiOutbox, OnlyTheOldestPendingScoreOfEachStudentIsDue) {
  lab_test::EngineDatabase database(GetParam(), ":memory:");
  auto store = open_store(database.database(), lab_test::migrations_dir());
  auto& courses = store->courses();
  const auto prof = store->create_user("prof", Role::instructor, "x", 0);
  const auto ana = store->create_user("ana", Role::student, "x", 0);
  const auto ben = store->create_user("ben", Role::student, "x", 0);
  const auto course = courses.create_course("c", prof, [] { return std::string("ABCDEFGH"); }, 0);
  AssignmentRecord a;
  a.course_id = course;
  a.title = "lab";
  a.spec = {{"x", 1}};
  a.max_points = 100;
  const auto assignment = courses.create_assignment(a);
  auto& lti = store->lti();
  auto score = [&](std::int64_t student, double points, std::int64_t at) {
    OutboxScore o;
    o.assignment_id = assignment;
    o.student_id = student;
    o.score = {{"scoreGiven", points}};
    o.next_attempt_at_ms = at;
    o.created_at_ms = at;
    return lti.enqueue_score(o);
  };
  const auto a1 = score(ana, 10, 100), a2 = score(ana, 20, 100), b1 = score(ben, 30, 100);
  auto due_ids = [&](std::int64_t now) {
    std::vector<std::int64_t> ids;
    for (const auto& o : lti.due_scores(now, 50)) ids.push_back(o.id);
    return ids;
  };
  EXPECT_EQ(due_ids(50), std::vector<std::int64_t>{}) << "not yet due";
  EXPECT_EQ(due_ids(100), (std::vector<std::int64_t>{a1, b1}));
  lti.score_deferred(a1, 1, 1100, "503");
  EXPECT_EQ(due_ids(200), (std::vector<std::int64_t>{b1})) << "ana's second waits behind her first";
  EXPECT_EQ(lti.next_score_due_ms(), 100);
  lti.score_sent(b1, 200);
  EXPECT_EQ(due_ids(1100), (std::vector<std::int64_t>{a1}));
  lti.score_sent(a1, 1100);
  EXPECT_EQ(due_ids(1100), (std::vector<std::int64_t>{a2}));
  lti.score_failed(a2, 1, "400 refused");
  EXPECT_TRUE(due_ids(5000).empty());
  const auto rows = lti.scores_of(assignment);
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[0].id, b1);   // newest first
  EXPECT_EQ(rows[0].state, "sent");
  EXPECT_EQ(rows[1].state, "failed");
  EXPECT_EQ(rows[1].last_error, "400 refused");
  EXPECT_EQ(rows[2].attempts, 2);
  EXPECT_EQ(rows[2].sent_at_ms, 1100);
}

// Deep Linking 2.0 (lti_deep_linking.cpp): an instructor's request is kept under a token, used
// once; the answer is signed by the tool for the platform, names the assignment in its custom
// parameter and carries its line item; a later launch of the link finds the assignment only in
// its own course.
TEST_P(LtiDeepLinking, TheAnswerIsSignedForThePlatformAndALaterLaunchFindsTheAssignment) {
  lab_test::EngineDatabase database(GetParam(), ":memory:");
  auto store = open_store(database.database(), lab_test::migrations_dir());
  ServerOptions options;
  options.lti_key_lead_s = 0;
  LtiTool tool(*store, options, nullptr);
  const LtiPlatform p = registered_platform(*store);
  auto& courses = store->courses();
  const auto prof = store->create_user("prof", Role::student, "x", 0);
  const auto course = courses.create_course("c", prof, [] { return std::string("ABCDEFGH"); }, 0);
  const auto other = courses.create_course("d", prof, [] { return std::string("ABCDEFGJ"); }, 0);
  AssignmentRecord rec;
  rec.course_id = course;
  rec.title = "Lab 1";
  rec.spec = {{"x", 1}};
  rec.max_points = 80;
  const auto aid = courses.create_assignment(rec);
  rec.course_id = other;
  const auto foreign = courses.create_assignment(rec);

  const std::string m = "http://purl.imsglobal.org/vocab/lis/v2/membership#";
  LtiLaunch l;
  l.platform_id = p.id;
  l.message_type = "LtiDeepLinkingRequest";
  l.deployment_id = "dep-1";
  l.roles = {m + "Instructor"};
  l.deep_linking_settings = {{"deep_link_return_url", "https://lms.example/dl?x=1"},
                             {"data", "opaque-7"},
                             {"accept_types", {"link", "ltiResourceLink"}}};
  const LtiSignIn who{prof, course, LaunchRole::instructor, false};
  const std::int64_t t0 = 1'800'000'000'000;
  const std::string token = tool.begin_deep_link(l, who, t0);
  ASSERT_GE(token.size(), 32u);
  EXPECT_FALSE(store->lti().find_deep_link(token, t0)) << "only its hash is kept";
  const auto d = store->lti().find_deep_link(token_hash(token), t0 + 1000);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->course_id, course);
  EXPECT_EQ(d->settings["data"], "opaque-7");
  EXPECT_FALSE(store->lti().find_deep_link(token_hash(token), t0 + LtiTool::kDeepLinkLifetimeMs)) << "expired";

  const auto a = courses.get_assignment(aid);
  const auto answer = tool.answer_deep_link(*d, &*a, "https://lab.example", t0);
  EXPECT_EQ(answer.return_url, "https://lms.example/dl?x=1");
  bool unknown = false;
  const auto v = verify_jwt(answer.jwt, Jwks::parse(tool.keys().jwks(t0)), &unknown);
  const json& c = v.claims;
  EXPECT_EQ(c["iss"], "client-1");
  EXPECT_EQ(c["aud"], "https://lms.example");
  EXPECT_EQ(c["exp"].get<std::int64_t>() - c["iat"].get<std::int64_t>(), 600);
  EXPECT_TRUE(c["nonce"].is_string());
  EXPECT_EQ(c[lti_claim::message_type], "LtiDeepLinkingResponse");
  EXPECT_EQ(c[lti_claim::version], "1.3.0");
  EXPECT_EQ(c[lti_claim::deployment_id], "dep-1");
  EXPECT_EQ(c[lti_claim::dl_data], "opaque-7");
  ASSERT_EQ(c[lti_claim::content_items].size(), 1u);
  const json& item = c[lti_claim::content_items][0];
  EXPECT_EQ(item["type"], "ltiResourceLink");
  EXPECT_EQ(item["url"], "https://lab.example/");
  EXPECT_EQ(item["custom"][kAssignmentParameter], std::to_string(aid));
  EXPECT_EQ(item["lineItem"]["scoreMaximum"], 80);
  EXPECT_EQ(item["lineItem"]["tag"], lti_tag(aid));
  // cancelled: an answer with no item
  const auto none = tool.answer_deep_link(*d, nullptr, "https://lab.example", t0);
  EXPECT_TRUE(verify_jwt(none.jwt, Jwks::parse(tool.keys().jwks(t0))).claims[lti_claim::content_items].empty());
  EXPECT_TRUE(store->lti().take_deep_link(token_hash(token)));
  EXPECT_FALSE(store->lti().take_deep_link(token_hash(token))) << "once";

  // what it refuses
  LtiLaunch learner = l;
  learner.roles = {m + "Learner"};
  EXPECT_THROW(tool.begin_deep_link(learner, who, t0), LtiError);
  LtiLaunch links_only = l;
  links_only.deep_linking_settings["accept_types"] = {"link", "html"};
  EXPECT_THROW(tool.begin_deep_link(links_only, who, t0), LtiError);
  LtiLaunch plain = l;
  plain.deep_linking_settings["deep_link_return_url"] = "http://lms.example/dl";
  EXPECT_THROW(tool.begin_deep_link(plain, who, t0), LtiError);
  EXPECT_THROW(tool.begin_deep_link(l, LtiSignIn{prof, 0, LaunchRole::instructor, false}, t0), LtiError) << "no course";
  LtiLaunch odd = l;
  odd.deep_linking_settings["accept_lineitem"] = "false";
  EXPECT_THROW(tool.begin_deep_link(odd, who, t0), LtiError) << "a flag that is not a boolean";
  odd = l;
  odd.deep_linking_settings["data"] = std::string(9000, 'x');
  EXPECT_THROW(tool.begin_deep_link(odd, who, t0), LtiError) << "bounded";
  // an instructor's pending requests are bounded: the oldest go
  std::vector<std::string> tokens;
  for (int i = 0; i < 25; ++i) tokens.push_back(tool.begin_deep_link(l, who, t0 + i));
  EXPECT_FALSE(store->lti().find_deep_link(token_hash(tokens.front()), t0 + 100));
  EXPECT_TRUE(store->lti().find_deep_link(token_hash(tokens.back()), t0 + 100));

  // the link's launches
  LtiLaunch launch;
  launch.platform_id = p.id;
  launch.message_type = "LtiResourceLinkRequest";
  launch.resource_link_id = "rl-9";
  launch.custom = {{kAssignmentParameter, std::to_string(aid)}};
  launch.lineitem_url = "https://lms.example/ags/lineitems/4";
  EXPECT_EQ(tool.launch_assignment(launch, course), aid);
  EXPECT_EQ(store->lti().line_item(aid, p.id), "https://lms.example/ags/lineitems/4") << "the LMS's line item is used";
  launch.custom = nullptr;
  launch.lineitem_url.reset();
  EXPECT_EQ(tool.launch_assignment(launch, course), aid) << "the link was recorded";
  launch.resource_link_id = "rl-11";   // a second link to the same assignment keeps the first column
  launch.custom = {{kAssignmentParameter, std::to_string(aid)}};
  launch.lineitem_url = "https://lms.example/ags/lineitems/5";
  EXPECT_EQ(tool.launch_assignment(launch, course), aid);
  EXPECT_EQ(store->lti().line_item(aid, p.id), "https://lms.example/ags/lineitems/4");
  launch.resource_link_id = "rl-9";
  launch.custom = nullptr;
  launch.lineitem_url.reset();
  EXPECT_EQ(tool.launch_assignment(launch, other), std::nullopt) << "not in that course";
  launch.resource_link_id = "rl-10";
  launch.custom = {{kAssignmentParameter, std::to_string(foreign)}};
  EXPECT_EQ(tool.launch_assignment(launch, course), std::nullopt) << "another course's assignment";
  launch.custom = {{kAssignmentParameter, "12; DROP"}};
  EXPECT_EQ(tool.launch_assignment(launch, course), std::nullopt);
}

// The first launches of a class come at once, and a double click sends one twice: provisioning
// the same user and course from many threads makes one user, one course, and refuses nobody.
TEST_P(LtiProvision, ConcurrentFirstLaunchesMakeOneUserAndOneCourse) {
  lab_test::EngineDatabase database(GetParam(), ":memory:");
  auto store = open_store(database.database(), lab_test::migrations_dir());
  ServerOptions options;
  LtiTool tool(*store, options, nullptr);
  const LtiPlatform p = registered_platform(*store);
  constexpr int kRounds = 20, kThreads = 12;
  for (int round = 0; round < kRounds; ++round) {
    LtiLaunch l;
    l.platform_id = p.id;
    l.issuer = p.issuer;
    l.deployment_id = "dep-1";
    l.message_type = "LtiResourceLinkRequest";
    l.subject = "prof-" + std::to_string(round);
    l.roles = {"http://purl.imsglobal.org/vocab/lis/v2/membership#Instructor"};
    l.context_id = "ctx-" + std::to_string(round);
    l.context_title = "Maglev";
    std::vector<LtiSignIn> out(kThreads);
    std::vector<std::string> errors(kThreads);
    std::vector<std::thread> threads;
    std::atomic<int> ready{0};
    for (int i = 0; i < kThreads; ++i)
      threads.emplace_back([&, i] {
        ready.fetch_add(1);
        while (ready.load() < kThreads) std::this_thread::yield();   // all at once
        try {
          out[i] = tool.provision(l, 1000 + i);
        } catch (const std::exception& e) {
          errors[i] = e.what();
        }
      });
    for (auto& t : threads) t.join();
    for (int i = 0; i < kThreads; ++i) {
      EXPECT_EQ(errors[i], "") << "round " << round << ", launch " << i;
      EXPECT_EQ(out[i].user_id, out[0].user_id) << "round " << round << ", launch " << i;
      EXPECT_EQ(out[i].course_id, out[0].course_id) << "round " << round << ", launch " << i;
    }
  }
  EXPECT_EQ(store->courses().list_courses(std::nullopt, std::nullopt).size(), static_cast<std::size_t>(kRounds));
}
