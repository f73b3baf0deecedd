// Courses and enrolments (docs/grading.md): create, list, join with a code, rename, rotate the
// code, enrol and remove students, and a student's runs and submissions for the teacher.
#include "course_common.h"

#include "maglev/server/lti_store.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>

namespace maglev::server {
namespace {

std::int64_t course_id(const Call& call) { return parse_id(call.params.at("id"), "course"); }

Answer create_course(Lab& lab, Call& call) {
  const User& u = need_instructor(call.need_user());
  CourseStore& courses = lab.store.courses();
  const json body = object_with(parse_body(call.req), {"name"}, "body");
  const std::string name = name_field(body, "name", "body");
  const auto id = courses.create_course(name, u.id, new_join_code, unix_ms());
  auto res = reply(call, course_view(lab, u, *courses.get_course(id)), http::status::created);
  res.set(http::field::location, "/api/courses/" + std::to_string(id));
  return res;
}

Answer list_courses(Lab& lab, Call& call) {
  const User& u = call.need_user();
  CourseStore& courses = lab.store.courses();
  std::vector<Course> list;
  if (u.role == Role::admin) {
    list = courses.list_courses(std::nullopt, std::nullopt);
  } else {
    // the courses the user teaches or assists in (an LTI launch can make a student account
    // staff of its course), then those it is enrolled in
    list = courses.staff_courses(u.id);
    for (auto& c : courses.list_courses(std::nullopt, u.id))
      if (std::none_of(list.begin(), list.end(), [&](const Course& o) { return o.id == c.id; })) list.push_back(std::move(c));
  }
  json out = json::array();
  for (const auto& c : list) out.push_back(course_view(lab, u, c));
  return reply(call, {{"courses", out}});
}

// Join codes are guessable only by trying: wrong ones slow the next tries down (429).
Answer join_course(Lab& lab, Call& call) {
  const User& u = call.need_user();
  CourseStore& courses = lab.store.courses();
  if (u.role != Role::student)
    throw HttpError{http::status::forbidden, "only students join courses with a code (an instructor enrols students by name)"};
  const json body = object_with(parse_body(call.req), {"join_code"}, "body");
  std::string code = string_field(body, "join_code", "body");
  const std::string key = "join\n" + std::to_string(u.id);
  const auto t = std::chrono::steady_clock::now();
  if (const double wait = lab.join_throttle.wait_s(key, t); wait > 0) {
    const int s = std::max(1, static_cast<int>(std::ceil(wait)));
    throw HttpError{http::status::too_many_requests, "too many wrong join codes; try again in " + std::to_string(s) + " s",
                    nullptr, s};
  }
  code.erase(std::remove_if(code.begin(), code.end(), [](char c) { return c == ' ' || c == '-'; }), code.end());
  std::transform(code.begin(), code.end(), code.begin(),
                 [](char c) { return static_cast<char>(std::toupper(static_cast<unsigned char>(c))); });
  auto c = code.empty() || code.size() > 32 ? std::nullopt : courses.find_course_by_join_code(code);
  if (!c) {
    lab.join_throttle.failed(key, {lab.options.join_code_free_failures, lab.options.login_max_delay_s}, t);
    throw HttpError{http::status::not_found, "no course has the join code " + echoed(code, 32)};
  }
  lab.join_throttle.succeeded(key);
  courses.enrol(c->id, u.id, unix_ms());
  return reply(call, course_view(lab, u, *courses.get_course(c->id)));
}

Answer get_course(Lab& lab, Call& call) {
  const User& u = call.need_user();
  CourseStore& courses = lab.store.courses();
  bool teacher = false;
  const Course c = visible_course(courses, u, course_id(call), &teacher);
  json j = course_view(lab, u, c);
  if (teacher) {
    json students = json::array();
    for (const auto& s : courses.course_students(c.id)) {
      const auto name = lab.store.lti().lti_name(s.id);
      students.push_back({{"id", s.id}, {"username", s.username}, {"display_name", name ? json(*name) : json(nullptr)}});
    }
    j["students"] = students;
  }
  return reply(call, j);
}

Answer rename_course(Lab& lab, Call& call) {
  const User& u = call.need_user();
  CourseStore& courses = lab.store.courses();
  const Course c = teacher_course(courses, u, course_id(call));
  const json body = object_with(parse_body(call.req), {"name"}, "body");
  courses.rename_course(c.id, name_field(body, "name", "body"));
  return reply(call, course_json(*courses.get_course(c.id), true));
}

Answer rotate_join_code(Lab& lab, Call& call) {
  const User& u = call.need_user();
  CourseStore& courses = lab.store.courses();
  const Course c = teacher_course(courses, u, course_id(call));
  no_body(call);
  courses.rotate_join_code(c.id, new_join_code);
  return reply(call, course_json(*courses.get_course(c.id), true));
}

Answer enrol_students(Lab& lab, Call& call) {
  const User& u = call.need_user();
  CourseStore& courses = lab.store.courses();
  const Course c = teacher_course(courses, u, course_id(call));
  // A course made from an LMS gets its students from the LMS (its launches and roster sync):
  // enrolling lab users by name there would let anyone who can open a course in some LMS read
  // any student's runs.
  if (lab.store.lti().context_of_course(c.id))
    throw HttpError{http::status::conflict, "this course's students come from its LMS: they join by launching the lab "
                                            "from the course, or by a roster sync (POST /api/courses/{id}/roster/sync)"};
  const json body = object_with(parse_body(call.req), {"usernames"}, "body");
  if (!body.contains("usernames") || !body["usernames"].is_array()) throw bad("body.usernames: an array of user names is required");
  if (body["usernames"].size() > kMaxEnrolList)
    throw bad("body.usernames: at most " + std::to_string(kMaxEnrolList) + " names at once");
  json enrolled = json::array(), unknown = json::array(), not_students = json::array();
  const std::int64_t now = unix_ms();
  for (std::size_t i = 0; i < body["usernames"].size(); ++i) {
    const json& n = body["usernames"][i];
    if (!n.is_string()) throw bad("body.usernames[" + std::to_string(i) + "]: must be a string");
    std::string name = n.get<std::string>();
    const auto b = name.find_first_not_of(" \t\r\n");
    const auto e = name.find_last_not_of(" \t\r\n");
    if (b == std::string::npos) continue;
    name = name.substr(b, e - b + 1);
    auto user = lab.store.find_user(name);
    if (!user) unknown.push_back(name);
    else if (user->role != Role::student) not_students.push_back(name);
    else {
      courses.enrol(c.id, user->id, now);
      enrolled.push_back(name);
    }
  }
  return reply(call, {{"enrolled", enrolled}, {"unknown", unknown}, {"not_students", not_students},
                      {"course", course_json(*courses.get_course(c.id), true)}});
}

Answer remove_student(Lab& lab, Call& call) {
  const User& u = call.need_user();
  CourseStore& courses = lab.store.courses();
  const Course c = teacher_course(courses, u, course_id(call));
  const auto uid = parse_id(call.params["user_id"], "student");
  if (!courses.unenrol(c.id, uid)) throw not_found("student of this course");
  return reply(call, {{"removed", uid}, {"course", course_json(*courses.get_course(c.id), true)}});
}

Answer student_runs(Lab& lab, Call& call) {
  const User& u = call.need_user();
  CourseStore& courses = lab.store.courses();
  const Course c = teacher_course(courses, u, course_id(call), CourseRole::assistant);
  const auto uid = parse_id(call.params["user_id"], "student");
  if (!courses.is_enrolled(c.id, uid)) throw not_found("student of this course");
  RunQuery q;
  q.owner_id = uid;
  q.limit = 1000;
  const RunPage page = lab.store.list_runs(q);
  json out = json::array();
  for (const auto& r : page.runs) out.push_back(run_summary_json(r));
  return reply(call, {{"runs", out}, {"total", page.total}});
}

Answer student_submissions(Lab& lab, Call& call) {
  const User& u = call.need_user();
  CourseStore& courses = lab.store.courses();
  const Course c = teacher_course(courses, u, course_id(call), CourseRole::assistant);
  const auto uid = parse_id(call.params["user_id"], "student");
  json out = json::array();
  std::map<std::int64_t, AssignmentRecord> assignments;
  for (const auto& a : courses.list_assignments(c.id)) assignments[a.id] = a;
  for (const auto& s : courses.student_submissions(c.id, uid)) out.push_back(submission_json(s, assignments[s.assignment_id], true));
  return reply(call, {{"submissions", out}});
}

}  // namespace

std::vector<Route> course_routes() {
  using v = http::verb;
  return {
      {v::post, "/api/courses", "create a course (instructor)", create_course},
      {v::get, "/api/courses", "courses: an instructor's own (admin: all), a student's enrolled", list_courses},
      {v::post, "/api/courses/join", "join a course with its join code (student)", join_course},
      {v::get, "/api/courses/{id}", "a course (with its students for its instructor)", get_course},
      {v::patch, "/api/courses/{id}", "rename a course (its instructor)", rename_course},
      {v::post, "/api/courses/{id}/join-code", "rotate a course's join code (its instructor)", rotate_join_code},
      {v::post, "/api/courses/{id}/students", "enrol students by user name (its instructor)", enrol_students},
      {v::delete_, "/api/courses/{id}/students/{user_id}", "remove a student from a course (its instructor)", remove_student},
      {v::get, "/api/courses/{id}/students/{user_id}/runs", "every run of a student of the course (its instructor)", student_runs},
      {v::get, "/api/courses/{id}/students/{user_id}/submissions", "a student's submissions in the course (its instructor)",
       student_submissions},
  };
}

}  // namespace maglev::server
