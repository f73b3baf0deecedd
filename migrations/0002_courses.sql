-- 0002_courses: courses, enrolments, assignments, submissions, grades (with history),
-- overrides and grading jobs (issue 7; docs/grading.md). Applied by open_sqlite_store inside
-- one transaction, which then sets PRAGMA user_version = 2.

CREATE TABLE courses (
  id            INTEGER PRIMARY KEY,
  name          TEXT    NOT NULL,
  instructor_id INTEGER NOT NULL REFERENCES users (id),
  join_code     TEXT    NOT NULL UNIQUE,          -- 8 characters, rotated on request
  created_at_ms INTEGER NOT NULL
);
CREATE INDEX courses_instructor ON courses (instructor_id);

CREATE TABLE enrolments (
  course_id      INTEGER NOT NULL REFERENCES courses (id) ON DELETE CASCADE,
  user_id        INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
  enrolled_at_ms INTEGER NOT NULL,
  PRIMARY KEY (course_id, user_id)
) WITHOUT ROWID;
CREATE INDEX enrolments_user ON enrolments (user_id);

CREATE TABLE assignments (
  id             INTEGER PRIMARY KEY,
  course_id      INTEGER NOT NULL REFERENCES courses (id) ON DELETE CASCADE,
  title          TEXT    NOT NULL,
  spec           TEXT    NOT NULL,                -- grading spec (JSON), as given, validated
  max_points     REAL    NOT NULL,                -- sum of the rubric's points
  deadline_ms    INTEGER,                         -- NULL: none
  attempt_limit  INTEGER CHECK (attempt_limit IS NULL OR attempt_limit >= 1),
  rig_required   INTEGER NOT NULL DEFAULT 0 CHECK (rig_required IN (0, 1)),
  rubric_version INTEGER NOT NULL DEFAULT 1,      -- +1 on every spec change
  created_at_ms  INTEGER NOT NULL,
  updated_at_ms  INTEGER NOT NULL
);
CREATE INDEX assignments_course ON assignments (course_id);

CREATE TABLE submissions (
  id              INTEGER PRIMARY KEY,
  assignment_id   INTEGER NOT NULL REFERENCES assignments (id) ON DELETE CASCADE,
  student_id      INTEGER NOT NULL REFERENCES users (id),
  attempt         INTEGER NOT NULL CHECK (attempt >= 1),
  source          TEXT    NOT NULL,               -- JSON: {"run_id": N} | {"document": true} | {"controller": true}
  run_id          INTEGER REFERENCES runs (id) ON DELETE SET NULL,
  submission      TEXT    NOT NULL,               -- JSON given to the grader
  controller      TEXT    NOT NULL,               -- JSON: the submitted controller
  submitted_at_ms INTEGER NOT NULL,
  status          TEXT    NOT NULL DEFAULT 'queued'
                  CHECK (status IN ('queued', 'grading', 'graded', 'refused')),
  error           TEXT,                           -- JSON refusal, or NULL
  latest_grade_id INTEGER,                        -- grades.id of the latest grade, NULL until graded
  UNIQUE (assignment_id, student_id, attempt)
);
CREATE INDEX submissions_student ON submissions (student_id, assignment_id);

-- Every grade ever given: a regrade adds a row and moves submissions.latest_grade_id.
CREATE TABLE grades (
  id               INTEGER PRIMARY KEY,
  submission_id    INTEGER NOT NULL REFERENCES submissions (id) ON DELETE CASCADE,
  job_id           INTEGER,
  rubric_version   INTEGER NOT NULL,
  grade            TEXT    NOT NULL,              -- JSON: grading::to_json (instructors)
  student_view     TEXT    NOT NULL,              -- JSON: grading::student_view (the student)
  points           REAL    NOT NULL,
  max_points       REAL    NOT NULL,
  software_version TEXT    NOT NULL,
  graded_at_ms     INTEGER NOT NULL
);
CREATE INDEX grades_submission ON grades (submission_id);

-- Instructors' overrides, all kept; the latest one counts.
CREATE TABLE grade_overrides (
  id            INTEGER PRIMARY KEY,
  submission_id INTEGER NOT NULL REFERENCES submissions (id) ON DELETE CASCADE,
  points        REAL    NOT NULL CHECK (points >= 0),
  comment       TEXT    NOT NULL CHECK (length(comment) > 0),
  by_id         INTEGER NOT NULL REFERENCES users (id),
  at_ms         INTEGER NOT NULL
);
CREATE INDEX grade_overrides_submission ON grade_overrides (submission_id);

-- Grading jobs, run one at a time in id order by the server's job runner; a job left running
-- by a stopped server is queued again at the next start.
CREATE TABLE grading_jobs (
  id             INTEGER PRIMARY KEY,
  kind           TEXT    NOT NULL CHECK (kind IN ('grade', 'regrade')),
  assignment_id  INTEGER NOT NULL REFERENCES assignments (id) ON DELETE CASCADE,
  created_by     INTEGER NOT NULL REFERENCES users (id),
  status         TEXT    NOT NULL DEFAULT 'queued' CHECK (status IN ('queued', 'running', 'done', 'failed')),
  done           INTEGER NOT NULL DEFAULT 0,
  total          INTEGER NOT NULL DEFAULT 0,
  error          TEXT    NOT NULL DEFAULT '',
  created_at_ms  INTEGER NOT NULL,
  started_at_ms  INTEGER,
  finished_at_ms INTEGER
);
CREATE INDEX grading_jobs_status ON grading_jobs (status, id);
CREATE INDEX grading_jobs_assignment ON grading_jobs (assignment_id);

CREATE TABLE grading_job_items (
  job_id        INTEGER NOT NULL REFERENCES grading_jobs (id) ON DELETE CASCADE,
  submission_id INTEGER NOT NULL REFERENCES submissions (id) ON DELETE CASCADE,
  PRIMARY KEY (job_id, submission_id)
) WITHOUT ROWID;
CREATE INDEX grading_job_items_submission ON grading_job_items (submission_id);
