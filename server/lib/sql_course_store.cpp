// CourseStore (course_store.h) on SqlStore's connections, for SQLite and PostgreSQL:
// courses, enrolments, assignments, submissions with their grade history and overrides, and
// grading jobs (migrations/0002_courses.sql). Written with the query layer of sql.h, for both engines.
#include "sql.h"
#include "sql_store.h"

#include <nlohmann/json.hpp>

#include <string>
#include <tuple>
#include <utility>

namespace maglev::server {

const char* to_string(CourseRole role) { return role == CourseRole::instructor ? "instructor" : "assistant"; }

}  // namespace maglev::server

namespace maglev::server::sql {

namespace {

using nlohmann::json;

json json_or_null(const Row& s, int column) {
  return s.is_null(column) ? json(nullptr) : json::parse(s.text(column));
}

constexpr const char* course_select =
    "SELECT c.id, c.name, c.instructor_id, u.username, c.join_code, c.created_at_ms, "
    "(SELECT count(*) FROM enrolments e WHERE e.course_id = c.id) "
    "FROM courses c JOIN users u ON u.id = c.instructor_id ";

Course read_course(const Row& s) {
  Course c;
  c.id = s.int64(0);
  c.name = s.text(1);
  c.instructor_id = s.int64(2);
  c.instructor = s.text(3);
  c.join_code = s.text(4);
  c.created_at_ms = s.int64(5);
  c.student_count = s.int64(6);
  return c;
}

constexpr const char* assignment_select =
    "SELECT id, course_id, title, spec, max_points, deadline_ms, attempt_limit, rig_required, rubric_version, "
    "created_at_ms, updated_at_ms FROM assignments ";

AssignmentRecord read_assignment(const Row& s) {
  AssignmentRecord a;
  a.id = s.int64(0);
  a.course_id = s.int64(1);
  a.title = s.text(2);
  a.spec = json::parse(s.text(3));
  a.max_points = s.real(4);
  a.deadline_ms = s.optional_int64(5);
  a.attempt_limit = s.optional_int64(6);
  a.rig_required = s.int64(7) != 0;
  a.rubric_version = s.int64(8);
  a.created_at_ms = s.int64(9);
  a.updated_at_ms = s.int64(10);
  return a;
}

constexpr const char* submission_select =
    "SELECT s.id, s.assignment_id, s.student_id, u.username, s.attempt, s.source, s.submission, s.controller, "
    "s.submitted_at_ms, s.status, s.error, "
    "g.id, g.job_id, g.rubric_version, g.grade, g.student_view, g.points, g.max_points, g.software_version, "
    "g.graded_at_ms, "
    "o.id, o.points, o.comment, o.by_id, ou.username, o.at_ms "
    "FROM submissions s JOIN users u ON u.id = s.student_id "
    "LEFT JOIN grades g ON g.id = s.latest_grade_id "
    "LEFT JOIN grade_overrides o ON o.id = (SELECT max(x.id) FROM grade_overrides x WHERE x.submission_id = s.id) "
    "LEFT JOIN users ou ON ou.id = o.by_id ";

GradeRecord read_grade(const Row& s, int c, std::int64_t submission_id) {
  GradeRecord g;
  g.id = s.int64(c);
  g.submission_id = submission_id;
  g.job_id = s.optional_int64(c + 1);
  g.rubric_version = s.int64(c + 2);
  g.grade = json::parse(s.text(c + 3));
  g.student_view = json::parse(s.text(c + 4));
  g.points = s.real(c + 5);
  g.max_points = s.real(c + 6);
  g.software_version = s.text(c + 7);
  g.graded_at_ms = s.int64(c + 8);
  return g;
}

OverrideRecord read_override(const Row& s, int c, std::int64_t submission_id) {
  OverrideRecord o;
  o.id = s.int64(c);
  o.submission_id = submission_id;
  o.points = s.real(c + 1);
  o.comment = s.text(c + 2);
  o.by_id = s.int64(c + 3);
  o.by = s.text(c + 4);
  o.at_ms = s.int64(c + 5);
  return o;
}

SubmissionRecord read_submission(const Row& s) {
  SubmissionRecord r;
  r.id = s.int64(0);
  r.assignment_id = s.int64(1);
  r.student_id = s.int64(2);
  r.student = s.text(3);
  r.attempt = s.int64(4);
  r.source = json::parse(s.text(5));
  r.submission = json::parse(s.text(6));
  r.controller = json::parse(s.text(7));
  r.submitted_at_ms = s.int64(8);
  r.status = s.text(9);
  r.error = json_or_null(s, 10);
  if (!s.is_null(11)) r.grade = read_grade(s, 11, r.id);
  if (!s.is_null(20)) r.override_ = read_override(s, 20, r.id);
  return r;
}

constexpr const char* job_select =
    "SELECT id, kind, assignment_id, created_by, status, done, total, error, created_at_ms, started_at_ms, "
    "finished_at_ms FROM grading_jobs ";

JobRecord read_job(const Row& s) {
  JobRecord j;
  j.id = s.int64(0);
  j.kind = s.text(1);
  j.assignment_id = s.int64(2);
  j.created_by = s.int64(3);
  j.status = s.text(4);
  j.done = s.int64(5);
  j.total = s.int64(6);
  j.error = s.text(7);
  j.created_at_ms = s.int64(8);
  j.started_at_ms = s.optional_int64(9);
  j.finished_at_ms = s.optional_int64(10);
  return j;
}

// Tries of a new join code when the one drawn is taken already (UNIQUE), before giving up.
constexpr int join_code_retries = 8;

bool is_unique_violation(const Error& e) { return e.failure() == Failure::unique; }

class SqlCourseStore final : public CourseStore {
 public:
  SqlCourseStore(Connection& writer, Connection& reader) : writer_(writer), reader_(reader) {}

