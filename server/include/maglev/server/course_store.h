// Storage of courses, enrolments, assignments, submissions, grades (with their history),
// overrides and grading jobs (issue 7; schema in migrations/0002_courses.sql, meaning in
// docs/grading.md). Reached through Store::courses(); the same threading rules as Store: any
// thread, writes serialized on the write connection, reads on the read connection. Every
// method throws StoreError naming what failed.
#pragma once

#include "maglev/server/store.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace maglev::server {

struct Course {
  std::int64_t id = 0;
  std::string name;
  std::int64_t instructor_id = 0;
  std::string instructor;          // username
  std::string join_code;
  std::int64_t created_at_ms = 0;
  std::int64_t student_count = 0;
};

struct AssignmentRecord {
  std::int64_t id = 0;
  std::int64_t course_id = 0;
  std::string title;
  nlohmann::json spec;                  // the grading spec as the instructor gave it (validated)
  double max_points = 0.0;              // Σ points of the spec's rubric
  std::optional<std::int64_t> deadline_ms;
  std::optional<std::int64_t> attempt_limit;
  bool rig_required = false;
  std::int64_t rubric_version = 1;      // +1 on every spec change
  std::int64_t created_at_ms = 0;
  std::int64_t updated_at_ms = 0;
};

// A change of an assignment: only the fields set change. A new spec (with its max_points)
// bumps rubric_version.
struct AssignmentUpdate {
  std::optional<std::string> title;
  std::optional<nlohmann::json> spec;
  double max_points = 0.0;              // with spec
  std::optional<std::optional<std::int64_t>> deadline_ms;
  std::optional<std::optional<std::int64_t>> attempt_limit;
  std::optional<bool> rig_required;
  std::int64_t now_ms = 0;
};

struct GradeRecord {
  std::int64_t id = 0;
  std::int64_t submission_id = 0;
  std::optional<std::int64_t> job_id;
  std::int64_t rubric_version = 0;      // of the assignment when graded
  nlohmann::json grade;                 // grading::to_json (instructors)
  nlohmann::json student_view;          // grading::student_view (the student)
  double points = 0.0;
  double max_points = 0.0;
  std::string software_version;
  std::int64_t graded_at_ms = 0;
};

struct OverrideRecord {
  std::int64_t id = 0;
  std::int64_t submission_id = 0;
  double points = 0.0;
  std::string comment;
  std::int64_t by_id = 0;
  std::string by;                       // username
  std::int64_t at_ms = 0;
};

struct SubmissionRecord {
  std::int64_t id = 0;
  std::int64_t assignment_id = 0;
  std::int64_t student_id = 0;
  std::string student;                  // username
  std::int64_t attempt = 0;             // 1..
  nlohmann::json source;                // {"run_id": N} | {"document": true} | {"controller": true}
  nlohmann::json submission;            // what the grader is given (controller or document)
  nlohmann::json controller;            // the submitted controller object
  std::int64_t submitted_at_ms = 0;
  std::string status;                   // queued | grading | graded | refused
  nlohmann::json error;                 // the refusal ({"error", "issues"}) or null
  std::optional<GradeRecord> grade;     // the latest grade
  std::optional<OverrideRecord> override_;   // the latest override
};

struct NewSubmission {
  std::int64_t assignment_id = 0;
  std::int64_t student_id = 0;
  nlohmann::json source, submission, controller;
  std::int64_t now_ms = 0;
  std::optional<std::int64_t> attempt_limit;   // refused (nullopt result) when reached
};

struct SubmissionCreated {
  std::int64_t submission_id = 0;
  std::int64_t attempt = 0;
  std::int64_t job_id = 0;              // the grade job queued with it
};

struct JobRecord {
  std::int64_t id = 0;
  std::string kind;                     // grade | regrade
  std::int64_t assignment_id = 0;
  std::int64_t created_by = 0;
  std::string status;                   // queued | running | done | failed
  std::int64_t done = 0, total = 0;
  std::string error;
  std::int64_t created_at_ms = 0;
  std::optional<std::int64_t> started_at_ms, finished_at_ms;
  std::vector<std::int64_t> submission_ids;   // in id order
};

// A role in one course (course staff). A course's own instructor (Course::instructor_id) is its
// instructor without a row.
enum class CourseRole { instructor, assistant };
const char* to_string(CourseRole role);

class CourseStore {
 public:
  virtual ~CourseStore() = default;

