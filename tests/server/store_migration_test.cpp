// migrate_store and maglev-lab migrate-store (store_migration.h): an SQLite lab with users,
// tokens, runs with chunks and changes, courses, submissions with grades, an LTI platform and
// a rig station moved to a fresh PostgreSQL database compares equal through the Store, its ids
// go on after the copied ones, and a target that is not empty is refused with nothing written.
#include "lab_client.h"
#include "postgresql.h"

#include "maglev/server/course_store.h"
#include "maglev/server/lti_store.h"
#include "maglev/server/station_store.h"
#include "maglev/server/store.h"
#include "maglev/server/store_migration.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>

using namespace maglev::server;
namespace fs = std::filesystem;

namespace {

struct Fixture {
  fs::path dir;
  fs::path file;
  std::int64_t ada = 0, prof = 0, course = 0, assignment = 0, submission = 0;
  std::vector<std::int64_t> runs;

  Fixture() {
    char tmpl[] = "/tmp/maglev-migrate-XXXXXX";
    dir = mkdtemp(tmpl);
    file = dir / "lab.sqlite";
    auto s = open_sqlite_store(file, lab_test::migrations_dir());
    ada = s->create_user("ada", Role::student, "$argon2id$ada", 10);
    prof = s->create_user("prof", Role::instructor, "$argon2id$prof", 11);
    s->create_token("token-hash", {ada, "api", 9'000'000'000'000});
    for (int r = 0; r < 3; ++r) {
      RunStart start;
      start.owner_id = ada;
      start.document = {{"preset", "cauca-lowcost"}, {"weird", {1e-300, -0.0, "ünï"}}};
      start.preset = "cauca-lowcost";
      start.controller_type = "pd";
      start.rig = "sim:cauca-lowcost";
      start.sample_time_s = 0.001;
      start.samples_planned = 2000;
      start.columns = {"t", "y", "u"};
      start.started_at_ms = 1000 + r;
      start.software_version = "test";
      const auto id = s->create_run(start);
      for (int c = 0; c < 2; ++c) {
        TraceChunk chunk{c * 1000, 1000, std::vector<unsigned char>(1000 * 3 * 8)};
        for (std::size_t i = 0; i < chunk.data.size(); ++i) chunk.data[i] = static_cast<unsigned char>((i * 31 + r) & 0xff);
        s->append_trace_chunk(id, chunk);
      }
      s->add_change(id, {500, 1500, {{"kind", "reference"}, {"value_m", 0.004}}});
      if (r < 2) s->finish_run(id, {"completed", "", {{"iae", 0.25 * r}, {"rmse_m", 1e-5}}, 2000, 1, 5000});
      runs.push_back(id);
    }
    course = s->courses().create_course("Control Lab", prof, [] { return std::string("ABCDEFGH"); }, 20);
    s->courses().enrol(course, ada, 21);
    AssignmentRecord a;
    a.course_id = course;
    a.title = "Lab 1";
    a.spec = {{"name", "x"}};
    a.max_points = 100;
    a.created_at_ms = 22;
    assignment = s->courses().create_assignment(a);
    NewSubmission n;
    n.assignment_id = assignment;
    n.student_id = ada;
    n.source = {{"run_id", runs[0]}};
    n.submission = {{"run", 1}};
    n.controller = {{"type", "pd"}};
    n.now_ms = 30;
    submission = s->courses().create_submission(n)->submission_id;
    GradeRecord g;
    g.submission_id = submission;
    g.rubric_version = 1;
    g.grade = {{"points", 80}};
    g.student_view = {{"points", 80}};
    g.points = 80;
    g.max_points = 100;
    g.software_version = "test";
    g.graded_at_ms = 40;
    s->courses().store_grade(g);
    LtiPlatform p;
    p.name = "Moodle";
    p.issuer = "https://lms.example.edu";
    p.client_id = "client";
    p.auth_endpoint = "https://lms.example.edu/auth";
    p.token_endpoint = "https://lms.example.edu/token";
    p.jwks_url = "https://lms.example.edu/jwks";
    p.deployment_ids = {"1", "2"};
    p.created_at_ms = 50;
    s->lti().create_platform(p);
    s->stations().create_station("room-101", "station-token-hash", 60);
  }
  ~Fixture() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

TEST(StoreMigration, AnSqliteLabMovedToPostgresqlComparesEqual) {
  Fixture f;
  lab_test::PostgresDatabase pg;
  std::vector<std::string> lines;
  const auto report = migrate_store(f.file, pg.url(), lab_test::migrations_dir(), [&](const std::string& l) { lines.push_back(l); });
  EXPECT_EQ(report.trace_bytes, 3 * 2 * 1000 * 3 * 8);
  EXPECT_EQ(report.runs_digest.size(), 64u);
  std::map<std::string, std::int64_t> rows;
  for (const auto& t : report.tables) rows[t.name] = t.rows;
  EXPECT_EQ(rows["users"], 2);
  EXPECT_EQ(rows["runs"], 3);
  EXPECT_EQ(rows["trace_chunks"], 6);
  EXPECT_EQ(rows["grades"], 1);
  EXPECT_EQ(rows["lti_deployments"], 2);
  EXPECT_EQ(rows.count("lab_servers"), 0u);   // runtime state: not copied

  auto a = open_sqlite_store(f.file, lab_test::migrations_dir());
  auto b = open_store(pg.url(), lab_test::migrations_dir());
  ASSERT_EQ(a->list_users().size(), b->list_users().size());
  for (std::size_t i = 0; i < a->list_users().size(); ++i) {
    EXPECT_EQ(a->list_users()[i].id, b->list_users()[i].id);
    EXPECT_EQ(a->list_users()[i].username, b->list_users()[i].username);
    EXPECT_EQ(a->list_users()[i].password_hash, b->list_users()[i].password_hash);
  }
  EXPECT_TRUE(b->find_token("token-hash", 0));
  for (const auto id : f.runs) {
    const auto x = a->get_run(id), y = b->get_run(id);
    ASSERT_TRUE(x && y);
    EXPECT_EQ(x->summary.outcome, y->summary.outcome);
    EXPECT_EQ(x->summary.metrics, y->summary.metrics);
    EXPECT_EQ(x->summary.samples_done, y->summary.samples_done);
    EXPECT_EQ(x->document, y->document);
    EXPECT_EQ(x->columns, y->columns);
    ASSERT_EQ(x->changes.size(), y->changes.size());
    EXPECT_EQ(x->changes[0].change, y->changes[0].change);
    const auto cx = a->trace_chunks(id), cy = b->trace_chunks(id);
    ASSERT_EQ(cx.size(), cy.size());
    for (std::size_t i = 0; i < cx.size(); ++i) EXPECT_EQ(cx[i].data, cy[i].data);   // bit-exact
  }
  RunQuery by_iae;
  by_iae.sort = "iae";
  EXPECT_EQ(a->list_runs(by_iae).total, b->list_runs(by_iae).total);
  EXPECT_EQ(a->stored_bytes(f.ada), b->stored_bytes(f.ada));
  EXPECT_EQ(b->courses().get_course(f.course)->join_code, "ABCDEFGH");
  EXPECT_TRUE(b->courses().is_enrolled(f.course, f.ada));
  const auto sub = b->courses().get_submission(f.submission);
  ASSERT_TRUE(sub && sub->grade);
  EXPECT_EQ(sub->grade->points, 80);
  EXPECT_EQ(sub->status, "graded");
  ASSERT_EQ(b->lti().list_platforms().size(), 1u);
  EXPECT_EQ(b->lti().list_platforms()[0].deployment_ids.size(), 2u);
  EXPECT_EQ(b->stations().list_stations().size(), 1u);
  // New rows get ids after the copied ones.
  const auto cy = b->create_user("cy", Role::student, "h", 70);
  EXPECT_GT(cy, f.prof);
  EXPECT_GT(b->courses().create_course("Second", f.prof, [] { return std::string("ZZZZZZZZ"); }, 71), f.course);

  // Into a database that is not empty: refused, nothing written.
  try {
    migrate_store(f.file, pg.url(), lab_test::migrations_dir());
    ADD_FAILURE() << "migrated into a database with users";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("not empty"), std::string::npos) << e.what();
  }
  EXPECT_EQ(b->count_users(), 3);
}

TEST(StoreMigration, TheCommandLineSaysWhatItCopiedAndRefusesBadArguments) {
  Fixture f;
  lab_test::PostgresDatabase pg;
  int status = -1;
  const std::string bin = MAGLEV_LAB_BIN;
  const std::string out = lab_test::run_command(bin + " migrate-store --from " + f.file.string() + " --to '" + pg.url() +
                                                    "' --migrations " + lab_test::migrations_dir(),
                                                &status);
  EXPECT_EQ(WEXITSTATUS(status), 0) << out;
  EXPECT_NE(out.find("runs digest"), std::string::npos) << out;
  EXPECT_NE(out.find("trace_chunks: 6 rows"), std::string::npos) << out;
  const std::string again = lab_test::run_command(bin + " migrate-store --from " + f.file.string() + " --to '" + pg.url() +
                                                      "' --migrations " + lab_test::migrations_dir(),
                                                  &status);
  EXPECT_EQ(WEXITSTATUS(status), 1) << again;
  EXPECT_NE(again.find("not empty"), std::string::npos) << again;
  const std::string bad = lab_test::run_command(bin + " migrate-store --from " + f.file.string() + " --to other.sqlite", &status);
  EXPECT_EQ(WEXITSTATUS(status), 2) << bad;
  EXPECT_NE(bad.find("not a postgresql:// URL"), std::string::npos) << bad;
}

}  // namespace