  // -- courses ---------------------------------------------------------------------------------

  std::int64_t create_course(const std::string& name, std::int64_t instructor_id,
                             const std::function<std::string()>& join_code, std::int64_t now_ms) override {
    return guarded("create_course", [&] {
      auto db = writer_.lock();
      for (int tries = 0;; ++tries) {
        const std::string code = join_code();
        try {
          // Each try in its own transaction (or savepoint): a failed statement aborts a
          // PostgreSQL transaction, and the next try must not run in it.
          Transaction tx(*db);
          const std::int64_t id = db->insert(
              "INSERT INTO courses (name, instructor_id, join_code, created_at_ms) VALUES (?, ?, ?, ?)", name,
              instructor_id, code, now_ms);
          tx.commit();
          return id;
        } catch (const Error& e) {
          if (!is_unique_violation(e) || tries >= join_code_retries) throw;
        }
      }
    });
  }

  std::optional<Course> get_course(std::int64_t id) override {
    return guarded("get_course " + std::to_string(id), [&] {
      return reader_.lock()->first(std::string(course_select) + "WHERE c.id = ?", id, read_course);
    });
  }

  std::optional<Course> find_course_by_join_code(const std::string& code) override {
    return guarded("find_course_by_join_code", [&] {
      return reader_.lock()->first(std::string(course_select) + "WHERE c.join_code = ?", code, read_course);
    });
  }

  std::vector<Course> list_courses(std::optional<std::int64_t> instructor_id,
                                   std::optional<std::int64_t> student_id) override {
    return guarded("list_courses", [&] {
      auto db = reader_.lock();
      if (student_id) {
        return db->all(std::string(course_select) +
                           "WHERE c.id IN (SELECT course_id FROM enrolments WHERE user_id = ?) ORDER BY c.id",
                       *student_id, read_course);
      }
      if (instructor_id)
        return db->all(std::string(course_select) + "WHERE c.instructor_id = ? ORDER BY c.id", *instructor_id, read_course);
      return db->all(std::string(course_select) + "ORDER BY c.id", read_course);
    });
  }

