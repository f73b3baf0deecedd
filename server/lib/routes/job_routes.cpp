// Grading jobs (docs/grading.md): a job's status and progress, for its student (a grading of
// their submission) or the course's teacher.
#include "course_common.h"

namespace maglev::server {
namespace {

Answer get_job(Lab& lab, Call& call) {
  const User& u = call.need_user();
  CourseStore& courses = lab.store.courses();
  const std::int64_t id = parse_id(call.params["id"], "job");
  // The live progress first, then the record (job_json): the percent a page polls never goes down.
  const auto live = lab.grading_jobs ? lab.grading_jobs->live_progress(id) : std::nullopt;
  auto j = courses.get_job(id);
  if (!j) throw not_found("job");
  auto a = courses.get_assignment(j->assignment_id);
  auto c = a ? courses.get_course(a->course_id) : std::nullopt;
  if (!a || !c) throw not_found("job");
  const bool own = u.role == Role::student && j->kind == "grade" && j->created_by == u.id;
  if (!own && !is_staff(lab.store.courses(), u, *c)) throw not_found("job");
  return reply(call, job_json(*j, live));
}

}  // namespace

std::vector<Route> job_routes() { return {{http::verb::get, "/api/jobs/{id}", "a grading job's status and progress", get_job}}; }

}  // namespace maglev::server
