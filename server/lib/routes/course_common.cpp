// Helpers of the course, assignment and job routes (course_routes.cpp, assignment_routes.cpp,
// job_routes.cpp): the JSON of each record, who may see what, and the fields they read.
#include "course_common.h"

#include "maglev/server/grading_jobs.h"
#include "maglev/server/lti_store.h"

#include <sodium.h>

#include <algorithm>
#include <cstdio>
#include <ctime>

namespace maglev::server::course_detail {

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

std::optional<CourseRole> staff_role(CourseStore& courses, const User& u, const Course& c) {
  if (u.role == Role::admin || c.instructor_id == u.id) return CourseRole::instructor;
  return courses.course_staff_role(c.id, u.id);
}

bool is_teacher(CourseStore& courses, const User& u, const Course& c) {
  return staff_role(courses, u, c) == CourseRole::instructor;
}

bool is_staff(CourseStore& courses, const User& u, const Course& c) { return staff_role(courses, u, c).has_value(); }

void need_staff_of_some_course(CourseStore& courses, const User& u) {
  if (u.role == Role::student && courses.staff_courses(u.id).empty())
    throw HttpError{http::status::forbidden, "this needs the instructor role"};
}

namespace {

// Refuses a user whose role in the course is below `needed` (see teacher_course).
void need_staff(CourseStore& courses, const User& u, const Course* c, CourseRole needed, const char* what) {
  const auto role = c ? staff_role(courses, u, *c) : std::nullopt;
  if (!role) {
    if (u.role == Role::student) throw HttpError{http::status::forbidden, "this needs the instructor role"};
    throw not_found(what);
  }
  if (needed == CourseRole::instructor && *role == CourseRole::assistant)
    throw HttpError{http::status::forbidden, "teaching assistants read and grade; changing the course or its "
                                             "assignments needs one of its instructors"};
}

}  // namespace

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

json course_view(Lab& lab, const User& u, const Course& c) {
  const auto role = staff_role(lab.store.courses(), u, c);
  json j = course_json(c, role.has_value());
  j["my_role"] = !role ? "student" : *role == CourseRole::instructor ? "instructor" : "assistant";
  const auto name = lab.store.lti().lti_name(c.instructor_id);   // the LMS's name of an instructor it made
  j["instructor_name"] = name ? json(*name) : json(c.instructor);
  const auto ctx = lab.store.lti().context_of_course(c.id);
  j["lms"] = ctx ? json{{"title", ctx->title}, {"roster_sync", ctx->memberships_url.has_value()},
                        {"grade_sync", ctx->lineitems_url.has_value()}}
                 : json(nullptr);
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
  return job_json(j, runner && j.status == "running" ? runner->live_progress(j.id) : std::nullopt);
}

json job_json(const JobRecord& j, const std::optional<GradingJobs::Progress>& live) {
  std::int64_t done = j.done, total = j.total;
  if (live && j.status == "running" && live->done >= done) {   // the fresher, and never below the stored tenth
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

Course teacher_course(CourseStore& courses, const User& u, std::int64_t id, CourseRole needed) {
  auto c = courses.get_course(id);
  need_staff(courses, u, c ? &*c : nullptr, needed, "course");
  return *c;
}

Course visible_course(CourseStore& courses, const User& u, std::int64_t id, bool* staff) {
  auto c = courses.get_course(id);
  if (!c) throw not_found("course");
  *staff = is_staff(courses, u, *c);
  if (!*staff && !courses.is_enrolled(c->id, u.id)) throw not_found("course");
  return *c;
}

AssignmentRecord assignment_of(CourseStore& courses, const std::string& id_text) {
  auto a = courses.get_assignment(parse_id(id_text, "assignment"));
  if (!a) throw not_found("assignment");
  return *a;
}

std::pair<AssignmentRecord, Course> teacher_assignment(CourseStore& courses, const User& u, const std::string& id_text,
                                                       CourseRole needed) {
  need_staff_of_some_course(courses, u);
  auto a = assignment_of(courses, id_text);
  auto c = courses.get_course(a.course_id);
  need_staff(courses, u, c ? &*c : nullptr, needed, "assignment");
  return {a, *c};
}

grading::Assignment parse_spec(const json& spec) {
  try {
    return grading::parse_assignment(spec);
  } catch (const grading::GradingError& e) {
    throw HttpError{http::status::bad_request, std::string("body.spec: ") + e.what(), e.to_json()["issues"]};
  }
}

}  // namespace maglev::server::course_detail