  std::vector<Course> staff_courses(std::int64_t user_id) override {
    return guarded("staff_courses", [&] {
      return reader_.lock()->all(std::string(course_select) +
                                     "WHERE c.instructor_id = ?1 OR c.id IN (SELECT course_id FROM course_staff WHERE user_id = ?1) "
                                     "ORDER BY c.id",
                                 user_id, read_course);
    });
  }

  void set_course_staff(std::int64_t course_id, std::int64_t user_id, CourseRole role, std::int64_t now_ms) override {
    guarded("set_course_staff", [&] {
      writer_.lock()->run(
          "INSERT INTO course_staff (course_id, user_id, role, added_at_ms) VALUES (?, ?, ?, ?) "
          "ON CONFLICT (course_id, user_id) DO UPDATE SET role = excluded.role",
          course_id, user_id, to_string(role), now_ms);
    });
  }

  std::optional<CourseRole> course_staff_role(std::int64_t course_id, std::int64_t user_id) override {
    return guarded("course_staff_role", [&]() -> std::optional<CourseRole> {
      const auto r = reader_.lock()->one<std::string>("SELECT role FROM course_staff WHERE course_id = ? AND user_id = ?",
                                                      course_id, user_id);
      if (!r) return std::nullopt;
      return *r == "instructor" ? CourseRole::instructor : CourseRole::assistant;
    });
  }

  void remove_course_staff(std::int64_t course_id, std::int64_t user_id) override {
    guarded("remove_course_staff", [&] {
      writer_.lock()->run("DELETE FROM course_staff WHERE course_id = ? AND user_id = ?", course_id, user_id);
    });
  }

  bool is_staff_of_student(std::int64_t staff_id, std::int64_t student_id) override {
    return guarded("is_staff_of_student", [&] {
      return reader_.lock()->exists(
          "SELECT 1 FROM enrolments e JOIN courses c ON c.id = e.course_id WHERE e.user_id = ?2 AND "
          "(c.instructor_id = ?1 OR EXISTS (SELECT 1 FROM course_staff s WHERE s.course_id = c.id AND s.user_id = ?1))",
          staff_id, student_id);
    });
  }

  void rename_course(std::int64_t id, const std::string& name) override {
    guarded("rename_course " + std::to_string(id), [&] {
      if (writer_.lock()->run("UPDATE courses SET name = ? WHERE id = ?", name, id) == 0)
        throw StoreError("no such course");
    });
  }

  std::string rotate_join_code(std::int64_t id, const std::function<std::string()>& join_code) override {
    return guarded("rotate_join_code of course " + std::to_string(id), [&] {
      auto db = writer_.lock();
      for (int tries = 0;; ++tries) {
        const std::string code = join_code();
        try {
          Transaction tx(*db);  // each try alone, as in create_course
          if (db->run("UPDATE courses SET join_code = ? WHERE id = ?", code, id) == 0)
            throw StoreError("no such course");
          tx.commit();
          return code;
        } catch (const Error& e) {
          if (!is_unique_violation(e) || tries >= join_code_retries) throw;
        }
      }
    });
  }

  // -- enrolments ------------------------------------------------------------------------------

  bool enrol(std::int64_t course_id, std::int64_t user_id, std::int64_t now_ms) override {
    return guarded("enrol user " + std::to_string(user_id) + " in course " + std::to_string(course_id), [&] {
      return writer_.lock()->run(
                 "INSERT INTO enrolments (course_id, user_id, enrolled_at_ms) VALUES (?, ?, ?) ON CONFLICT DO NOTHING", course_id,
                 user_id, now_ms) > 0;
    });
  }

  bool unenrol(std::int64_t course_id, std::int64_t user_id) override {
    return guarded("unenrol user " + std::to_string(user_id) + " from course " + std::to_string(course_id), [&] {
      return writer_.lock()->run("DELETE FROM enrolments WHERE course_id = ? AND user_id = ?", course_id, user_id) > 0;
    });
  }

  bool is_enrolled(std::int64_t course_id, std::int64_t user_id) override {
    return guarded("is_enrolled", [&] {
      return reader_.lock()->exists("SELECT 1 FROM enrolments WHERE course_id = ? AND user_id = ?", course_id, user_id);
    });
  }

