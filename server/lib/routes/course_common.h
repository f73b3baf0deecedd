// Helpers of the course, assignment and job routes (docs/grading.md). Access: a resource the
// caller may not see is 404 (ids do not leak); a route of the wrong role is 403. The teacher of
// a course is its instructor (the creator), another instructor of its staff, or an admin; its
// teaching assistants read and grade (staff) but change neither the course nor its assignments. Students never get an assignment's
// hidden plants nor an instructor's view of a grade.
#pragma once

#include "lab.h"

#include "maglev/grading/assignment.h"
#include "maglev/server/course_store.h"
#include "maglev/server/grading_jobs.h"

#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace maglev::server {
namespace course_detail {

constexpr std::size_t kMaxNameLength = 200;
constexpr std::size_t kMaxCommentLength = 4000;
constexpr std::size_t kMaxEnrolList = 2000;

std::string new_join_code();             // 8 characters of an alphabet without look-alikes
std::string iso_utc(std::int64_t ms);    // 2026-12-16T19:45:00Z
std::string points_text(double p);       // at most 2 decimals, no trailing zeros
HttpError bad(std::string message);      // 400
HttpError not_found(const std::string& what);
const User& need_instructor(const User& u);
// The user's role in the course: an admin and the course's own instructor are its instructors,
// course staff have their role (an LTI launch makes them), anyone else none.
std::optional<CourseRole> staff_role(CourseStore& courses, const User& u, const Course& c);
bool is_teacher(CourseStore& courses, const User& u, const Course& c);   // an instructor of it
bool is_staff(CourseStore& courses, const User& u, const Course& c);     // an instructor or assistant of it
// 403 for a student who is staff of no course (before anything is looked up, so ids do not leak).
void need_staff_of_some_course(CourseStore& courses, const User& u);
// A required name of 1 to kMaxNameLength characters.
std::string name_field(const json& body, const char* key, const std::string& what);
// Absent: nullopt; null: "none"; else an integer ≥ minimum.
std::optional<std::optional<std::int64_t>> nullable_int(const json& body, const char* key, std::int64_t minimum);
json optional_json(const std::optional<std::int64_t>& v);

json course_json(const Course& c, bool teacher);
// course_json as `u` sees it, with u's role in it (my_role: instructor, assistant or student),
// its instructor's name (instructor_name: the LMS's name, else the user name) and its LMS
// context (lms: null, or {title, roster_sync, grade_sync}).
json course_view(Lab& lab, const User& u, const Course& c);
json student_spec(const json& spec);     // the spec without its hidden plants
json assignment_json(const AssignmentRecord& a, bool teacher);
std::optional<double> final_points(const SubmissionRecord& s);   // the override, else the grade
json submission_json(const SubmissionRecord& s, const AssignmentRecord& a, bool teacher);
json job_json(const JobRecord& j, GradingJobs* runner);
// With the runner's live progress read before the record `j` (GET /api/jobs/{id}, polled by the
// page): a job that finishes in between reads "done", never "running" at a stored tenth below
// the live value an earlier poll showed.
json job_json(const JobRecord& j, const std::optional<GradingJobs::Progress>& live);
std::string csv_field(const std::string& text);                  // always quoted (RFC 4180)
std::string csv_row(const std::vector<std::string>& fields);

// The course of {id} for its staff of at least `needed` (an assistant where an instructor is
// needed: 403; a student who is not staff: 403; other instructors: 404).
Course teacher_course(CourseStore& courses, const User& u, std::int64_t id, CourseRole needed = CourseRole::instructor);
// The course for its staff or an enrolled student; sets *staff.
Course visible_course(CourseStore& courses, const User& u, std::int64_t id, bool* staff);
AssignmentRecord assignment_of(CourseStore& courses, const std::string& id_text);
// The assignment with its course, for the course's staff of at least `needed` only.
std::pair<AssignmentRecord, Course> teacher_assignment(CourseStore& courses, const User& u, const std::string& id_text,
                                                       CourseRole needed = CourseRole::instructor);
// An assignment's grading spec, or 400 naming each problem at body.spec.
grading::Assignment parse_spec(const json& spec);

}  // namespace course_detail
using namespace course_detail;
}  // namespace maglev::server