  // courses. `join_code` is called for a fresh code (again when one is taken).
  virtual std::int64_t create_course(const std::string& name, std::int64_t instructor_id,
                                     const std::function<std::string()>& join_code, std::int64_t now_ms) = 0;
  virtual std::optional<Course> get_course(std::int64_t id) = 0;
  virtual std::optional<Course> find_course_by_join_code(const std::string& code) = 0;
  // Every course (both empty), an instructor's, or those a student is enrolled in.
  virtual std::vector<Course> list_courses(std::optional<std::int64_t> instructor_id,
                                           std::optional<std::int64_t> student_id) = 0;
  // The courses the user teaches or assists in: its own (instructor_id) and those where it is staff.
  virtual std::vector<Course> staff_courses(std::int64_t user_id) = 0;
  // Course staff besides the course's own instructor (migrations/0004_lti.sql): more instructors
  // and teaching assistants (they read and grade, and cannot change an assignment's spec).
  virtual void set_course_staff(std::int64_t course_id, std::int64_t user_id, CourseRole role, std::int64_t now_ms) = 0;
  virtual std::optional<CourseRole> course_staff_role(std::int64_t course_id, std::int64_t user_id) = 0;
  virtual void remove_course_staff(std::int64_t course_id, std::int64_t user_id) = 0;
  // Whether `staff_id` teaches or assists in a course `student_id` is enrolled in.
  virtual bool is_staff_of_student(std::int64_t staff_id, std::int64_t student_id) = 0;
  virtual void rename_course(std::int64_t id, const std::string& name) = 0;
  virtual std::string rotate_join_code(std::int64_t id, const std::function<std::string()>& join_code) = 0;

  // enrolments. enrol returns false when already enrolled; unenrol when not enrolled.
  virtual bool enrol(std::int64_t course_id, std::int64_t user_id, std::int64_t now_ms) = 0;
  virtual bool unenrol(std::int64_t course_id, std::int64_t user_id) = 0;
  virtual bool is_enrolled(std::int64_t course_id, std::int64_t user_id) = 0;
  virtual std::vector<User> course_students(std::int64_t course_id) = 0;   // by username

  // assignments
  virtual std::int64_t create_assignment(const AssignmentRecord& a) = 0;
  virtual std::optional<AssignmentRecord> get_assignment(std::int64_t id) = 0;
  virtual std::vector<AssignmentRecord> list_assignments(std::int64_t course_id) = 0;
  virtual void update_assignment(std::int64_t id, const AssignmentUpdate& update) = 0;
  // With its submissions, grades, overrides and jobs.
  virtual bool delete_assignment(std::int64_t id) = 0;

  // submissions. create_submission numbers the attempt and queues its grade job in one
  // transaction; nullopt when attempt_limit attempts exist already.
  virtual std::optional<SubmissionCreated> create_submission(const NewSubmission& s) = 0;
  virtual std::int64_t count_attempts(std::int64_t assignment_id, std::int64_t student_id) = 0;
  // The student's submissions (any assignment) queued or being graded.
  virtual std::int64_t count_pending_submissions(std::int64_t student_id) = 0;
  virtual std::optional<SubmissionRecord> get_submission(std::int64_t id) = 0;
  // Latest first; one student's only when student_id is set.
  virtual std::vector<SubmissionRecord> list_submissions(std::int64_t assignment_id,
                                                         std::optional<std::int64_t> student_id) = 0;
  // One student's submissions across a course's assignments, latest first.
  virtual std::vector<SubmissionRecord> student_submissions(std::int64_t course_id, std::int64_t student_id) = 0;
  virtual std::vector<GradeRecord> grade_history(std::int64_t submission_id) = 0;     // oldest first
  virtual std::vector<OverrideRecord> override_history(std::int64_t submission_id) = 0;
  virtual std::int64_t add_override(std::int64_t submission_id, double points, const std::string& comment,
                                    std::int64_t by_id, std::int64_t now_ms) = 0;

  // grading jobs
  // Queues a regrade of every submission of the assignment (each back to "queued").
  virtual std::int64_t create_regrade_job(std::int64_t assignment_id, std::int64_t created_by, std::int64_t now_ms) = 0;
  virtual std::optional<JobRecord> get_job(std::int64_t id) = 0;
  virtual std::optional<JobRecord> next_queued_job() = 0;    // the oldest queued job
  // The oldest queued job, made running for server_id (empty: none) in one write transaction,
  // so that two servers never take the same job; nullopt when none is queued.
  virtual std::optional<JobRecord> claim_next_job(const std::string& server_id) = 0;
  // running, with its total; its submissions become "grading".
  virtual void start_job(std::int64_t id, std::int64_t total, std::int64_t now_ms) = 0;
  virtual void update_job_progress(std::int64_t id, std::int64_t done, std::int64_t total) = 0;
  // Adds a grade row and makes it the submission's latest (status graded).
  virtual std::int64_t store_grade(const GradeRecord& grade) = 0;
  virtual void refuse_submission(std::int64_t submission_id, const nlohmann::json& error) = 0;
  // done or failed (with error); a failed job's submissions go back to graded (when they have
  // a grade) or refused with the error.
  virtual void finish_job(std::int64_t id, const std::string& status, const std::string& error,
                          std::int64_t done, std::int64_t total, std::int64_t now_ms) = 0;
  // At start-up: jobs left running by a stopped server become queued again (not those of a
  // registered server: alive, or reaped by ClusterStore::reap_server). Returns how many.
  virtual int requeue_running_jobs() = 0;
};

}  // namespace maglev::server