  std::vector<User> course_students(std::int64_t course_id) override {
    return guarded("course_students of course " + std::to_string(course_id), [&] {
      return reader_.lock()->all(
          "SELECT u.id, u.username, u.role, u.created_at_ms FROM enrolments e JOIN users u ON u.id = e.user_id "
          "WHERE e.course_id = ? ORDER BY u.username",
          course_id, [](const Row& s) {
            User u;
            u.id = s.int64(0);
            u.username = s.text(1);
            u.role = parse_role(s.text(2)).value_or(Role::student);
            u.created_at_ms = s.int64(3);
            return u;
          });
    });
  }

  // -- assignments -----------------------------------------------------------------------------

  std::int64_t create_assignment(const AssignmentRecord& a) override {
    return guarded("create_assignment in course " + std::to_string(a.course_id), [&] {
      const std::string spec = a.spec.dump();
      return writer_.lock()->insert(
          "INSERT INTO assignments (course_id, title, spec, max_points, deadline_ms, attempt_limit, rig_required, "
          "rubric_version, created_at_ms, updated_at_ms) VALUES (?, ?, ?, ?, ?, ?, ?, 1, ?, ?)",
          a.course_id, a.title, spec, a.max_points, a.deadline_ms, a.attempt_limit, a.rig_required, a.created_at_ms,
          a.created_at_ms);
    });
  }

  std::optional<AssignmentRecord> get_assignment(std::int64_t id) override {
    return guarded("get_assignment " + std::to_string(id), [&] {
      return reader_.lock()->first(std::string(assignment_select) + "WHERE id = ?", id, read_assignment);
    });
  }

  std::vector<AssignmentRecord> list_assignments(std::int64_t course_id) override {
    return guarded("list_assignments of course " + std::to_string(course_id), [&] {
      return reader_.lock()->all(std::string(assignment_select) + "WHERE course_id = ? ORDER BY id", course_id,
                                 read_assignment);
    });
  }

  void update_assignment(std::int64_t id, const AssignmentUpdate& u) override {
    guarded("update_assignment " + std::to_string(id), [&] {
      auto db = writer_.lock();
      Transaction tx(*db);
      auto found = db->first(std::string(assignment_select) + "WHERE id = ?", id, read_assignment);
      if (!found) throw StoreError("no such assignment");
      AssignmentRecord& a = *found;
      if (u.title) a.title = *u.title;
      if (u.spec) {
        a.spec = *u.spec;
        a.max_points = u.max_points;
        ++a.rubric_version;
      }
      if (u.deadline_ms) a.deadline_ms = *u.deadline_ms;
      if (u.attempt_limit) a.attempt_limit = *u.attempt_limit;
      if (u.rig_required) a.rig_required = *u.rig_required;
      db->run("UPDATE assignments SET title = ?, spec = ?, max_points = ?, deadline_ms = ?, attempt_limit = ?, "
              "rig_required = ?, rubric_version = ?, updated_at_ms = ? WHERE id = ?",
              a.title, a.spec.dump(), a.max_points, a.deadline_ms, a.attempt_limit, a.rig_required, a.rubric_version,
              u.now_ms, id);
      tx.commit();
    });
  }

  bool delete_assignment(std::int64_t id) override {
    return guarded("delete_assignment " + std::to_string(id),
                   [&] { return writer_.lock()->run("DELETE FROM assignments WHERE id = ?", id) > 0; });
  }

  // -- submissions -----------------------------------------------------------------------------

