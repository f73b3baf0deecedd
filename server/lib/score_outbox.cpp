// The score outbox (score_outbox.h).
#include "maglev/server/score_outbox.h"

#include "maglev/config/json_text.h"
#include "maglev/server/course_store.h"
#include "maglev/server/lti_store.h"
#include "routes/course_common.h"
#include "thread_name.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>

namespace maglev::server {

using nlohmann::json;

namespace {

constexpr const char* kLineItemScope = "https://purl.imsglobal.org/spec/lti-ags/scope/lineitem";
constexpr const char* kScoreScope = "https://purl.imsglobal.org/spec/lti-ags/scope/score";
constexpr const char* kLineItemMedia = "application/vnd.ims.lis.v2.lineitem+json";
constexpr const char* kContainerMedia = "application/vnd.ims.lis.v2.lineitemcontainer+json";
constexpr const char* kScoreMedia = "application/vnd.ims.lis.v1.score+json";

// What one attempt at the LMS came to.
struct Delivery {
  enum class Kind { retry, refused, expired_token } kind;
  std::string message;
  int retry_after_s = 0;
};

// 2026-12-22T10:31:05.123Z (AGS wants the timestamp with fractions of a second).
std::string iso_ms(std::int64_t ms) {
  const std::time_t s = static_cast<std::time_t>(ms / 1000);
  std::tm tm{};
  gmtime_r(&s, &tm);
  char buf[40];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
  char out[48];
  std::snprintf(out, sizeof out, "%s.%03dZ", buf, static_cast<int>(ms % 1000));
  return out;
}

std::string tag_of(std::int64_t assignment_id) { return lti_tag(assignment_id); }

// url with /scores inserted before its query (AGS §3.4: the score endpoint is the line item's).
std::string scores_url(const std::string& lineitem) {
  const auto q = lineitem.find('?');
  return q == std::string::npos ? lineitem + "/scores" : lineitem.substr(0, q) + "/scores" + lineitem.substr(q);
}

std::string with_query(const std::string& url, const std::string& query) {
  return url + (url.find('?') == std::string::npos ? "?" : "&") + query;
}

// Throws a Delivery for anything but 2xx.
void check(const IncomingResponse& r, const std::string& what) {
  if (r.status >= 200 && r.status < 300) return;
  const std::string text = what + " answered " + std::to_string(r.status) + ": " + body_excerpt(r.body, 200);
  if (r.status == 401) throw Delivery{Delivery::Kind::expired_token, text};
  if (r.status == 429 || r.status >= 500) {
    int after = 0;
    try {
      after = std::clamp(std::stoi(r.header("retry-after")), 0, 3600);
    } catch (const std::exception&) {
    }
    throw Delivery{Delivery::Kind::retry, text, after};
  }
  throw Delivery{Delivery::Kind::refused, text};
}

}  // namespace

ScoreOutbox::ScoreOutbox(Store& store, LtiTool& tool, std::function<void(const std::string&)> log)
    : store_(store), tool_(tool), log_(std::move(log)) {}

ScoreOutbox::~ScoreOutbox() { stop(); }

void ScoreOutbox::start() {
  if (thread_.joinable()) return;
  thread_ = std::thread([this] { run(); });
}

void ScoreOutbox::stop() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void ScoreOutbox::notify() {
  {
    std::lock_guard lock(mutex_);
    pending_ = true;
  }
  wake_.notify_all();
}

bool ScoreOutbox::enqueue(std::int64_t assignment_id, std::int64_t student_id, std::int64_t now_ms) {
  auto& courses = store_.courses();
  auto& lti = store_.lti();
  const auto a = courses.get_assignment(assignment_id);
  if (!a) return false;
  const auto ctx = lti.context_of_course(a->course_id);
  const auto who = lti.lti_identity(student_id);
  if (!ctx || !who) return false;
  const auto platform = lti.get_platform(ctx->platform_id);
  if (!platform || platform->issuer != who->first) return false;
  // The best final points of the student's submissions, as the gradebook CSV counts them.
  std::optional<double> best;
  const SubmissionRecord* best_submission = nullptr;
  const auto subs = courses.list_submissions(assignment_id, student_id);
  for (const auto& s : subs)
    if (auto fp = course_detail::final_points(s); fp && (!best || *fp > *best)) {
      best = fp;
      best_submission = &s;
    }
  if (!best) return false;
  const std::string comment = "maglev-lab: " + course_detail::points_text(*best) + " of " +
                              course_detail::points_text(a->max_points) + " points, attempt " +
                              std::to_string(best_submission->attempt) + " (rubric version " +
                              std::to_string(a->rubric_version) + ")";
  OutboxScore o;
  o.assignment_id = assignment_id;
  o.student_id = student_id;
  o.score = {{"userId", who->second},
             {"scoreGiven", *best},
             {"scoreMaximum", a->max_points},
             {"activityProgress", "Completed"},
             {"gradingProgress", "FullyGraded"},
             {"timestamp", iso_ms(now_ms)},
             {"comment", comment}};
  o.next_attempt_at_ms = now_ms;
  o.created_at_ms = now_ms;
  lti.enqueue_score(o);
  notify();
  return true;
}

void ScoreOutbox::send(const OutboxScore& o, std::int64_t now_ms) {
  auto& lti = store_.lti();
  const auto a = store_.courses().get_assignment(o.assignment_id);
  if (!a) throw Delivery{Delivery::Kind::refused, "the assignment is gone"};
  const auto ctx = lti.context_of_course(a->course_id);
  const auto platform = ctx ? lti.get_platform(ctx->platform_id) : std::nullopt;
  if (!platform) throw Delivery{Delivery::Kind::refused, "the course's LMS is no longer registered"};
  if (!ctx->lineitems_url) throw Delivery{Delivery::Kind::refused, "the LMS offered no grade service (AGS) for this course"};
  std::string token;
  try {
    token = tool_.access_token(*platform, {kLineItemScope, kScoreScope}, now_ms);
  } catch (const LtiError& e) {
    throw Delivery{Delivery::Kind::retry, e.what()};
  }
  auto call = [&](const OutgoingRequest& r, const std::string& what) {
    IncomingResponse res;
    try {
      res = tool_.http().send(r);
    } catch (const HttpClientError& e) {
      throw Delivery{Delivery::Kind::retry, what + ": " + e.what()};
    }
    return res;
  };
  auto line = lti.line_item(o.assignment_id, platform->id);
  if (!line) {
    // AGS §3.2: the line item of this assignment, by its tag, or a new one.
    const auto found = call({"GET", with_query(*ctx->lineitems_url, "tag=" + tag_of(o.assignment_id)),
                             {{"Authorization", "Bearer " + token}, {"Accept", kContainerMedia}}, ""},
                            "the LMS's line items");
    check(found, "the LMS's line items");
    json items = json::array();
    try {
      items = config::parse_json_text(found.body);
    } catch (const std::exception&) {
    }
    if (items.is_array())
      for (const auto& it : items)
        if (it.is_object() && it.value("tag", "") == tag_of(o.assignment_id) && it.contains("id") && it["id"].is_string())
          line = it["id"].get<std::string>();
    if (!line) {
      const json body = {{"scoreMaximum", a->max_points}, {"label", a->title}, {"tag", tag_of(o.assignment_id)},
                         {"resourceId", tag_of(o.assignment_id)}};
      const auto made = call({"POST", *ctx->lineitems_url,
                              {{"Authorization", "Bearer " + token}, {"Content-Type", kLineItemMedia}, {"Accept", kLineItemMedia}},
                              body.dump()},
                             "the LMS's new line item");
      check(made, "the LMS's new line item");
      json item;
      try {
        item = config::parse_json_text(made.body);
      } catch (const std::exception&) {
      }
      if (!item.is_object() || !item.contains("id") || !item["id"].is_string())
        throw Delivery{Delivery::Kind::refused, "the LMS made a line item without an id"};
      line = item["id"].get<std::string>();
    }
    lti.save_line_item(o.assignment_id, platform->id, *line);
  }
  const auto res = call({"POST", scores_url(*line), {{"Authorization", "Bearer " + token}, {"Content-Type", kScoreMedia}},
                         o.score.dump()},
                        "the LMS's score service");
  if (res.status == 409) return;   // it has a score with this timestamp already: a repeat, delivered
  check(res, "the LMS's score service");
}

int ScoreOutbox::send_due(std::int64_t now_ms) {
  auto& lti = store_.lti();
  int handled = 0;
  for (const auto& o : lti.due_scores(now_ms, 50)) {
    ++handled;
    const int attempts = o.attempts + 1;
    try {
      send(o, now_ms);
      lti.score_sent(o.id, now_ms);
    } catch (const Delivery& d) {
      if (d.kind == Delivery::Kind::refused) {
        lti.score_failed(o.id, attempts, d.message);
        if (log_) log_("score " + std::to_string(o.id) + " refused by the LMS: " + d.message);
        continue;
      }
      if (d.kind == Delivery::Kind::expired_token) {
        const auto a = store_.courses().get_assignment(o.assignment_id);
        if (const auto ctx = a ? lti.context_of_course(a->course_id) : std::nullopt) tool_.forget_tokens(ctx->platform_id);
      }
      const int backoff = std::min(kMaxBackoffS, 1 << std::min(attempts - 1, 16));
      const int wait_s = std::max(backoff, d.retry_after_s);
      lti.score_deferred(o.id, attempts, now_ms + wait_s * 1000LL, d.message);
    } catch (const std::exception& e) {
      lti.score_deferred(o.id, attempts, now_ms + kMaxBackoffS * 1000LL, e.what());
    }
  }
  return handled;
}

void ScoreOutbox::run() {
  name_this_thread("mlab-scores");
  int handled = 1;
  for (;;) {
    {
      std::unique_lock lock(mutex_);
      auto wait = std::chrono::milliseconds(1000);
      try {
        if (const auto due = store_.lti().next_score_due_ms())
          wait = std::clamp(std::chrono::milliseconds(*due - std::chrono::duration_cast<std::chrono::milliseconds>(
                                                                  std::chrono::system_clock::now().time_since_epoch())
                                                                  .count()),
                            std::chrono::milliseconds(handled == 0 ? 200 : 0), std::chrono::milliseconds(1000));
      } catch (const std::exception&) {
      }
      wake_.wait_for(lock, wait, [&] { return stop_ || pending_; });
      if (stop_) return;
      pending_ = false;
    }
    try {
      const auto now = std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
      handled = send_due(now);   // nothing due after all: the next pass waits a little
    } catch (const std::exception& e) {
      handled = 0;
      if (log_) log_(std::string("score outbox: ") + e.what());
    }
  }
}

}  // namespace maglev::server
