// The course routes of the lab's API (see App::routes() in api.cpp for the list, and
// docs/grading.md for their meaning and access rules): courses and enrolments, assignments with
// their grading spec, submissions graded by the job runner (grading_jobs.h), overrides,
// regrades, job status and the gradebook export (CSV for Moodle or Canvas).
//
// Access: a resource the caller may not see is 404 (ids do not leak); a route of the wrong role
// is 403. The teacher of a course is its instructor (the creator) or an admin. Students never
// get an assignment's hidden plants nor an instructor's view of a grade.
#include "api_util.h"

#include "maglev/grading/grader.h"
#include "maglev/server/course_store.h"
#include "maglev/server/grading_jobs.h"

#include <sodium.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>

namespace maglev::server {

namespace {

constexpr std::size_t kMaxNameLength = 200;
constexpr std::size_t kMaxCommentLength = 4000;
constexpr std::size_t kMaxEnrolList = 2000;

// 8 characters of an alphabet without look-alikes (0/O, 1/I/L).
std::string new_join_code() {
  static constexpr char alphabet[] = "ABCDEFGHJKMNPQRSTUVWXYZ23456789";
  constexpr std::uint32_t n = sizeof(alphabet) - 1;
  std::string code;
  for (int i = 0; i < 8; ++i) code += alphabet[randombytes_uniform(n)];
  return code;
}

std::string iso_utc(std::int64_t ms) {
  const std::time_t t = static_cast<std::time_t>(ms / 1000);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string points_text(double p) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.2f", p);
  std::string s = buf;
  while (!s.empty() && s.back() == '0') s.pop_back();
  if (!s.empty() && s.back() == '.') s.pop_back();
  return s;
}

HttpError bad(std::string message) { return HttpError{http::status::bad_request, std::move(message)}; }
HttpError not_found(const std::string& what) { return HttpError{http::status::not_found, what + " not found"}; }

const User& need_instructor(const User& u) {
  if (u.role == Role::student) throw HttpError{http::status::forbidden, "this needs the instructor role"};
  return u;
}

bool is_teacher(const User& u, const Course& c) {
  return u.role == Role::admin || (u.role == Role::instructor && c.instructor_id == u.id);
}

std::string name_field(const json& body, const char* key, const std::string& what) {
  std::string name = string_field(body, key, what);
  if (name.empty() || name.size() > kMaxNameLength)
    throw bad(what + "." + key + ": must be 1 to " + std::to_string(kMaxNameLength) + " characters");
  return name;
}

// Absent: nullopt; null: "none"; else an integer ≥ minimum.
std::optional<std::optional<std::int64_t>> nullable_int(const json& body, const char* key, std::int64_t minimum) {
  if (!body.contains(key)) return std::nullopt;
  const json& v = body[key];
  if (v.is_null()) return std::optional<std::int64_t>{};
  if (!v.is_number_integer() || v.get<std::int64_t>() < minimum)
    throw bad(std::string("body.") + key + " = " + config::short_dump(v) + ": must be null or an integer >= " + std::to_string(minimum));
  return std::optional<std::int64_t>{v.get<std::int64_t>()};
}

json optional_json(const std::optional<std::int64_t>& v) { return v ? json(*v) : json(nullptr); }

json course_json(const Course& c, bool teacher) {
  json j = {{"id", c.id},
            {"name", c.name},
            {"instructor_id", c.instructor_id},
            {"instructor", c.instructor},
            {"created_at_ms", c.created_at_ms},
            {"student_count", c.student_count}};
  if (teacher) j["join_code"] = c.join_code;
  return j;
}

// The spec without its hidden plants: what a student may see.
json student_spec(const json& spec) {
  json s = spec;
  std::size_t hidden = 0;
  if (s.is_object() && s.contains("hidden_plants")) {
    if (s["hidden_plants"].is_array()) hidden = s["hidden_plants"].size();
    s.erase("hidden_plants");
  }
  s["hidden_plant_count"] = hidden;
  return s;
}

json assignment_json(const AssignmentRecord& a, bool teacher) {
  json j = {{"id", a.id},
            {"course_id", a.course_id},
            {"title", a.title},
            {"student_spec", student_spec(a.spec)},
            {"deadline_ms", optional_json(a.deadline_ms)},
            {"attempt_limit", optional_json(a.attempt_limit)},
            {"rig_required", a.rig_required},
            {"rubric_version", a.rubric_version},
            {"created_at_ms", a.created_at_ms},
            {"updated_at_ms", a.updated_at_ms},
            {"max_points", a.max_points}};
  if (teacher) j["spec"] = a.spec;
  return j;
}

std::optional<double> final_points(const SubmissionRecord& s) {
  if (s.override_) return s.override_->points;
  if (s.grade) return s.grade->points;
  return std::nullopt;
}

json submission_json(const SubmissionRecord& s, const AssignmentRecord& a, bool teacher) {
  const auto fp = final_points(s);
  json j = {{"id", s.id},
            {"assignment_id", s.assignment_id},
            {"student_id", s.student_id},
            {"student", s.student},
            {"attempt", s.attempt},
            {"source", s.source},
            {"controller", s.controller},
            {"submitted_at_ms", s.submitted_at_ms},
            {"status", s.status},
            {"grade", s.grade ? (teacher ? s.grade->grade : s.grade->student_view) : json(nullptr)},
            {"rubric_version", s.grade ? s.grade->rubric_version : a.rubric_version},
            {"override", s.override_ ? json{{"points", s.override_->points},
                                            {"comment", s.override_->comment},
                                            {"by", s.override_->by},
                                            {"at_ms", s.override_->at_ms}}
                                     : json(nullptr)},
            {"final_points", fp ? json(*fp) : json(nullptr)},
            {"max_points", s.grade ? s.grade->max_points : a.max_points},
            {"software_version", s.grade ? json(s.grade->software_version) : json(nullptr)},
            {"error", s.error}};
  return j;
}

json job_json(const JobRecord& j, GradingJobs* runner) {
  std::int64_t done = j.done, total = j.total;
  if (runner && j.status == "running")
    if (auto live = runner->live_progress(j.id)) {
      done = live->done;
      total = live->total;
    }
  int percent = 0;
  if (j.status == "done") percent = 100;
  else if (total > 0) percent = static_cast<int>(std::min<std::int64_t>(100, done * 100 / total));
  return {{"id", j.id},
          {"kind", j.kind},
          {"assignment_id", j.assignment_id},
          {"status", j.status},
          {"done", done},
          {"total", total},
          {"percent", percent},
          {"error", j.status == "failed" ? json(j.error) : json(nullptr)},
          {"submission_count", j.submission_ids.size()},
          {"created_at_ms", j.created_at_ms},
          {"started_at_ms", optional_json(j.started_at_ms)},
          {"finished_at_ms", optional_json(j.finished_at_ms)}};
}

// One CSV field, always quoted (RFC 4180: a quote inside is doubled).
std::string csv_field(const std::string& text) {
  std::string out = "\"";
  for (char c : text) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

std::string csv_row(const std::vector<std::string>& fields) {
  std::string out;
  for (std::size_t i = 0; i < fields.size(); ++i) out += (i ? "," : "") + csv_field(fields[i]);
  return out + "\r\n";
}

}  // namespace

std::optional<Response> App::dispatch_courses(Call& call) {
  if (!call.route) return std::nullopt;
  const std::string& pat = call.route->pattern;
  auto starts = [&](const char* prefix) { return pat.rfind(prefix, 0) == 0; };
  if (!starts("/api/courses") && !starts("/api/assignments") && !starts("/api/submissions") && !starts("/api/jobs"))
    return std::nullopt;

  const Request& req = call.req;
  const auto m = req.method();
  using v = http::verb;
  const User& u = call.need_user();
  CourseStore& courses = store_.courses();
  const std::int64_t now = unix_ms();
  auto ok = [&](const json& body, http::status status = http::status::ok) { return json_response(req, status, body); };
  auto empty_body = [&] {
    if (!req.body().empty()) object_with(parse_body(req), {}, "body");
  };
  auto wake_jobs = [&] {
    if (grading_jobs_) grading_jobs_->notify();
  };

  // The course of {id}, for its teacher only (students: 403, other instructors: 404).
  auto teacher_course = [&](std::int64_t id) {
    need_instructor(u);
    auto c = courses.get_course(id);
    if (!c || !is_teacher(u, *c)) throw not_found("course");
    return *c;
  };
  // The course of {id} for its teacher or an enrolled student; sets *teacher.
  auto visible_course = [&](std::int64_t id, bool* teacher) {
    auto c = courses.get_course(id);
    if (!c) throw not_found("course");
    *teacher = is_teacher(u, *c);
    if (!*teacher && !(u.role == Role::student && courses.is_enrolled(c->id, u.id))) throw not_found("course");
    return *c;
  };
  auto assignment_of = [&](const std::string& id_text) {
    auto a = courses.get_assignment(parse_id(id_text, "assignment"));
    if (!a) throw not_found("assignment");
    return *a;
  };
  // The assignment for its course's teacher only.
  auto teacher_assignment = [&](const std::string& id_text) {
    need_instructor(u);
    auto a = assignment_of(id_text);
    auto c = courses.get_course(a.course_id);
    if (!c || !is_teacher(u, *c)) throw not_found("assignment");
    return std::pair{a, *c};
  };
  auto parse_spec = [&](const json& spec) {
    try {
      return grading::parse_assignment(spec);
    } catch (const grading::GradingError& e) {
      throw HttpError{http::status::bad_request, std::string("body.spec: ") + e.what(), e.to_json()["issues"]};
    }
  };

  // ---- courses
  if (pat == "/api/courses" && m == v::post) {
    need_instructor(u);
    const json body = object_with(parse_body(req), {"name"}, "body");
    const std::string name = name_field(body, "name", "body");
    const auto id = courses.create_course(name, u.id, new_join_code, now);
    auto res = ok(course_json(*courses.get_course(id), true), http::status::created);
    res.set(http::field::location, "/api/courses/" + std::to_string(id));
    return res;
  }
  if (pat == "/api/courses") {
    std::vector<Course> list;
    if (u.role == Role::student) list = courses.list_courses(std::nullopt, u.id);
    else if (u.role == Role::instructor) list = courses.list_courses(u.id, std::nullopt);
    else list = courses.list_courses(std::nullopt, std::nullopt);
    json out = json::array();
    for (const auto& c : list) out.push_back(course_json(c, is_teacher(u, c)));
    return ok({{"courses", out}});
  }
  if (pat == "/api/courses/join") {
    if (u.role != Role::student)
      throw HttpError{http::status::forbidden, "only students join courses with a code (an instructor enrols students by name)"};
    const json body = object_with(parse_body(req), {"join_code"}, "body");
    std::string code = string_field(body, "join_code", "body");
    // Join codes are guessable only by trying: wrong ones slow the next tries down (429).
    const std::string key = "join\n" + std::to_string(u.id);
    const auto t = std::chrono::steady_clock::now();
    if (const double wait = join_throttle_.wait_s(key, t); wait > 0) {
      const int s = std::max(1, static_cast<int>(std::ceil(wait)));
      throw HttpError{http::status::too_many_requests,
                      "too many wrong join codes; try again in " + std::to_string(s) + " s", nullptr, s};
    }
    code.erase(std::remove_if(code.begin(), code.end(), [](char c) { return c == ' ' || c == '-'; }), code.end());
    std::transform(code.begin(), code.end(), code.begin(), [](char c) { return static_cast<char>(std::toupper(static_cast<unsigned char>(c))); });
    auto c = code.empty() || code.size() > 32 ? std::nullopt : courses.find_course_by_join_code(code);
    if (!c) {
      join_throttle_.failed(key, {options_.join_code_free_failures, options_.login_max_delay_s}, t);
      throw HttpError{http::status::not_found, "no course has the join code " + echoed(code, 32)};
    }
    join_throttle_.succeeded(key);
    courses.enrol(c->id, u.id, now);
    return ok(course_json(*courses.get_course(c->id), false));
  }
  if (pat == "/api/courses/{id}" && m == v::get) {
    bool teacher = false;
    const Course c = visible_course(parse_id(call.params["id"], "course"), &teacher);
    json j = course_json(c, teacher);
    if (teacher) {
      json students = json::array();
      for (const auto& s : courses.course_students(c.id)) students.push_back({{"id", s.id}, {"username", s.username}});
      j["students"] = students;
    }
    return ok(j);
  }
  if (pat == "/api/courses/{id}") {   // PATCH
    const Course c = teacher_course(parse_id(call.params["id"], "course"));
    const json body = object_with(parse_body(req), {"name"}, "body");
    courses.rename_course(c.id, name_field(body, "name", "body"));
    return ok(course_json(*courses.get_course(c.id), true));
  }
  if (pat == "/api/courses/{id}/join-code") {
    const Course c = teacher_course(parse_id(call.params["id"], "course"));
    empty_body();
    courses.rotate_join_code(c.id, new_join_code);
    return ok(course_json(*courses.get_course(c.id), true));
  }
  if (pat == "/api/courses/{id}/students") {
    const Course c = teacher_course(parse_id(call.params["id"], "course"));
    const json body = object_with(parse_body(req), {"usernames"}, "body");
    if (!body.contains("usernames") || !body["usernames"].is_array())
      throw bad("body.usernames: an array of user names is required");
    if (body["usernames"].size() > kMaxEnrolList)
      throw bad("body.usernames: at most " + std::to_string(kMaxEnrolList) + " names at once");
    json enrolled = json::array(), unknown = json::array(), not_students = json::array();
    for (std::size_t i = 0; i < body["usernames"].size(); ++i) {
      const json& n = body["usernames"][i];
      if (!n.is_string()) throw bad("body.usernames[" + std::to_string(i) + "]: must be a string");
      std::string name = n.get<std::string>();
      const auto b = name.find_first_not_of(" \t\r\n");
      const auto e = name.find_last_not_of(" \t\r\n");
      if (b == std::string::npos) continue;
      name = name.substr(b, e - b + 1);
      auto user = store_.find_user(name);
      if (!user) unknown.push_back(name);
      else if (user->role != Role::student) not_students.push_back(name);
      else {
        courses.enrol(c.id, user->id, now);
        enrolled.push_back(name);
      }
    }
    return ok({{"enrolled", enrolled}, {"unknown", unknown}, {"not_students", not_students},
               {"course", course_json(*courses.get_course(c.id), true)}});
  }
  if (pat == "/api/courses/{id}/students/{user_id}") {   // DELETE
    const Course c = teacher_course(parse_id(call.params["id"], "course"));
    const auto uid = parse_id(call.params["user_id"], "student");
    if (!courses.unenrol(c.id, uid)) throw not_found("student of this course");
    return ok({{"removed", uid}, {"course", course_json(*courses.get_course(c.id), true)}});
  }
  if (pat == "/api/courses/{id}/students/{user_id}/runs") {
    const Course c = teacher_course(parse_id(call.params["id"], "course"));
    const auto uid = parse_id(call.params["user_id"], "student");
    if (!courses.is_enrolled(c.id, uid)) throw not_found("student of this course");
    RunQuery q;
    q.owner_id = uid;
    q.limit = 1000;
    const RunPage page = store_.list_runs(q);
    json out = json::array();
    for (const auto& r : page.runs) out.push_back(run_summary_json(r));
    return ok({{"runs", out}, {"total", page.total}});
  }
  if (pat == "/api/courses/{id}/students/{user_id}/submissions") {
    const Course c = teacher_course(parse_id(call.params["id"], "course"));
    const auto uid = parse_id(call.params["user_id"], "student");
    json out = json::array();
    std::map<std::int64_t, AssignmentRecord> assignments;
    for (const auto& a : courses.list_assignments(c.id)) assignments[a.id] = a;
    for (const auto& s : courses.student_submissions(c.id, uid)) out.push_back(submission_json(s, assignments[s.assignment_id], true));
    return ok({{"submissions", out}});
  }

  // ---- assignments
  if (pat == "/api/courses/{id}/assignments" && m == v::post) {
    const Course c = teacher_course(parse_id(call.params["id"], "course"));
    const json body = object_with(parse_body(req), {"title", "spec", "deadline_ms", "attempt_limit", "rig_required"}, "body");
    AssignmentRecord a;
    a.course_id = c.id;
    a.title = name_field(body, "title", "body");
    if (!body.contains("spec")) throw bad("body.spec: the grading spec is required (docs/grading.md)");
    a.max_points = parse_spec(body["spec"]).max_points();
    a.spec = body["spec"];
    if (auto d = nullable_int(body, "deadline_ms", 0)) a.deadline_ms = *d;
    if (auto l = nullable_int(body, "attempt_limit", 1)) a.attempt_limit = *l;
    if (body.contains("rig_required")) {
      if (!body["rig_required"].is_boolean()) throw bad("body.rig_required: must be true or false");
      a.rig_required = body["rig_required"].get<bool>();
    }
    a.created_at_ms = a.updated_at_ms = now;
    const auto id = courses.create_assignment(a);
    auto res = ok(assignment_json(*courses.get_assignment(id), true), http::status::created);
    res.set(http::field::location, "/api/assignments/" + std::to_string(id));
    return res;
  }
  if (pat == "/api/courses/{id}/assignments") {
    bool teacher = false;
    const Course c = visible_course(parse_id(call.params["id"], "course"), &teacher);
    json out = json::array();
    for (const auto& a : courses.list_assignments(c.id)) {
      json j = assignment_json(a, teacher);
      if (!teacher) j["attempts_used"] = courses.count_attempts(a.id, u.id);
      out.push_back(std::move(j));
    }
    return ok({{"assignments", out}});
  }
  if (pat == "/api/assignments/{id}" && m == v::get) {
    const AssignmentRecord a = assignment_of(call.params["id"]);
    bool teacher = false;
    try {
      visible_course(a.course_id, &teacher);
    } catch (const HttpError&) {
      throw not_found("assignment");
    }
    json j = assignment_json(a, teacher);
    if (!teacher) j["attempts_used"] = courses.count_attempts(a.id, u.id);
    return ok(j);
  }
  if (pat == "/api/assignments/{id}" && m == v::put) {
    const auto [a, c] = teacher_assignment(call.params["id"]);
    const json body = object_with(parse_body(req), {"title", "spec", "deadline_ms", "attempt_limit", "rig_required"}, "body");
    AssignmentUpdate up;
    up.now_ms = now;
    if (body.contains("title")) up.title = name_field(body, "title", "body");
    if (body.contains("spec")) {
      up.max_points = parse_spec(body["spec"]).max_points();
      // the same spec again is no rubric change: the version stays
      if (body["spec"] != a.spec) up.spec = body["spec"];
    }
    up.deadline_ms = nullable_int(body, "deadline_ms", 0);
    up.attempt_limit = nullable_int(body, "attempt_limit", 1);
    if (body.contains("rig_required")) {
      if (!body["rig_required"].is_boolean()) throw bad("body.rig_required: must be true or false");
      up.rig_required = body["rig_required"].get<bool>();
    }
    courses.update_assignment(a.id, up);
    return ok(assignment_json(*courses.get_assignment(a.id), true));
  }
  if (pat == "/api/assignments/{id}") {   // DELETE
    const auto [a, c] = teacher_assignment(call.params["id"]);
    empty_body();
    courses.delete_assignment(a.id);
    return ok({{"deleted", a.id}});
  }

  // ---- submissions
  if (pat == "/api/assignments/{id}/submissions" && m == v::post) {
    const AssignmentRecord a = assignment_of(call.params["id"]);
    auto c = courses.get_course(a.course_id);
    if (!c) throw not_found("assignment");
    if (u.role != Role::student || !courses.is_enrolled(c->id, u.id)) {
      if (is_teacher(u, *c))
        throw HttpError{http::status::forbidden, "only students enrolled in the course submit to its assignments"};
      throw not_found("assignment");
    }
    const json body = object_with(parse_body(req), {"run_id", "controller", "document"}, "body");
    if (body.size() != 1) throw bad("body: exactly one of run_id, controller or document is required");
    if (a.deadline_ms && now > *a.deadline_ms)
      throw bad("the deadline has passed: submissions to '" + a.title + "' closed at " + iso_utc(*a.deadline_ms) +
                " (deadline_ms " + std::to_string(*a.deadline_ms) + ")");
    const auto used = courses.count_attempts(a.id, u.id);
    auto limit_error = [&] {
      return bad("attempt limit reached: all " + std::to_string(*a.attempt_limit) + " attempts at '" + a.title +
                 "' are used");
    };
    if (a.attempt_limit && used >= *a.attempt_limit) throw limit_error();
    if (const auto pending = courses.count_pending_submissions(u.id); pending >= options_.max_queued_submissions_per_user)
      throw HttpError{http::status::too_many_requests,
                      "you have " + std::to_string(pending) + " submissions waiting for grading (max_queued_submissions_per_user = " +
                          std::to_string(options_.max_queued_submissions_per_user) + "); submit again once they are graded",
                      nullptr, 10};
    json source, submission;
    if (body.contains("run_id")) {
      if (!body["run_id"].is_number_integer()) throw bad("body.run_id: must be an integer");
      const auto run_id = body["run_id"].get<std::int64_t>();
      auto run = store_.get_run(run_id);
      if (!run || run->summary.owner_id != u.id)
        throw bad("body.run_id = " + std::to_string(run_id) + ": not one of your runs");
      if (a.rig_required) {
        if (run->summary.rig.rfind("sim:", 0) == 0)
          throw bad("this assignment requires a completed run on a physical rig: run " + std::to_string(run_id) +
                    " ran on the simulated rig " + run->summary.rig);
        if (run->summary.outcome != "completed")
          throw bad("this assignment requires a completed run on a physical rig: run " + std::to_string(run_id) +
                    " is " + run->summary.outcome + ", not completed");
      }
      source = {{"run_id", run_id}};
      submission = run->document;
    } else {
      if (a.rig_required)
        throw bad("this assignment requires a completed run on a physical rig: submit {\"run_id\": N} of such a run, "
                  "not a controller or document");
      const bool document = body.contains("document");
      submission = document ? body["document"] : body["controller"];
      if (!submission.is_object()) throw bad(std::string("body.") + (document ? "document" : "controller") + ": must be a JSON object");
      source = document ? json{{"document", true}} : json{{"controller", true}};
    }
    json controller;
    try {
      controller = grading::submitted_controller(grading::parse_assignment(a.spec), submission);
    } catch (const grading::GradingError& e) {
      throw HttpError{http::status::bad_request, e.what(), e.to_json()["issues"]};
    }
    NewSubmission n;
    n.assignment_id = a.id;
    n.student_id = u.id;
    n.source = source;
    n.submission = submission;
    n.controller = controller;
    n.now_ms = now;
    n.attempt_limit = a.attempt_limit;
    const auto created = courses.create_submission(n);
    if (!created) throw limit_error();
    wake_jobs();
    const auto s = courses.get_submission(created->submission_id);
    const auto j = courses.get_job(created->job_id);
    auto res = ok({{"submission", submission_json(*s, a, false)}, {"job", job_json(*j, grading_jobs_)}},
                  http::status::accepted);
    res.set(http::field::location, "/api/submissions/" + std::to_string(created->submission_id));
    return res;
  }
  if (pat == "/api/assignments/{id}/submissions") {
    const AssignmentRecord a = assignment_of(call.params["id"]);
    auto c = courses.get_course(a.course_id);
    if (!c) throw not_found("assignment");
    const bool teacher = is_teacher(u, *c);
    if (!teacher && !(u.role == Role::student && courses.is_enrolled(c->id, u.id))) throw not_found("assignment");
    json out = json::array();
    for (const auto& s : courses.list_submissions(a.id, teacher ? std::nullopt : std::optional(u.id)))
      out.push_back(submission_json(s, a, teacher));
    return ok({{"submissions", out}});
  }
  if (pat == "/api/assignments/{id}/regrade") {
    const auto [a, c] = teacher_assignment(call.params["id"]);
    empty_body();
    const auto id = courses.create_regrade_job(a.id, u.id, now);
    wake_jobs();
    auto res = ok({{"job", job_json(*courses.get_job(id), grading_jobs_)}}, http::status::accepted);
    res.set(http::field::location, "/api/jobs/" + std::to_string(id));
    return res;
  }
  if (pat == "/api/assignments/{id}/grades.csv") {
    const auto [a, c] = teacher_assignment(call.params["id"]);
    std::string format = "moodle";
    for (const auto& [k, val] : call.query) {
      if (k != "format") throw bad("query " + config::excerpt(k) + ": unknown parameter (accepted: format)");
      if (val != "moodle" && val != "canvas") throw bad("query format = " + echoed(val) + ": must be moodle or canvas");
      format = val;
    }
    // The best final grade of each enrolled student (an override counts as given).
    std::map<std::int64_t, double> best;
    for (const auto& s : courses.list_submissions(a.id, std::nullopt))
      if (auto fp = final_points(s)) {
        auto [it, inserted] = best.emplace(s.student_id, *fp);
        if (!inserted) it->second = std::max(it->second, *fp);
      }
    std::string out;
    if (format == "moodle") out += csv_row({"Username", a.title});
    else {
      out += csv_row({"Student", "ID", "SIS User ID", "SIS Login ID", "Section", a.title});
      out += csv_row({"Points Possible", "", "", "", "", points_text(a.max_points)});
    }
    for (const auto& s : courses.course_students(c.id)) {
      const auto it = best.find(s.id);
      const std::string grade = it == best.end() ? "" : points_text(it->second);
      if (format == "moodle") out += csv_row({s.username, grade});
      else out += csv_row({s.username, "", "", s.username, c.name, grade});
    }
    auto res = make_response(req, http::status::ok, std::move(out), "text/csv; charset=utf-8");
    res.set(http::field::content_disposition,
            "attachment; filename=\"assignment-" + std::to_string(a.id) + "-" + format + ".csv\"");
    return res;
  }
  if (pat == "/api/submissions/{id}") {
    auto s = courses.get_submission(parse_id(call.params["id"], "submission"));
    if (!s) throw not_found("submission");
    auto a = courses.get_assignment(s->assignment_id);
    auto c = a ? courses.get_course(a->course_id) : std::nullopt;
    if (!a || !c) throw not_found("submission");
    const bool teacher = is_teacher(u, *c);
    if (!teacher && s->student_id != u.id) throw not_found("submission");
    json j = submission_json(*s, *a, teacher);
    if (teacher) {
      json grades = json::array(), overrides = json::array();
      for (const auto& g : courses.grade_history(s->id))
        grades.push_back({{"id", g.id}, {"job_id", optional_json(g.job_id)}, {"rubric_version", g.rubric_version},
                          {"points", g.points}, {"max_points", g.max_points}, {"software_version", g.software_version},
                          {"graded_at_ms", g.graded_at_ms}});
      for (const auto& o : courses.override_history(s->id))
        overrides.push_back({{"points", o.points}, {"comment", o.comment}, {"by", o.by}, {"at_ms", o.at_ms}});
      j["history"] = {{"grades", grades}, {"overrides", overrides}};
    }
    return ok(j);
  }
  if (pat == "/api/submissions/{id}/override") {
    need_instructor(u);
    auto s = courses.get_submission(parse_id(call.params["id"], "submission"));
    if (!s) throw not_found("submission");
    auto a = courses.get_assignment(s->assignment_id);
    auto c = a ? courses.get_course(a->course_id) : std::nullopt;
    if (!a || !c || !is_teacher(u, *c)) throw not_found("submission");
    const json body = object_with(parse_body(req), {"points", "comment"}, "body");
    if (!body.contains("points") || !body["points"].is_number() || !std::isfinite(body["points"].get<double>()) ||
        body["points"].get<double>() < 0 || body["points"].get<double>() > a->max_points)
      throw bad("body.points" + (body.contains("points") ? " = " + config::short_dump(body["points"]) : std::string()) +
                ": a number in [0, " + points_text(a->max_points) + "] (the assignment's max_points) is required");
    std::string comment = body.contains("comment") && body["comment"].is_string() ? body["comment"].get<std::string>() : "";
    if (comment.find_first_not_of(" \t\r\n") == std::string::npos)
      throw bad("body.comment: a comment saying why is required with an override");
    if (comment.size() > kMaxCommentLength) throw bad("body.comment: at most " + std::to_string(kMaxCommentLength) + " characters");
    courses.add_override(s->id, body["points"].get<double>(), comment, u.id, now);
    return ok(submission_json(*courses.get_submission(s->id), *a, true));
  }

  // ---- jobs
  if (pat == "/api/jobs/{id}") {
    auto j = courses.get_job(parse_id(call.params["id"], "job"));
    if (!j) throw not_found("job");
    auto a = courses.get_assignment(j->assignment_id);
    auto c = a ? courses.get_course(a->course_id) : std::nullopt;
    if (!a || !c) throw not_found("job");
    const bool own = u.role == Role::student && j->kind == "grade" && j->created_by == u.id;
    if (!own && !is_teacher(u, *c)) throw not_found("job");
    return ok(job_json(*j, grading_jobs_));
  }
  return std::nullopt;
}

}  // namespace maglev::server