  std::optional<SubmissionCreated> create_submission(const NewSubmission& n) override {
    return guarded("create_submission to assignment " + std::to_string(n.assignment_id),
                   [&]() -> std::optional<SubmissionCreated> {
      const std::string source = n.source.dump(), submission = n.submission.dump(), controller = n.controller.dump();
      auto db = writer_.lock();
      Transaction tx(*db);
      const auto [attempts, last_attempt] = db->row<std::int64_t, std::int64_t>(
          "SELECT count(*), coalesce(max(attempt), 0) FROM submissions WHERE assignment_id = ? AND student_id = ?",
          n.assignment_id, n.student_id);
      if (n.attempt_limit && attempts >= *n.attempt_limit) return std::nullopt;
      SubmissionCreated out;
      out.attempt = last_attempt + 1;
      std::optional<std::int64_t> run_id;
      if (n.source.is_object() && n.source.contains("run_id") && n.source["run_id"].is_number_integer())
        run_id = n.source["run_id"].get<std::int64_t>();
      out.submission_id = db->insert(
          "INSERT INTO submissions (assignment_id, student_id, attempt, source, run_id, submission, controller, "
          "submitted_at_ms) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
          n.assignment_id, n.student_id, out.attempt, source, run_id, submission, controller, n.now_ms);
      out.job_id = insert_job(*db, "grade", n.assignment_id, n.student_id, n.now_ms);
      db->run("INSERT INTO grading_job_items (job_id, submission_id) VALUES (?, ?)", out.job_id, out.submission_id);
      tx.commit();
      return out;
    });
  }

  std::int64_t count_attempts(std::int64_t assignment_id, std::int64_t student_id) override {
    return guarded("count_attempts", [&] {
      return reader_.lock()->row<std::int64_t>(
          "SELECT count(*) FROM submissions WHERE assignment_id = ? AND student_id = ?", assignment_id, student_id);
    });
  }

  std::int64_t count_pending_submissions(std::int64_t student_id) override {
    return guarded("count_pending_submissions", [&] {
      return reader_.lock()->row<std::int64_t>(
          "SELECT count(*) FROM submissions WHERE student_id = ? AND status IN ('queued', 'grading')", student_id);
    });
  }

  std::optional<SubmissionRecord> get_submission(std::int64_t id) override {
    return guarded("get_submission " + std::to_string(id), [&] {
      return reader_.lock()->first(std::string(submission_select) + "WHERE s.id = ?", id, read_submission);
    });
  }

  std::vector<SubmissionRecord> list_submissions(std::int64_t assignment_id,
                                                 std::optional<std::int64_t> student_id) override {
    return guarded("list_submissions of assignment " + std::to_string(assignment_id), [&] {
      auto db = reader_.lock();
      if (student_id) {
        return db->all(std::string(submission_select) +
                           "WHERE s.assignment_id = ? AND s.student_id = ? ORDER BY s.id DESC",
                       assignment_id, *student_id, read_submission);
      }
      return db->all(std::string(submission_select) + "WHERE s.assignment_id = ? ORDER BY s.id DESC", assignment_id,
                     read_submission);
    });
  }

  std::vector<SubmissionRecord> student_submissions(std::int64_t course_id, std::int64_t student_id) override {
    return guarded("student_submissions", [&] {
      return reader_.lock()->all(
          std::string(submission_select) +
              "WHERE s.student_id = ? AND s.assignment_id IN (SELECT id FROM assignments WHERE course_id = ?) "
              "ORDER BY s.id DESC",
          student_id, course_id, read_submission);
    });
  }

  std::vector<GradeRecord> grade_history(std::int64_t submission_id) override {
    return guarded("grade_history of submission " + std::to_string(submission_id), [&] {
      return reader_.lock()->all(
          "SELECT id, job_id, rubric_version, grade, student_view, points, max_points, software_version, graded_at_ms "
          "FROM grades WHERE submission_id = ? ORDER BY id",
          submission_id, [&](const Row& s) { return read_grade(s, 0, submission_id); });
    });
  }

  std::vector<OverrideRecord> override_history(std::int64_t submission_id) override {
    return guarded("override_history of submission " + std::to_string(submission_id), [&] {
      return reader_.lock()->all(
          "SELECT o.id, o.points, o.comment, o.by_id, u.username, o.at_ms FROM grade_overrides o "
          "JOIN users u ON u.id = o.by_id WHERE o.submission_id = ? ORDER BY o.id",
          submission_id, [&](const Row& s) { return read_override(s, 0, submission_id); });
    });
  }

