// The SQLite implementation of CourseStore (course_store.h) on SqliteStore's connections:
// courses, enrolments, assignments, submissions with their grade history and overrides, and
// grading jobs (migrations/0002_courses.sql).
#include "sqlite.h"

#include <nlohmann/json.hpp>

#include <string>
#include <utility>

namespace maglev::server::sqlite {

namespace {

using nlohmann::json;

template <class F>
auto guarded(const std::string& what, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const StoreError& e) {
    throw StoreError(what + ": " + e.what());
  } catch (const json::exception& e) {
    throw StoreError(what + ": invalid JSON: " + e.what());
  }
}

json json_or_null(const Statement& s, int column) {
  return s.is_null(column) ? json(nullptr) : json::parse(s.text(column));
}

Statement& bind_optional(Statement& s, int index, const std::optional<std::int64_t>& v) {
  return v ? s.bind(index, *v) : s.bind_null(index);
}

constexpr const char* course_select =
    "SELECT c.id, c.name, c.instructor_id, u.username, c.join_code, c.created_at_ms, "
    "(SELECT count(*) FROM enrolments e WHERE e.course_id = c.id) "
    "FROM courses c JOIN users u ON u.id = c.instructor_id ";

Course read_course(const Statement& s) {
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

AssignmentRecord read_assignment(const Statement& s) {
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

GradeRecord read_grade(const Statement& s, int c, std::int64_t submission_id) {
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

OverrideRecord read_override(const Statement& s, int c, std::int64_t submission_id) {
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

SubmissionRecord read_submission(const Statement& s) {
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

class SqliteCourseStore final : public CourseStore {
 public:
  SqliteCourseStore(std::recursive_mutex& wm, Database& w, std::recursive_mutex& rm, Database& r) : wm_(wm), w_(w), rm_(rm), r_(r) {}

  // -- courses ---------------------------------------------------------------------------------

  std::int64_t create_course(const std::string& name, std::int64_t instructor_id,
                             const std::function<std::string()>& join_code, std::int64_t now_ms) override {
    return guarded("create_course", [&] {
      std::lock_guard lock(wm_);
      for (int tries = 0;; ++tries) {
        auto s = w_.cached("INSERT INTO courses (name, instructor_id, join_code, created_at_ms) VALUES (?, ?, ?, ?)");
        s->bind(1, name).bind(2, instructor_id).bind(3, join_code()).bind(4, now_ms);
        try {
          s->run();
          return w_.last_insert_rowid();
        } catch (const StoreError&) {
          if (w_.extended_errcode() != SQLITE_CONSTRAINT_UNIQUE || tries >= 8) throw;
        }
      }
    });
  }

  std::optional<Course> get_course(std::int64_t id) override {
    return guarded("get_course " + std::to_string(id), [&]() -> std::optional<Course> {
      std::lock_guard lock(rm_);
      auto s = r_.cached(std::string(course_select) + "WHERE c.id = ?");
      s->bind(1, id);
      if (!s->step()) return std::nullopt;
      return read_course(*s);
    });
  }

  std::optional<Course> find_course_by_join_code(const std::string& code) override {
    return guarded("find_course_by_join_code", [&]() -> std::optional<Course> {
      std::lock_guard lock(rm_);
      auto s = r_.cached(std::string(course_select) + "WHERE c.join_code = ?");
      s->bind(1, code);
      if (!s->step()) return std::nullopt;
      return read_course(*s);
    });
  }

  std::vector<Course> list_courses(std::optional<std::int64_t> instructor_id,
                                   std::optional<std::int64_t> student_id) override {
    return guarded("list_courses", [&] {
      std::lock_guard lock(rm_);
      std::vector<Course> out;
      if (student_id) {
        auto s = r_.cached(std::string(course_select) +
                           "WHERE c.id IN (SELECT course_id FROM enrolments WHERE user_id = ?) ORDER BY c.id");
        s->bind(1, *student_id);
        while (s->step()) out.push_back(read_course(*s));
      } else if (instructor_id) {
        auto s = r_.cached(std::string(course_select) + "WHERE c.instructor_id = ? ORDER BY c.id");
        s->bind(1, *instructor_id);
        while (s->step()) out.push_back(read_course(*s));
      } else {
        auto s = r_.cached(std::string(course_select) + "ORDER BY c.id");
        while (s->step()) out.push_back(read_course(*s));
      }
      return out;
    });
  }

  void rename_course(std::int64_t id, const std::string& name) override {
    guarded("rename_course " + std::to_string(id), [&] {
      std::lock_guard lock(wm_);
      w_.cached("UPDATE courses SET name = ? WHERE id = ?")->bind(1, name).bind(2, id).run();
      if (w_.changes() == 0) throw StoreError("no such course");
    });
  }

  std::string rotate_join_code(std::int64_t id, const std::function<std::string()>& join_code) override {
    return guarded("rotate_join_code of course " + std::to_string(id), [&] {
      std::lock_guard lock(wm_);
      for (int tries = 0;; ++tries) {
        const std::string code = join_code();
        auto s = w_.cached("UPDATE courses SET join_code = ? WHERE id = ?");
        s->bind(1, code).bind(2, id);
        try {
          s->run();
          if (w_.changes() == 0) throw StoreError("no such course");
          return code;
        } catch (const StoreError&) {
          if (w_.extended_errcode() != SQLITE_CONSTRAINT_UNIQUE || tries >= 8) throw;
        }
      }
    });
  }

  // -- enrolments ------------------------------------------------------------------------------

  bool enrol(std::int64_t course_id, std::int64_t user_id, std::int64_t now_ms) override {
    return guarded("enrol user " + std::to_string(user_id) + " in course " + std::to_string(course_id), [&] {
      std::lock_guard lock(wm_);
      w_.cached("INSERT OR IGNORE INTO enrolments (course_id, user_id, enrolled_at_ms) VALUES (?, ?, ?)")
          ->bind(1, course_id)
          .bind(2, user_id)
          .bind(3, now_ms)
          .run();
      return w_.changes() > 0;
    });
  }

  bool unenrol(std::int64_t course_id, std::int64_t user_id) override {
    return guarded("unenrol user " + std::to_string(user_id) + " from course " + std::to_string(course_id), [&] {
      std::lock_guard lock(wm_);
      w_.cached("DELETE FROM enrolments WHERE course_id = ? AND user_id = ?")->bind(1, course_id).bind(2, user_id).run();
      return w_.changes() > 0;
    });
  }

  bool is_enrolled(std::int64_t course_id, std::int64_t user_id) override {
    return guarded("is_enrolled", [&] {
      std::lock_guard lock(rm_);
      auto s = r_.cached("SELECT 1 FROM enrolments WHERE course_id = ? AND user_id = ?");
      s->bind(1, course_id).bind(2, user_id);
      return s->step();
    });
  }

  std::vector<User> course_students(std::int64_t course_id) override {
    return guarded("course_students of course " + std::to_string(course_id), [&] {
      std::lock_guard lock(rm_);
      auto s = r_.cached(
          "SELECT u.id, u.username, u.role, u.created_at_ms FROM enrolments e JOIN users u ON u.id = e.user_id "
          "WHERE e.course_id = ? ORDER BY u.username");
      s->bind(1, course_id);
      std::vector<User> out;
      while (s->step()) {
        User u;
        u.id = s->int64(0);
        u.username = s->text(1);
        u.role = parse_role(s->text(2)).value_or(Role::student);
        u.created_at_ms = s->int64(3);
        out.push_back(std::move(u));
      }
      return out;
    });
  }

  // -- assignments -----------------------------------------------------------------------------

  std::int64_t create_assignment(const AssignmentRecord& a) override {
    return guarded("create_assignment in course " + std::to_string(a.course_id), [&] {
      const std::string spec = a.spec.dump();
      std::lock_guard lock(wm_);
      auto s = w_.cached(
          "INSERT INTO assignments (course_id, title, spec, max_points, deadline_ms, attempt_limit, rig_required, "
          "rubric_version, created_at_ms, updated_at_ms) VALUES (?, ?, ?, ?, ?, ?, ?, 1, ?, ?)");
      s->bind(1, a.course_id).bind(2, a.title).bind(3, spec).bind(4, a.max_points);
      bind_optional(*s, 5, a.deadline_ms);
      bind_optional(*s, 6, a.attempt_limit);
      s->bind(7, a.rig_required ? 1 : 0).bind(8, a.created_at_ms).bind(9, a.created_at_ms);
      s->run();
      return w_.last_insert_rowid();
    });
  }

  std::optional<AssignmentRecord> get_assignment(std::int64_t id) override {
    return guarded("get_assignment " + std::to_string(id), [&]() -> std::optional<AssignmentRecord> {
      std::lock_guard lock(rm_);
      auto s = r_.cached(std::string(assignment_select) + "WHERE id = ?");
      s->bind(1, id);
      if (!s->step()) return std::nullopt;
      return read_assignment(*s);
    });
  }

  std::vector<AssignmentRecord> list_assignments(std::int64_t course_id) override {
    return guarded("list_assignments of course " + std::to_string(course_id), [&] {
      std::lock_guard lock(rm_);
      auto s = r_.cached(std::string(assignment_select) + "WHERE course_id = ? ORDER BY id");
      s->bind(1, course_id);
      std::vector<AssignmentRecord> out;
      while (s->step()) out.push_back(read_assignment(*s));
      return out;
    });
  }

  void update_assignment(std::int64_t id, const AssignmentUpdate& u) override {
    guarded("update_assignment " + std::to_string(id), [&] {
      std::lock_guard lock(wm_);
      Transaction tx(w_);
      AssignmentRecord a;
      {
        auto s = w_.cached(std::string(assignment_select) + "WHERE id = ?");
        s->bind(1, id);
        if (!s->step()) throw StoreError("no such assignment");
        a = read_assignment(*s);
      }
      if (u.title) a.title = *u.title;
      if (u.spec) {
        a.spec = *u.spec;
        a.max_points = u.max_points;
        ++a.rubric_version;
      }
      if (u.deadline_ms) a.deadline_ms = *u.deadline_ms;
      if (u.attempt_limit) a.attempt_limit = *u.attempt_limit;
      if (u.rig_required) a.rig_required = *u.rig_required;
      {
        auto s = w_.cached(
            "UPDATE assignments SET title = ?, spec = ?, max_points = ?, deadline_ms = ?, attempt_limit = ?, "
            "rig_required = ?, rubric_version = ?, updated_at_ms = ? WHERE id = ?");
        s->bind(1, a.title).bind(2, a.spec.dump()).bind(3, a.max_points);
        bind_optional(*s, 4, a.deadline_ms);
        bind_optional(*s, 5, a.attempt_limit);
        s->bind(6, a.rig_required ? 1 : 0).bind(7, a.rubric_version).bind(8, u.now_ms).bind(9, id);
        s->run();
      }
      tx.commit();
    });
  }

  bool delete_assignment(std::int64_t id) override {
    return guarded("delete_assignment " + std::to_string(id), [&] {
      std::lock_guard lock(wm_);
      w_.cached("DELETE FROM assignments WHERE id = ?")->bind(1, id).run();
      return w_.changes() > 0;
    });
  }

  // -- submissions -----------------------------------------------------------------------------

  std::optional<SubmissionCreated> create_submission(const NewSubmission& n) override {
    return guarded("create_submission to assignment " + std::to_string(n.assignment_id),
                   [&]() -> std::optional<SubmissionCreated> {
      const std::string source = n.source.dump(), submission = n.submission.dump(), controller = n.controller.dump();
      std::lock_guard lock(wm_);
      Transaction tx(w_);
      SubmissionCreated out;
      {
        auto s = w_.cached("SELECT count(*), coalesce(max(attempt), 0) FROM submissions WHERE assignment_id = ? AND student_id = ?");
        s->bind(1, n.assignment_id).bind(2, n.student_id);
        s->step();
        if (n.attempt_limit && s->int64(0) >= *n.attempt_limit) return std::nullopt;
        out.attempt = s->int64(1) + 1;
      }
      {
        auto s = w_.cached(
            "INSERT INTO submissions (assignment_id, student_id, attempt, source, run_id, submission, controller, "
            "submitted_at_ms) VALUES (?, ?, ?, ?, ?, ?, ?, ?)");
        s->bind(1, n.assignment_id).bind(2, n.student_id).bind(3, out.attempt).bind(4, source);
        if (n.source.is_object() && n.source.contains("run_id") && n.source["run_id"].is_number_integer())
          s->bind(5, n.source["run_id"].get<std::int64_t>());
        else
          s->bind_null(5);
        s->bind(6, submission).bind(7, controller).bind(8, n.now_ms);
        s->run();
        out.submission_id = w_.last_insert_rowid();
      }
      out.job_id = insert_job("grade", n.assignment_id, n.student_id, n.now_ms);
      w_.cached("INSERT INTO grading_job_items (job_id, submission_id) VALUES (?, ?)")
          ->bind(1, out.job_id)
          .bind(2, out.submission_id)
          .run();
      tx.commit();
      return out;
    });
  }

  std::int64_t count_attempts(std::int64_t assignment_id, std::int64_t student_id) override {
    return guarded("count_attempts", [&] {
      std::lock_guard lock(rm_);
      auto s = r_.cached("SELECT count(*) FROM submissions WHERE assignment_id = ? AND student_id = ?");
      s->bind(1, assignment_id).bind(2, student_id);
      s->step();
      return s->int64(0);
    });
  }

  std::int64_t count_pending_submissions(std::int64_t student_id) override {
    return guarded("count_pending_submissions", [&] {
      std::lock_guard lock(rm_);
      auto s = r_.cached("SELECT count(*) FROM submissions WHERE student_id = ? AND status IN ('queued', 'grading')");
      s->bind(1, student_id);
      s->step();
      return s->int64(0);
    });
  }

  std::optional<SubmissionRecord> get_submission(std::int64_t id) override {
    return guarded("get_submission " + std::to_string(id), [&]() -> std::optional<SubmissionRecord> {
      std::lock_guard lock(rm_);
      auto s = r_.cached(std::string(submission_select) + "WHERE s.id = ?");
      s->bind(1, id);
      if (!s->step()) return std::nullopt;
      return read_submission(*s);
    });
  }

  std::vector<SubmissionRecord> list_submissions(std::int64_t assignment_id,
                                                 std::optional<std::int64_t> student_id) override {
    return guarded("list_submissions of assignment " + std::to_string(assignment_id), [&] {
      std::lock_guard lock(rm_);
      std::vector<SubmissionRecord> out;
      if (student_id) {
        auto s = r_.cached(std::string(submission_select) +
                           "WHERE s.assignment_id = ? AND s.student_id = ? ORDER BY s.id DESC");
        s->bind(1, assignment_id).bind(2, *student_id);
        while (s->step()) out.push_back(read_submission(*s));
      } else {
        auto s = r_.cached(std::string(submission_select) + "WHERE s.assignment_id = ? ORDER BY s.id DESC");
        s->bind(1, assignment_id);
        while (s->step()) out.push_back(read_submission(*s));
      }
      return out;
    });
  }

  std::vector<SubmissionRecord> student_submissions(std::int64_t course_id, std::int64_t student_id) override {
    return guarded("student_submissions", [&] {
      std::lock_guard lock(rm_);
      auto s = r_.cached(std::string(submission_select) +
                         "WHERE s.student_id = ? AND s.assignment_id IN (SELECT id FROM assignments WHERE course_id = ?) "
                         "ORDER BY s.id DESC");
      s->bind(1, student_id).bind(2, course_id);
      std::vector<SubmissionRecord> out;
      while (s->step()) out.push_back(read_submission(*s));
      return out;
    });
  }

  std::vector<GradeRecord> grade_history(std::int64_t submission_id) override {
    return guarded("grade_history of submission " + std::to_string(submission_id), [&] {
      std::lock_guard lock(rm_);
      auto s = r_.cached(
          "SELECT id, job_id, rubric_version, grade, student_view, points, max_points, software_version, graded_at_ms "
          "FROM grades WHERE submission_id = ? ORDER BY id");
      s->bind(1, submission_id);
      std::vector<GradeRecord> out;
      while (s->step()) out.push_back(read_grade(*s, 0, submission_id));
      return out;
    });
  }

  std::vector<OverrideRecord> override_history(std::int64_t submission_id) override {
    return guarded("override_history of submission " + std::to_string(submission_id), [&] {
      std::lock_guard lock(rm_);
      auto s = r_.cached(
          "SELECT o.id, o.points, o.comment, o.by_id, u.username, o.at_ms FROM grade_overrides o "
          "JOIN users u ON u.id = o.by_id WHERE o.submission_id = ? ORDER BY o.id");
      s->bind(1, submission_id);
      std::vector<OverrideRecord> out;
      while (s->step()) out.push_back(read_override(*s, 0, submission_id));
      return out;
    });
  }

  std::int64_t add_override(std::int64_t submission_id, double points, const std::string& comment, std::int64_t by_id,
                            std::int64_t now_ms) override {
    return guarded("add_override to submission " + std::to_string(submission_id), [&] {
      std::lock_guard lock(wm_);
      w_.cached("INSERT INTO grade_overrides (submission_id, points, comment, by_id, at_ms) VALUES (?, ?, ?, ?, ?)")
          ->bind(1, submission_id)
          .bind(2, points)
          .bind(3, comment)
          .bind(4, by_id)
          .bind(5, now_ms)
          .run();
      return w_.last_insert_rowid();
    });
  }

  // -- jobs ------------------------------------------------------------------------------------

  std::int64_t create_regrade_job(std::int64_t assignment_id, std::int64_t created_by, std::int64_t now_ms) override {
    return guarded("create_regrade_job for assignment " + std::to_string(assignment_id), [&] {
      std::lock_guard lock(wm_);
      Transaction tx(w_);
      const std::int64_t id = insert_job("regrade", assignment_id, created_by, now_ms);
      w_.cached("INSERT INTO grading_job_items (job_id, submission_id) SELECT ?, id FROM submissions WHERE assignment_id = ?")
          ->bind(1, id)
          .bind(2, assignment_id)
          .run();
      w_.cached("UPDATE submissions SET status = 'queued' WHERE assignment_id = ?")->bind(1, assignment_id).run();
      tx.commit();
      return id;
    });
  }

  std::optional<JobRecord> get_job(std::int64_t id) override {
    return guarded("get_job " + std::to_string(id), [&]() -> std::optional<JobRecord> {
      std::lock_guard lock(rm_);
      Transaction tx(r_, Transaction::Kind::deferred);
      auto j = read_job(r_, std::string(job_select) + "WHERE id = ?", id);
      tx.commit();
      return j;
    });
  }

  std::optional<JobRecord> next_queued_job() override {
    return guarded("next_queued_job", [&]() -> std::optional<JobRecord> {
      std::lock_guard lock(rm_);
      Transaction tx(r_, Transaction::Kind::deferred);
      auto j = read_job(r_, std::string(job_select) + "WHERE status = 'queued' ORDER BY id LIMIT 1", std::nullopt);
      tx.commit();
      return j;
    });
  }

  void start_job(std::int64_t id, std::int64_t total, std::int64_t now_ms) override {
    guarded("start_job " + std::to_string(id), [&] {
      std::lock_guard lock(wm_);
      Transaction tx(w_);
      w_.cached("UPDATE grading_jobs SET status = 'running', done = 0, total = ?, started_at_ms = ? WHERE id = ?")
          ->bind(1, total)
          .bind(2, now_ms)
          .bind(3, id)
          .run();
      if (w_.changes() == 0) throw StoreError("no such job");
      w_.cached("UPDATE submissions SET status = 'grading' WHERE id IN "
                "(SELECT submission_id FROM grading_job_items WHERE job_id = ?)")
          ->bind(1, id)
          .run();
      tx.commit();
    });
  }

  void update_job_progress(std::int64_t id, std::int64_t done, std::int64_t total) override {
    guarded("update_job_progress " + std::to_string(id), [&] {
      std::lock_guard lock(wm_);
      w_.cached("UPDATE grading_jobs SET done = ?, total = ? WHERE id = ?")->bind(1, done).bind(2, total).bind(3, id).run();
    });
  }

  std::int64_t store_grade(const GradeRecord& g) override {
    return guarded("store_grade of submission " + std::to_string(g.submission_id), [&] {
      const std::string grade = g.grade.dump(), student = g.student_view.dump();
      std::lock_guard lock(wm_);
      Transaction tx(w_);
      auto s = w_.cached(
          "INSERT INTO grades (submission_id, job_id, rubric_version, grade, student_view, points, max_points, "
          "software_version, graded_at_ms) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)");
      s->bind(1, g.submission_id);
      bind_optional(*s, 2, g.job_id);
      s->bind(3, g.rubric_version).bind(4, grade).bind(5, student).bind(6, g.points).bind(7, g.max_points);
      s->bind(8, g.software_version).bind(9, g.graded_at_ms);
      s->run();
      const std::int64_t id = w_.last_insert_rowid();
      w_.cached("UPDATE submissions SET latest_grade_id = ?, status = 'graded', error = NULL WHERE id = ?")
          ->bind(1, id)
          .bind(2, g.submission_id)
          .run();
      tx.commit();
      return id;
    });
  }

  void refuse_submission(std::int64_t submission_id, const json& error) override {
    guarded("refuse_submission " + std::to_string(submission_id), [&] {
      std::lock_guard lock(wm_);
      w_.cached("UPDATE submissions SET status = 'refused', error = ? WHERE id = ?")
          ->bind(1, error.dump())
          .bind(2, submission_id)
          .run();
    });
  }

  void finish_job(std::int64_t id, const std::string& status, const std::string& error, std::int64_t done,
                  std::int64_t total, std::int64_t now_ms) override {
    guarded("finish_job " + std::to_string(id), [&] {
      if (status != "done" && status != "failed") throw StoreError("status '" + status + "' is not done or failed");
      std::lock_guard lock(wm_);
      Transaction tx(w_);
      w_.cached("UPDATE grading_jobs SET status = ?, error = ?, done = ?, total = ?, finished_at_ms = ? WHERE id = ?")
          ->bind(1, status)
          .bind(2, error)
          .bind(3, done)
          .bind(4, total)
          .bind(5, now_ms)
          .bind(6, id)
          .run();
      if (status == "failed") {
        const std::string refusal = json{{"error", "grading failed: " + error}}.dump();
        w_.cached("UPDATE submissions SET "
                  "error = CASE WHEN latest_grade_id IS NULL THEN ? ELSE error END, "
                  "status = CASE WHEN latest_grade_id IS NULL THEN 'refused' ELSE 'graded' END "
                  "WHERE status IN ('queued', 'grading') AND id IN "
                  "(SELECT submission_id FROM grading_job_items WHERE job_id = ?)")
            ->bind(1, refusal)
            .bind(2, id)
            .run();
      }
      tx.commit();
    });
  }

  int requeue_running_jobs() override {
    return guarded("requeue_running_jobs", [&] {
      std::lock_guard lock(wm_);
      w_.cached("UPDATE grading_jobs SET status = 'queued', done = 0 WHERE status = 'running'")->run();
      return w_.changes();
    });
  }

 private:
  // Under the write lock.
  std::int64_t insert_job(const char* kind, std::int64_t assignment_id, std::int64_t created_by, std::int64_t now_ms) {
    w_.cached("INSERT INTO grading_jobs (kind, assignment_id, created_by, created_at_ms) VALUES (?, ?, ?, ?)")
        ->bind(1, kind)
        .bind(2, assignment_id)
        .bind(3, created_by)
        .bind(4, now_ms)
        .run();
    return w_.last_insert_rowid();
  }

  // Under the read lock, in a transaction.
  static std::optional<JobRecord> read_job(Database& db, const std::string& sql, std::optional<std::int64_t> id) {
    JobRecord j;
    {
      auto s = db.cached(sql);
      if (id) s->bind(1, *id);
      if (!s->step()) return std::nullopt;
      j.id = s->int64(0);
      j.kind = s->text(1);
      j.assignment_id = s->int64(2);
      j.created_by = s->int64(3);
      j.status = s->text(4);
      j.done = s->int64(5);
      j.total = s->int64(6);
      j.error = s->text(7);
      j.created_at_ms = s->int64(8);
      j.started_at_ms = s->optional_int64(9);
      j.finished_at_ms = s->optional_int64(10);
    }
    auto s = db.cached("SELECT submission_id FROM grading_job_items WHERE job_id = ? ORDER BY submission_id");
    s->bind(1, j.id);
    while (s->step()) j.submission_ids.push_back(s->int64(0));
    return j;
  }

  std::recursive_mutex& wm_;
  Database& w_;
  std::recursive_mutex& rm_;
  Database& r_;
};

}  // namespace

std::unique_ptr<CourseStore> make_course_store(std::recursive_mutex& write_mutex, Database& writer, std::recursive_mutex& read_mutex,
                                               Database& reader) {
  return std::make_unique<SqliteCourseStore>(write_mutex, writer, read_mutex, reader);
}

}  // namespace maglev::server::sqlite