  std::int64_t add_override(std::int64_t submission_id, double points, const std::string& comment, std::int64_t by_id,
                            std::int64_t now_ms) override {
    return guarded("add_override to submission " + std::to_string(submission_id), [&] {
      return writer_.lock()->insert(
          "INSERT INTO grade_overrides (submission_id, points, comment, by_id, at_ms) VALUES (?, ?, ?, ?, ?)",
          submission_id, points, comment, by_id, now_ms);
    });
  }

  // -- jobs ------------------------------------------------------------------------------------

  std::int64_t create_regrade_job(std::int64_t assignment_id, std::int64_t created_by, std::int64_t now_ms) override {
    return guarded("create_regrade_job for assignment " + std::to_string(assignment_id), [&] {
      auto db = writer_.lock();
      Transaction tx(*db);
      const std::int64_t id = insert_job(*db, "regrade", assignment_id, created_by, now_ms);
      db->run("INSERT INTO grading_job_items (job_id, submission_id) SELECT ?, id FROM submissions WHERE assignment_id = ?",
              id, assignment_id);
      db->run("UPDATE submissions SET status = 'queued' WHERE assignment_id = ?", assignment_id);
      tx.commit();
      return id;
    });
  }

  std::optional<JobRecord> get_job(std::int64_t id) override {
    return guarded("get_job " + std::to_string(id), [&] {
      auto db = reader_.lock();
      Transaction tx(*db, Transaction::Kind::deferred);
      auto j = with_items(*db, db->first(std::string(job_select) + "WHERE id = ?", id, read_job));
      tx.commit();
      return j;
    });
  }

  std::optional<JobRecord> claim_next_job(const std::string& server_id) override {
    return guarded("claim_next_job", [&]() -> std::optional<JobRecord> {
      auto db = writer_.lock();
      Transaction tx(*db);
      // Under the write lock already; on PostgreSQL the row lock with SKIP LOCKED also keeps a
      // claim that ever ran outside it from taking a job another server is claiming.
      const auto id = db->one<std::int64_t>(
          db->dialect() == Dialect::postgresql
              ? "SELECT id FROM grading_jobs WHERE status = 'queued' ORDER BY id LIMIT 1 FOR UPDATE SKIP LOCKED"
              : "SELECT id FROM grading_jobs WHERE status = 'queued' ORDER BY id LIMIT 1");
      if (!id) return std::nullopt;
      db->run("UPDATE grading_jobs SET status = 'running', server_id = ? WHERE id = ? AND status = 'queued'",
              server_id.empty() ? std::optional<std::string>() : std::optional<std::string>(server_id), *id);
      auto j = with_items(*db, db->first(std::string(job_select) + "WHERE id = ?", *id, read_job));
      tx.commit();
      return j;
    });
  }

  std::optional<JobRecord> next_queued_job() override {
    return guarded("next_queued_job", [&] {
      auto db = reader_.lock();
      Transaction tx(*db, Transaction::Kind::deferred);
      auto j = with_items(*db, db->first(std::string(job_select) + "WHERE status = 'queued' ORDER BY id LIMIT 1", read_job));
      tx.commit();
      return j;
    });
  }

  void start_job(std::int64_t id, std::int64_t total, std::int64_t now_ms) override {
    guarded("start_job " + std::to_string(id), [&] {
      auto db = writer_.lock();
      Transaction tx(*db);
      if (db->run("UPDATE grading_jobs SET status = 'running', done = 0, total = ?, started_at_ms = ? WHERE id = ?",
                  total, now_ms, id) == 0)
        throw StoreError("no such job");
      db->run("UPDATE submissions SET status = 'grading' WHERE id IN "
              "(SELECT submission_id FROM grading_job_items WHERE job_id = ?)",
              id);
      tx.commit();
    });
  }

  void update_job_progress(std::int64_t id, std::int64_t done, std::int64_t total) override {
    guarded("update_job_progress " + std::to_string(id), [&] {
      writer_.lock()->run("UPDATE grading_jobs SET done = ?, total = ? WHERE id = ?", done, total, id);
    });
  }

  std::int64_t store_grade(const GradeRecord& g) override {
    return guarded("store_grade of submission " + std::to_string(g.submission_id), [&] {
      const std::string grade = g.grade.dump(), student = g.student_view.dump();
      auto db = writer_.lock();
      Transaction tx(*db);
      const std::int64_t id = db->insert(
          "INSERT INTO grades (submission_id, job_id, rubric_version, grade, student_view, points, max_points, "
          "software_version, graded_at_ms) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
          g.submission_id, g.job_id, g.rubric_version, grade, student, g.points, g.max_points, g.software_version,
          g.graded_at_ms);
      db->run("UPDATE submissions SET latest_grade_id = ?, status = 'graded', error = NULL WHERE id = ?", id,
              g.submission_id);
      tx.commit();
      return id;
    });
  }

  void refuse_submission(std::int64_t submission_id, const json& error) override {
    guarded("refuse_submission " + std::to_string(submission_id), [&] {
      writer_.lock()->run("UPDATE submissions SET status = 'refused', error = ? WHERE id = ?", error.dump(),
                          submission_id);
    });
  }

  void finish_job(std::int64_t id, const std::string& status, const std::string& error, std::int64_t done,
                  std::int64_t total, std::int64_t now_ms) override {
    guarded("finish_job " + std::to_string(id), [&] {
      if (status != "done" && status != "failed") throw StoreError("status '" + status + "' is not done or failed");
      auto db = writer_.lock();
      Transaction tx(*db);
      db->run("UPDATE grading_jobs SET status = ?, error = ?, done = ?, total = ?, finished_at_ms = ? WHERE id = ?",
              status, error, done, total, now_ms, id);
      if (status == "failed") {
        const std::string refusal = json{{"error", "grading failed: " + error}}.dump();
        db->run("UPDATE submissions SET "
                "error = CASE WHEN latest_grade_id IS NULL THEN ? ELSE error END, "
                "status = CASE WHEN latest_grade_id IS NULL THEN 'refused' ELSE 'graded' END "
                "WHERE status IN ('queued', 'grading') AND id IN "
                "(SELECT submission_id FROM grading_job_items WHERE job_id = ?)",
                refusal, id);
      }
      tx.commit();
    });
  }

  int requeue_running_jobs() override {
    return guarded("requeue_running_jobs", [&] {
      // Not those of a server that is alive (its runner has them) or not yet reaped (its lease
      // has not run out): ClusterStore::reap_server queues those.
      return writer_.lock()->run(
          "UPDATE grading_jobs SET status = 'queued', done = 0, server_id = NULL WHERE status = 'running' AND "
          "(server_id IS NULL OR server_id NOT IN (SELECT id FROM lab_servers))");
    });
  }

 private:
  // Under the write lock.
  static std::int64_t insert_job(Database& db, const char* kind, std::int64_t assignment_id, std::int64_t created_by,
                                 std::int64_t now_ms) {
    return db.insert("INSERT INTO grading_jobs (kind, assignment_id, created_by, created_at_ms) VALUES (?, ?, ?, ?)",
                     kind, assignment_id, created_by, now_ms);
  }

  // The job with its submissions. Under the read lock, in the transaction that read the job.
  static std::optional<JobRecord> with_items(Database& db, std::optional<JobRecord> job) {
    if (job) {
      job->submission_ids =
          db.all("SELECT submission_id FROM grading_job_items WHERE job_id = ? ORDER BY submission_id", job->id,
                 [](const Row& s) { return s.int64(0); });
    }
    return job;
  }

  Connection& writer_;
  Connection& reader_;
};

}  // namespace

std::unique_ptr<CourseStore> make_course_store(Connection& writer, Connection& reader) {
  return std::make_unique<SqlCourseStore>(writer, reader);
}

}  // namespace maglev::server::sql
