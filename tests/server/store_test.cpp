// Tests of the store (store.h, server/lib/sql_store.cpp): migrations and schema versions, users,
// tokens, the run lifecycle with bit-exact traces, list_runs (filters, sorts, paging, query
// plans), SQL metacharacters, crash recovery, cascading deletes, online backup under concurrent
// writes and the integrity check. The tests of what both engines do (the OnEngine suites) run on
// SQLite (temporary files) and on PostgreSQL (a fresh database on the test cluster); the
// migrations, backup and query-plan tests are SQLite's.
#include "test_paths.h"
#include "maglev/server/store.h"

#include "postgres.h"      // white box (server/lib): raw connections
#include "postgresql.h"
#include "sqlite.h"
#include "sql.h"
#include "sql_store.h"  // and list_runs_sql

#include <gtest/gtest.h>

#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <set>
#include <thread>

namespace maglev::server {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

fs::path migrations_dir() {
  if (const char* env = std::getenv("MAGLEV_MIGRATIONS"); env != nullptr && *env != '\0') return env;
  return fs::path(MAGLEV_SOURCE_DIR) / "migrations";
}

// A fresh directory under the system temporary directory, removed with its contents.
class TempDir {
 public:
  TempDir() {
    static std::atomic<int> counter{0};
    const auto stamp = std::chrono::steady_clock::now().time_since_epoch().count();
    path_ = fs::temp_directory_path() /
            ("maglev_store_test_" + std::to_string(stamp) + "_" + std::to_string(counter++));
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const fs::path& path() const { return path_; }
  fs::path operator/(const std::string& name) const { return path_ / name; }

 private:
  fs::path path_;
};

void write_text(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

// A raw connection to a store's file, for what the interface does not show.
sqlite::Database raw(const fs::path& path) {
  return sqlite::Database(path.string(), SQLITE_OPEN_READWRITE);
}

std::int64_t scalar(sqlite::Database& db, const std::string& sql) {
  auto s = db.prepare(sql);
  EXPECT_TRUE(s.step()) << sql;
  return s.int64(0);
}

bool has_table(sqlite::Database& db, const std::string& name) {
  auto s = db.prepare("SELECT count(*) FROM sqlite_schema WHERE type = 'table' AND name = ?");
  s.bind(1, name);
  s.step();
  return s.int64(0) == 1;
}

// Store tests that run on both engines: the store is opened on the test's database, SQLite's
// file or a fresh PostgreSQL database; open() again is the same database after a restart.
class OnEngine : public ::testing::TestWithParam<lab_test::Engine> {
 protected:
  std::unique_ptr<Store> open() { return open_store(database(), migrations_dir()); }
  const std::string& database() {
    if (!db_) db_.emplace(GetParam(), (dir_ / "lab.db").string());
    return db_->database();
  }
  // A raw connection to the database, for what the interface does not show.
  std::unique_ptr<sql::Database> raw_connection() {
    if (GetParam() == lab_test::Engine::postgresql) return std::make_unique<postgres::Database>(database());
    return std::make_unique<sqlite::Database>(database(), SQLITE_OPEN_READWRITE);
  }
  std::int64_t scalar_of(const std::string& sql) { return raw_connection()->row<std::int64_t>(sql); }
  bool sqlite() const { return GetParam() == lab_test::Engine::sqlite; }

  TempDir dir_;
  std::optional<lab_test::EngineDatabase> db_;
};

#define ON_BOTH_ENGINES(suite)                                                                         \
  INSTANTIATE_TEST_SUITE_P(Engines, suite, ::testing::Values(lab_test::Engine::sqlite, lab_test::Engine::postgresql), \
                           lab_test::engine_name)

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const StoreError& e) {
    return e.what();
  }
  return "(no StoreError)";
}

std::vector<std::string> trace_columns(int n = 8) {
  std::vector<std::string> c;
  for (int i = 0; i < n; ++i) c.push_back("c" + std::to_string(i));
  return c;
}

RunStart run_start(std::int64_t owner, const std::string& preset = "default",
                   std::int64_t started_at_ms = 1'700'000'000'000, int columns = 8) {
  RunStart s;
  s.owner_id = owner;
  s.document = {{"preset", preset}, {"duration_s", 10.0}, {"controller", {{"type", "lqr"}}}};
  s.preset = preset;
  s.controller_type = "lqr";
  s.rig = "sim:" + preset;
  s.sample_time_s = 0.001;
  s.samples_planned = 10'000;
  s.columns = trace_columns(columns);
  s.started_at_ms = started_at_ms;
  s.software_version = "0.1.0";
  return s;
}

// `rows` rows of `columns` float64 starting at `first`, little-endian, row-major; the values
// are a function of (sample, column, salt) so any chunk can be checked later.
TraceChunk make_chunk(std::int64_t first, std::int64_t rows, int columns, double salt = 0.0) {
  static_assert(std::endian::native == std::endian::little, "the test writes native doubles");
  TraceChunk c{first, rows, {}};
  c.data.resize(static_cast<std::size_t>(rows * columns) * 8);
  for (std::int64_t r = 0; r < rows; ++r) {
    for (int k = 0; k < columns; ++k) {
      const double v = std::sin(static_cast<double>(first + r) * 0.001 + k) * (k + 1) + salt;
      std::memcpy(c.data.data() + static_cast<std::size_t>((r * columns + k) * 8), &v, 8);
    }
  }
  return c;
}

RunFinish finish_with(const std::string& outcome, json metrics, std::int64_t samples_done = 0) {
  RunFinish f;
  f.outcome = outcome;
  f.reason = outcome == "completed" ? "" : "because";
  f.metrics = std::move(metrics);
  f.samples_done = samples_done;
  f.late_ticks = 3;
  f.ended_at_ms = 1'700'000'010'000;
  return f;
}

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

std::unique_ptr<Store> memory_store() { return open_sqlite_store(":memory:", migrations_dir()); }

// ---------------------------------------------------------------------------------------------
// Migrations

TEST(StoreMigrations, AppliedAndUserVersionSet) {
  const int latest = latest_migration(migrations_dir());
  ASSERT_GE(latest, 1);
  EXPECT_EQ(memory_store()->schema_version(), latest);

  TempDir dir;
  const auto file = dir / "lab.db";
  EXPECT_EQ(open_sqlite_store(file, migrations_dir())->schema_version(), latest);
  {
    auto db = raw(file);
    EXPECT_EQ(scalar(db, "PRAGMA user_version"), latest);
    for (const char* table : {"users", "tokens", "runs", "run_changes", "trace_chunks", "courses", "enrolments",
                              "assignments", "submissions", "grades", "grade_overrides", "grading_jobs",
                              "grading_job_items", "server_secrets"})
      EXPECT_TRUE(has_table(db, table)) << table;
    auto mode = db.prepare("PRAGMA journal_mode");
    ASSERT_TRUE(mode.step());
    EXPECT_EQ(mode.text(0), "wal");
  }
  // Opening again applies nothing and keeps the data.
  {
    auto store = open_sqlite_store(file, migrations_dir());
    store->create_user("ada", Role::admin, "h", 1);
  }
  auto store = open_sqlite_store(file, migrations_dir());
  EXPECT_EQ(store->schema_version(), latest);
  EXPECT_EQ(store->count_users(), 1);
}

TEST(StoreMigrations, LatestMigrationScansTheDirectory) {
  TempDir dir;
  write_text(dir / "0001_first.sql", "CREATE TABLE a (x);");
  write_text(dir / "0002_second.sql", "CREATE TABLE b (x);");
  write_text(dir / "README.md", "not a migration");
  write_text(dir / "0003_backup.sql.orig", "not a migration either");
  write_text(dir / "3_short.sql", "nor this");
  EXPECT_EQ(latest_migration(dir.path()), 2);
  EXPECT_EQ(open_sqlite_store(":memory:", dir.path())->schema_version(), 2);

  write_text(dir / "0004_gap.sql", "CREATE TABLE d (x);");
  EXPECT_NE(error_of([&] { latest_migration(dir.path()); }).find("no migration 3"), std::string::npos);
  fs::remove(dir / "0004_gap.sql");
  write_text(dir / "0002_twin.sql", "CREATE TABLE c (x);");
  EXPECT_NE(error_of([&] { latest_migration(dir.path()); }).find("same number"), std::string::npos);

  EXPECT_NE(error_of([&] { latest_migration(dir / "absent"); }).find("does not exist"), std::string::npos);
}

TEST(StoreMigrations, NewerDatabaseIsRefused) {
  TempDir dir;
  const auto file = dir / "lab.db";
  const int latest = latest_migration(migrations_dir());
  open_sqlite_store(file, migrations_dir());
  {
    auto db = raw(file);
    db.exec("PRAGMA user_version = " + std::to_string(latest + 6), "test");
  }
  const std::string message = error_of([&] { open_sqlite_store(file, migrations_dir()); });
  EXPECT_NE(message.find("database schema version " + std::to_string(latest + 6) +
                         " is newer than this maglev-lab (" + std::to_string(latest) +
                         "); upgrade maglev-lab"),
            std::string::npos)
      << message;
  EXPECT_NE(message.find(file.string()), std::string::npos) << message;
  auto db = raw(file);
  EXPECT_EQ(scalar(db, "PRAGMA user_version"), latest + 6);  // left alone
}

TEST(StoreMigrations, FailingMigrationRollsBackAndNamesTheFile) {
  TempDir dir;
  const auto migrations = dir / "migrations";
  fs::create_directories(migrations);
  for (const auto& entry : fs::directory_iterator(migrations_dir()))
    if (entry.path().extension() == ".sql")
      fs::copy_file(entry.path(), migrations / entry.path().filename().string());
  const int latest = latest_migration(migrations);
  char name[32];
  std::snprintf(name, sizeof name, "%04d_broken.sql", latest + 1);
  write_text(migrations / name,
             "CREATE TABLE extra (x INTEGER);\n"
             "INSERT INTO extra VALUES (1);\n"
             "INSERT INTO no_such_table VALUES (1);\n");
  const auto file = dir / "lab.db";
  const std::string message = error_of([&] { open_sqlite_store(file, migrations); });
  EXPECT_NE(message.find(name), std::string::npos) << message;
  EXPECT_NE(message.find("no such table: no_such_table"), std::string::npos) << message;
  {
    auto db = raw(file);
    EXPECT_EQ(scalar(db, "PRAGMA user_version"), latest);  // the earlier migrations stay
    EXPECT_TRUE(has_table(db, "runs"));
    EXPECT_FALSE(has_table(db, "extra"));  // the failed one left nothing
  }
  // Fixed, it applies on the next start.
  write_text(migrations / name, "CREATE TABLE extra (x INTEGER);\n");
  EXPECT_EQ(open_sqlite_store(file, migrations)->schema_version(), latest + 1);
}

TEST(StoreMigrations, UnopenableFileIsReported) {
  TempDir dir;
  write_text(dir / "junk.db", std::string(4096, 'x'));
  const std::string message = error_of([&] { open_sqlite_store(dir / "junk.db", migrations_dir()); });
  EXPECT_NE(message.find("junk.db"), std::string::npos) << message;
  EXPECT_NE(message.find("not a database"), std::string::npos) << message;
  EXPECT_NE(error_of([&] { open_sqlite_store(dir / "no" / "such" / "dir.db", migrations_dir()); })
                .find("cannot open"),
            std::string::npos);
}

// The suites that run on both engines.
using StoreUsers = OnEngine;
using StoreTokens = OnEngine;
using StoreRuns = OnEngine;
using StoreBatch = OnEngine;
using StoreConcurrency = OnEngine;
using StoreTiming = OnEngine;
ON_BOTH_ENGINES(StoreUsers);
ON_BOTH_ENGINES(StoreTokens);
ON_BOTH_ENGINES(StoreRuns);
ON_BOTH_ENGINES(StoreBatch);
ON_BOTH_ENGINES(StoreConcurrency);
ON_BOTH_ENGINES(StoreTiming);

// ---------------------------------------------------------------------------------------------
// Users and tokens

TEST_P(StoreUsers, CreateFindDuplicate) {
  auto store = open();
  EXPECT_EQ(store->count_users(), 0);
  const auto ada = store->create_user("ada", Role::admin, "$argon2id$ada", 100);
  const auto bob = store->create_user("bob", Role::student, "$argon2id$bob", 200);
  EXPECT_NE(ada, bob);
  const auto found = store->find_user("ada");
  ASSERT_TRUE(found);
  EXPECT_EQ(found->id, ada);
  EXPECT_EQ(found->username, "ada");
  EXPECT_EQ(found->role, Role::admin);
  EXPECT_EQ(found->password_hash, "$argon2id$ada");
  EXPECT_EQ(found->created_at_ms, 100);
  ASSERT_TRUE(store->find_user(bob));
  EXPECT_EQ(store->find_user(bob)->username, "bob");
  EXPECT_FALSE(store->find_user("carol"));
  EXPECT_FALSE(store->find_user("ADA"));  // exact match
  EXPECT_FALSE(store->find_user(std::int64_t{999}));

  const std::string message = error_of([&] { store->create_user("ada", Role::student, "x", 1); });
  EXPECT_NE(message.find("create_user 'ada'"), std::string::npos) << message;
  EXPECT_NE(message.find("already exists"), std::string::npos) << message;
  EXPECT_NE(error_of([&] { store->create_user("", Role::student, "x", 1); }).find("empty"), std::string::npos);

  store->set_password_hash(bob, "$argon2id$new");
  EXPECT_EQ(store->find_user("bob")->password_hash, "$argon2id$new");
  EXPECT_NE(error_of([&] { store->set_password_hash(999, "x"); }).find("no such user"), std::string::npos);

  const auto users = store->list_users();
  ASSERT_EQ(users.size(), 2u);
  EXPECT_EQ(users[0].username, "ada");
  EXPECT_EQ(users[1].username, "bob");
  EXPECT_EQ(store->count_users(), 2);

  EXPECT_STREQ(to_string(Role::instructor), "instructor");
  EXPECT_EQ(parse_role("instructor"), Role::instructor);
  EXPECT_FALSE(parse_role("root"));
}

TEST_P(StoreTokens, ExpiryAndDeletion) {
  auto store = open();
  const auto ada = store->create_user("ada", Role::admin, "h", 0);
  store->create_token("hash-1", {ada, "session", 5000});
  store->create_token("hash-2", {ada, "api", 9000});
  const auto t = store->find_token("hash-1", 4999);
  ASSERT_TRUE(t);
  EXPECT_EQ(t->user_id, ada);
  EXPECT_EQ(t->kind, "session");
  EXPECT_EQ(t->expires_at_ms, 5000);
  EXPECT_FALSE(store->find_token("hash-1", 5000));  // valid while now < expires_at_ms
  EXPECT_FALSE(store->find_token("hash-1", 6000));
  EXPECT_TRUE(store->find_token("hash-2", 6000));
  EXPECT_FALSE(store->find_token("hash-3", 0));

  EXPECT_NE(error_of([&] { store->create_token("hash-1", {ada, "api", 1}); }).find("exists"), std::string::npos);
  EXPECT_NE(error_of([&] { store->create_token("hash-9", {424242, "api", 1}); }).find("no such user"),
            std::string::npos);

  store->delete_token("hash-2");
  EXPECT_FALSE(store->find_token("hash-2", 0));
  store->delete_token("hash-2");  // absent: nothing to do
}

TEST_P(StoreTokens, PurgeDeletesOnlyExpiredTokens) {
  auto store = open();
  const auto ada = store->create_user("ada", Role::admin, "h", 0);
  store->create_token("old-1", {ada, "session", 1000});
  store->create_token("old-2", {ada, "api", 2000});
  store->create_token("edge", {ada, "api", 3000});
  store->create_token("live", {ada, "api", 9000});
  EXPECT_EQ(store->purge_expired_tokens(3000), 3);   // expired at now = expires_at_ms, as find_token says
  EXPECT_TRUE(store->find_token("live", 3000));
  // The purged rows are gone, not just hidden: an earlier "now" does not find them again.
  EXPECT_FALSE(store->find_token("old-1", 0));
  EXPECT_FALSE(store->find_token("edge", 0));
  EXPECT_TRUE(store->find_token("live", 0));
  EXPECT_EQ(store->purge_expired_tokens(3000), 0);
}

// ---------------------------------------------------------------------------------------------
// Runs

TEST_P(StoreRuns, LifecycleRoundTrip) {
  auto store = open();
  const auto ada = store->create_user("ada", Role::student, "h", 0);
  RunStart start = run_start(ada, "paper-2019");
  start.document["weird"] = {1e-300, -0.0, 0.1, "ünïcødé", nullptr};
  const auto id = store->create_run(start);

  // Running: listed with null metrics and no end.
  auto running = store->get_run(id);
  ASSERT_TRUE(running);
  EXPECT_EQ(running->summary.outcome, "running");
  EXPECT_TRUE(running->summary.metrics.is_null());
  EXPECT_FALSE(running->summary.ended_at_ms);

  store->add_change(id, {250, 1'700'000'000'250, {{"kind", "reference"}, {"offset_m", 0.012}}});
  store->add_change(id, {125, 1'700'000'000'125, {{"kind", "controller"}, {"gains", {1.5, -2.25}}}});

  // Three chunks, the last with awkward values: NaN payloads, infinities, -0, denormals.
  std::vector<TraceChunk> chunks = {make_chunk(0, 1000, 8), make_chunk(1000, 1000, 8), make_chunk(2000, 7, 8)};
  const std::uint64_t specials[] = {0x7ff8000000000001ull, 0xfff0000000000000ull, 0x8000000000000000ull,
                                    0x0000000000000001ull, 0x7fefffffffffffffull};
  for (std::size_t i = 0; i < std::size(specials); ++i)
    std::memcpy(chunks[2].data.data() + i * 8, &specials[i], 8);
  for (const auto& c : chunks) store->append_trace_chunk(id, c);
  store->update_progress(id, 2007, 2);
  EXPECT_EQ(store->get_run(id)->summary.samples_done, 2007);
  EXPECT_EQ(store->get_run(id)->summary.late_ticks, 2);

  const json metrics = {{"iae", 0.0123}, {"ise", 1.5e-7}, {"settling_time_s", nullptr},
                        {"overshoot_pct", 4.5}, {"contact_events", 0}};
  store->finish_run(id, finish_with("completed", metrics, 2007));

  const auto d = store->get_run(id);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->summary.id, id);
  EXPECT_EQ(d->summary.owner_id, ada);
  EXPECT_EQ(d->summary.owner, "ada");
  EXPECT_EQ(d->summary.preset, "paper-2019");
  EXPECT_EQ(d->summary.controller_type, "lqr");
  EXPECT_EQ(d->summary.rig, "sim:paper-2019");
  EXPECT_EQ(d->summary.outcome, "completed");
  EXPECT_EQ(d->summary.reason, "");
  EXPECT_EQ(d->summary.sample_time_s, 0.001);
  EXPECT_EQ(d->summary.samples_planned, 10'000);
  EXPECT_EQ(d->summary.samples_done, 2007);
  EXPECT_EQ(d->summary.late_ticks, 3);
  EXPECT_EQ(d->summary.started_at_ms, start.started_at_ms);
  EXPECT_EQ(d->summary.ended_at_ms, 1'700'000'010'000);
  EXPECT_EQ(d->summary.software_version, "0.1.0");
  EXPECT_EQ(d->summary.metrics, metrics);
  EXPECT_EQ(d->document, start.document);
  EXPECT_TRUE(std::signbit(d->document["weird"][1].get<double>()));
  EXPECT_EQ(d->columns, start.columns);
  ASSERT_EQ(d->changes.size(), 2u);  // in sample order
  EXPECT_EQ(d->changes[0].sample, 125);
  EXPECT_EQ(d->changes[0].at_ms, 1'700'000'000'125);
  EXPECT_EQ(d->changes[0].change["gains"][1], -2.25);
  EXPECT_EQ(d->changes[1].sample, 250);
  EXPECT_EQ(d->changes[1].change["kind"], "reference");

  const auto stored = store->trace_chunks(id);
  ASSERT_EQ(stored.size(), chunks.size());
  for (std::size_t i = 0; i < chunks.size(); ++i) {
    EXPECT_EQ(stored[i].first_sample, chunks[i].first_sample);
    EXPECT_EQ(stored[i].sample_count, chunks[i].sample_count);
    EXPECT_EQ(stored[i].data, chunks[i].data) << "chunk " << i;  // bit-exact
  }

  // A finished run takes nothing more.
  EXPECT_NE(error_of([&] { store->append_trace_chunk(id, make_chunk(2007, 1, 8)); }).find("has ended"),
            std::string::npos);
  EXPECT_NE(error_of([&] { store->add_change(id, {1, 1, {{"kind", "reference"}}}); }).find("has ended"),
            std::string::npos);
  EXPECT_NE(error_of([&] { store->update_progress(id, 1, 1); }).find("has ended"), std::string::npos);
  const std::string again = error_of([&] { store->finish_run(id, finish_with("stopped", nullptr)); });
  EXPECT_NE(again.find("finish_run " + std::to_string(id)), std::string::npos) << again;
  EXPECT_NE(again.find("'completed'"), std::string::npos) << again;
  EXPECT_FALSE(store->get_run(id + 100));
  EXPECT_TRUE(store->trace_chunks(id + 100).empty());
  EXPECT_NE(error_of([&] { store->update_progress(id + 100, 1, 1); }).find("no such run"), std::string::npos);
}

TEST_P(StoreRuns, ChunksAreCheckedAndRunsValidated) {
  auto store = open();
  const auto ada = store->create_user("ada", Role::student, "h", 0);
  const auto id = store->create_run(run_start(ada, "p", 0, 3));
  EXPECT_NE(error_of([&] { store->append_trace_chunk(id, make_chunk(0, 10, 8)); })
                .find("not 10 samples x 3 columns"),
            std::string::npos);
  EXPECT_NE(error_of([&] { store->append_trace_chunk(id, make_chunk(5, 10, 3)); }).find("starts at sample 5"),
            std::string::npos);
  store->append_trace_chunk(id, make_chunk(0, 10, 3));
  const std::string gap = error_of([&] { store->append_trace_chunk(id, make_chunk(11, 10, 3)); });
  EXPECT_NE(gap.find("append_trace_chunk to run " + std::to_string(id)), std::string::npos) << gap;
  EXPECT_NE(gap.find("the stored trace ends at 10"), std::string::npos) << gap;
  EXPECT_NE(error_of([&] { store->append_trace_chunk(id, TraceChunk{10, 0, {}}); }).find("at least one sample"),
            std::string::npos);
  store->append_trace_chunk(id, make_chunk(10, 10, 3));
  EXPECT_EQ(store->trace_chunks(id).size(), 2u);
  EXPECT_NE(error_of([&] { store->append_trace_chunk(9999, make_chunk(0, 1, 3)); }).find("no such run"),
            std::string::npos);

  EXPECT_NE(error_of([&] { store->create_run(run_start(4242)); }).find("no such user"), std::string::npos);
  EXPECT_NE(error_of([&] { store->create_run(run_start(ada, "p", 0, 0)); }).find("trace column"),
            std::string::npos);
  EXPECT_NE(error_of([&] { store->finish_run(id, finish_with("exploded", nullptr)); }).find("'exploded'"),
            std::string::npos);
}

// The writer's flush round: one transaction for all jobs, each job undone alone when it fails.
TEST_P(StoreBatch, OneTransactionWithEachJobIsolated) {
  auto store = open();
  const auto ada = store->create_user("ada", Role::student, "h", 0);
  const auto a = store->create_run(run_start(ada, "a", 0, 3));
  const auto b = store->create_run(run_start(ada, "b", 0, 3));
  const auto c = store->create_run(run_start(ada, "c", 0, 3));
  auto other = raw_connection();   // another connection sees only what is committed
  auto chunks_seen = [&](std::int64_t run) {
    return other->row<std::int64_t>("SELECT count(*) FROM trace_chunks WHERE run_id = ?", run);
  };
  std::int64_t seen_inside = -1;
  std::vector<Store::WriteJob> jobs = {
      [&](Store& st) { st.append_trace_chunk(a, make_chunk(0, 10, 3)); },
      [&](Store& st) { st.append_trace_chunk(a, make_chunk(50, 10, 3)); },   // a gap: refused
      [&](Store& st) { st.append_trace_chunk(a, make_chunk(10, 10, 3)); },
      [&](Store& st) { st.update_progress(a, 20, 1); },
      [&](Store& st) {   // writes, then fails: its write is undone with it
        st.append_trace_chunk(b, make_chunk(0, 10, 3));
        throw std::runtime_error("job failed after writing");
      },
      [&](Store& st) {
        seen_inside = chunks_seen(a);
        st.finish_run(c, finish_with("stopped", json::object()));
      },
  };
  std::vector<std::pair<size_t, std::string>> errors;
  store->write_batch(jobs, [&](size_t i, const std::exception& e) { errors.emplace_back(i, e.what()); });
  EXPECT_EQ(seen_inside, 0) << "the batch's writes were visible before its end: not one transaction";
  ASSERT_EQ(errors.size(), 2u);
  EXPECT_EQ(errors[0].first, 1u);
  EXPECT_NE(errors[0].second.find("the stored trace ends at 10"), std::string::npos) << errors[0].second;
  EXPECT_EQ(errors[1].first, 4u);
  EXPECT_EQ(errors[1].second, "job failed after writing");
  EXPECT_EQ(chunks_seen(a), 2);
  EXPECT_EQ(chunks_seen(b), 0);
  EXPECT_EQ(store->get_run(a)->summary.samples_done, 20);
  EXPECT_EQ(store->get_run(c)->summary.outcome, "stopped");
  // The store still works outside a batch (no transaction or savepoint left open).
  store->append_trace_chunk(b, make_chunk(0, 5, 3));
  EXPECT_EQ(chunks_seen(b), 1);
  store->write_batch({}, [](size_t, const std::exception&) { ADD_FAILURE(); });
}

// Users ada, bob, cy; 30 runs, started one second apart, presets/outcomes/metrics varied.
struct Fixture {
  std::unique_ptr<Store> store;
  std::int64_t ada = 0, bob = 0, cy = 0;
  std::vector<std::int64_t> ids;
  explicit Fixture(std::unique_ptr<Store> opened) : store(std::move(opened)) {
    ada = store->create_user("ada", Role::student, "h", 0);
    bob = store->create_user("bob", Role::student, "h", 0);
    cy = store->create_user("cy", Role::instructor, "h", 0);
    for (int i = 0; i < 30; ++i) {
      const auto owner = i % 3 == 0 ? ada : i % 3 == 1 ? bob : cy;
      RunStart s = run_start(owner, i % 2 == 0 ? "even" : "odd", 1'000'000 + 1000 * i);
      s.controller_type = i % 5 == 0 ? "pid" : "lqr";
      const auto id = store->create_run(s);
      ids.push_back(id);
      if (i == 29) continue;  // stays running
      // iae: a permutation of 0..28 (distinct), null for every seventh run.
      json m = {{"iae", (i * 11) % 29 * 0.001}, {"settling_time_s", 0.5}};
      if (i % 7 == 3) m["iae"] = nullptr;
      store->finish_run(id, finish_with(i % 4 == 0 ? "stopped" : "completed", m));
    }
  }
};

std::vector<std::int64_t> ids_of(const RunPage& page) {
  std::vector<std::int64_t> out;
  for (const auto& r : page.runs) out.push_back(r.id);
  return out;
}

TEST_P(StoreRuns, ListRunsFiltersSortsAndPages) {
  Fixture f(open());
  auto& store = *f.store;

  RunQuery all;
  auto page = store.list_runs(all);
  EXPECT_EQ(page.total, 30);
  ASSERT_EQ(page.runs.size(), 30u);
  EXPECT_EQ(page.runs.front().id, f.ids.back());  // newest first by default
  EXPECT_EQ(page.runs.back().id, f.ids.front());
  EXPECT_EQ(page.runs.front().outcome, "running");
  EXPECT_TRUE(page.runs.front().metrics.is_null());
  EXPECT_EQ(page.runs.back().owner, "ada");

  RunQuery mine;
  mine.owner_id = f.bob;
  page = store.list_runs(mine);
  EXPECT_EQ(page.total, 10);
  for (const auto& r : page.runs) EXPECT_EQ(r.owner, "bob");

  RunQuery filtered;
  filtered.owner_id = f.ada;
  filtered.preset = "even";  // ada has i = 0, 3, ..., 27; even ones: 0, 6, 12, 18, 24
  filtered.outcome = "stopped";  // i % 4 == 0: 0, 12, 24
  page = store.list_runs(filtered);
  EXPECT_EQ(ids_of(page), (std::vector<std::int64_t>{f.ids[24], f.ids[12], f.ids[0]}));
  filtered.controller_type = "pid";  // i % 5 == 0: 0
  EXPECT_EQ(ids_of(store.list_runs(filtered)), std::vector<std::int64_t>{f.ids[0]});

  RunQuery window;  // [after, before)
  window.started_after_ms = 1'000'000 + 1000 * 10;
  window.started_before_ms = 1'000'000 + 1000 * 15;
  window.descending = false;
  page = store.list_runs(window);
  EXPECT_EQ(page.total, 5);
  EXPECT_EQ(ids_of(page), (std::vector<std::int64_t>{f.ids[10], f.ids[11], f.ids[12], f.ids[13], f.ids[14]}));

  // Paging walks every run once, and total ignores limit/offset.
  RunQuery paged;
  paged.limit = 7;
  std::set<std::int64_t> seen;
  std::int64_t previous_started = std::numeric_limits<std::int64_t>::max();
  for (paged.offset = 0; paged.offset < 35; paged.offset += 7) {
    page = store.list_runs(paged);
    EXPECT_EQ(page.total, 30);
    const std::int64_t left = std::max<std::int64_t>(0, 30 - paged.offset);
    EXPECT_EQ(page.runs.size(), static_cast<std::size_t>(std::min<std::int64_t>(7, left)));
    for (const auto& r : page.runs) {
      EXPECT_TRUE(seen.insert(r.id).second);
      EXPECT_LT(r.started_at_ms, previous_started);
      previous_started = r.started_at_ms;
    }
  }
  EXPECT_EQ(seen.size(), 30u);

  // By a metric: ascending and descending, runs without the metric last in both.
  RunQuery by_iae;
  by_iae.sort = "iae";
  by_iae.descending = false;
  page = store.list_runs(by_iae);
  ASSERT_EQ(page.runs.size(), 30u);
  std::size_t with_metric = 0;
  while (with_metric < page.runs.size() && page.runs[with_metric].metrics.is_object() &&
         page.runs[with_metric].metrics["iae"].is_number())
    ++with_metric;
  EXPECT_EQ(with_metric, 25u);  // 29 finished, 4 with a null iae (i = 3, 10, 17, 24)
  for (std::size_t i = 1; i < with_metric; ++i)
    EXPECT_LT(page.runs[i - 1].metrics["iae"].get<double>(), page.runs[i].metrics["iae"].get<double>());
  for (std::size_t i = with_metric; i < page.runs.size(); ++i)
    EXPECT_TRUE(page.runs[i].metrics.is_null() || page.runs[i].metrics["iae"].is_null());
  by_iae.descending = true;
  by_iae.owner_id = f.cy;
  page = store.list_runs(by_iae);
  ASSERT_EQ(page.total, 10);
  // Without the metric, last, by id: the running run 29, then 17 (null iae).
  EXPECT_EQ(page.runs[8].id, f.ids[29]);
  EXPECT_EQ(page.runs[9].id, f.ids[17]);
  for (std::size_t i = 1; i + 2 < page.runs.size(); ++i)
    EXPECT_GT(page.runs[i - 1].metrics["iae"].get<double>(), page.runs[i].metrics["iae"].get<double>());

  RunQuery by_preset;
  by_preset.sort = "preset";
  by_preset.descending = false;
  page = store.list_runs(by_preset);
  EXPECT_EQ(page.runs.front().preset, "even");
  EXPECT_EQ(page.runs.back().preset, "odd");
  EXPECT_LT(page.runs[0].id, page.runs[1].id);  // id breaks ties

  RunQuery by_id;
  by_id.sort = "id";
  by_id.descending = false;
  by_id.limit = 1;
  page = store.list_runs(by_id);
  EXPECT_EQ(ids_of(page), std::vector<std::int64_t>{f.ids[0]});

  RunQuery bad;
  bad.sort = "started_at; DROP TABLE runs";
  const std::string message = error_of([&] { store.list_runs(bad); });
  EXPECT_NE(message.find("unknown sort key 'started_at; DROP TABLE runs'"), std::string::npos) << message;
  EXPECT_NE(message.find("started_at, id, preset, outcome, controller_type, mae_m"), std::string::npos)
      << message;
  EXPECT_NE(message.find("settling_time_s"), std::string::npos) << message;
  bad = {};
  bad.limit = 0;
  EXPECT_NE(error_of([&] { store.list_runs(bad); }).find("1..1000"), std::string::npos);
  bad.limit = 1001;
  EXPECT_NE(error_of([&] { store.list_runs(bad); }).find("1..1000"), std::string::npos);
  bad.limit = 10;
  bad.offset = -1;
  EXPECT_NE(error_of([&] { store.list_runs(bad); }).find("negative"), std::string::npos);
  EXPECT_EQ(store.list_runs({}).total, 30);
}

TEST_P(StoreRuns, SqlMetacharactersAreStoredLiterally) {
  auto store = open();
  const std::string evil = "'; DROP TABLE runs; --";
  const std::string evil2 = "x\" OR \"1\"=\"1' OR '1'='1";
  const auto u = store->create_user(evil, Role::student, "h'ash\"", 0);
  store->create_user("normal", Role::student, "h", 0);
  ASSERT_TRUE(store->find_user(evil));
  EXPECT_EQ(store->find_user(evil)->id, u);
  EXPECT_EQ(store->find_user(evil)->password_hash, "h'ash\"");
  EXPECT_FALSE(store->find_user("' OR '1'='1"));
  EXPECT_FALSE(store->find_user("normal' --"));

  RunStart s = run_start(u, evil2);
  s.controller_type = "lqr'); DELETE FROM users; --";
  s.rig = "sim:%_*";
  s.document = {{"note", evil}};
  s.columns = {"t_s", evil, "\"quoted\"", "back\\slash"};
  const auto id = store->create_run(s);
  store->create_run(run_start(u, "plain"));
  store->add_change(id, {0, 0, {{"kind", evil}}});
  store->finish_run(id, finish_with("fault", nullptr));
  store->create_token(evil, {u, evil, 10});

  const auto d = store->get_run(id);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->summary.owner, evil);
  EXPECT_EQ(d->summary.preset, evil2);
  EXPECT_EQ(d->summary.controller_type, s.controller_type);
  EXPECT_EQ(d->summary.rig, "sim:%_*");
  EXPECT_EQ(d->document["note"], evil);
  EXPECT_EQ(d->columns, s.columns);
  EXPECT_EQ(d->changes.at(0).change["kind"], evil);
  EXPECT_EQ(store->find_token(evil, 0)->kind, evil);

  RunQuery q;
  q.preset = evil2;
  EXPECT_EQ(ids_of(store->list_runs(q)), std::vector<std::int64_t>{id});
  q.preset = "' OR '1'='1";
  EXPECT_EQ(store->list_runs(q).total, 0);
  q = {};
  q.controller_type = "lqr' OR 1=1 --";
  EXPECT_EQ(store->list_runs(q).total, 0);
  q = {};
  q.preset = "%";  // not a LIKE pattern
  EXPECT_EQ(store->list_runs(q).total, 0);

  EXPECT_EQ(store->count_users(), 2);
  EXPECT_EQ(store->list_runs({}).total, 2);
  if (sqlite()) {
    EXPECT_EQ(store->integrity_check(), "ok");
  }
}

TEST_P(StoreRuns, AbortRunningRunsAfterACrash) {
  std::int64_t with_chunks = 0, without = 0, done = 0;
  {
    auto store = open();
    const auto ada = store->create_user("ada", Role::student, "h", 0);
    with_chunks = store->create_run(run_start(ada));
    without = store->create_run(run_start(ada));
    done = store->create_run(run_start(ada));
    store->append_trace_chunk(with_chunks, make_chunk(0, 100, 8));
    store->append_trace_chunk(with_chunks, make_chunk(100, 50, 8));
    store->update_progress(with_chunks, 120, 4);  // progress lags the chunks: chunks count
    store->update_progress(without, 77, 0);       // progress ahead of the chunks: chunks count
    store->append_trace_chunk(done, make_chunk(0, 10, 8));
    store->finish_run(done, finish_with("completed", {{"iae", 1.0}}, 10));
  }  // "crash": the process ends with two runs running
  auto store = open();
  EXPECT_EQ(store->abort_running_runs("server restarted", 5'000), 2);
  const auto a = store->get_run(with_chunks)->summary;
  EXPECT_EQ(a.outcome, "aborted");
  EXPECT_EQ(a.reason, "server restarted");
  EXPECT_EQ(a.ended_at_ms, 5'000);
  EXPECT_EQ(a.samples_done, 150);
  EXPECT_EQ(a.late_ticks, 4);
  EXPECT_TRUE(a.metrics.is_null());
  const auto b = store->get_run(without)->summary;
  EXPECT_EQ(b.outcome, "aborted");
  EXPECT_EQ(b.samples_done, 0);
  const auto c = store->get_run(done)->summary;
  EXPECT_EQ(c.outcome, "completed");
  EXPECT_EQ(c.ended_at_ms, 1'700'000'010'000);
  EXPECT_EQ(store->abort_running_runs("again", 6'000), 0);
}

TEST_P(StoreRuns, DeleteCascadesToChangesAndChunks) {
  auto store = open();
  const auto ada = store->create_user("ada", Role::student, "h", 0);
  const auto keep = store->create_run(run_start(ada));
  const auto gone = store->create_run(run_start(ada));
  for (auto id : {keep, gone}) {
    store->add_change(id, {5, 5, {{"kind", "reference"}}});
    store->append_trace_chunk(id, make_chunk(0, 20, 8));
    store->append_trace_chunk(id, make_chunk(20, 20, 8));
  }
  EXPECT_TRUE(store->delete_run(gone));
  EXPECT_FALSE(store->delete_run(gone));
  EXPECT_FALSE(store->get_run(gone));
  EXPECT_TRUE(store->trace_chunks(gone).empty());
  EXPECT_EQ(store->trace_chunks(keep).size(), 2u);
  EXPECT_EQ(store->get_run(keep)->changes.size(), 1u);
  EXPECT_EQ(scalar_of("SELECT count(*) FROM trace_chunks WHERE run_id = " + std::to_string(gone)), 0);
  EXPECT_EQ(scalar_of("SELECT count(*) FROM run_changes WHERE run_id = " + std::to_string(gone)), 0);
  EXPECT_EQ(scalar_of("SELECT count(*) FROM trace_chunks"), 2);
  EXPECT_EQ(scalar_of("SELECT count(*) FROM run_changes"), 1);
}

// ---------------------------------------------------------------------------------------------
// Backup, integrity, concurrency

TEST(StoreBackup, WhileAnotherThreadAppendsChunks) {
  TempDir dir;
  const auto file = dir / "lab.db";
  auto store = open_sqlite_store(file, migrations_dir());
  const auto ada = store->create_user("ada", Role::student, "h", 0);
  // About 13 MB of finished runs, so that the backup takes many steps.
  std::vector<std::int64_t> before;
  for (int r = 0; r < 20; ++r) {
    const auto id = store->create_run(run_start(ada, "p" + std::to_string(r)));
    for (int c = 0; c < 10; ++c) store->append_trace_chunk(id, make_chunk(c * 1000, 1000, 8, r));
    store->finish_run(id, finish_with("completed", {{"iae", r}}, 10'000));
    before.push_back(id);
  }
  const auto live = store->create_run(run_start(ada, "live"));
  before.push_back(live);

  std::atomic<bool> stop{false};
  std::atomic<int> appended{0};
  std::string writer_error;
  std::thread writer([&] {
    try {
      std::int64_t next = 0;
      while (!stop) {
        store->append_trace_chunk(live, make_chunk(next, 100, 8, 0.5));
        next += 100;
        store->update_progress(live, next, 0);
        if (++appended % 10 == 0) store->create_run(run_start(ada, "during"));
      }
    } catch (const std::exception& e) {
      writer_error = e.what();
    }
  });
  while (appended < 5) std::this_thread::yield();
  const auto backup = dir / "backup.db";
  store->backup_to(backup);
  const int appended_at_backup = appended;
  // Reads go on meanwhile too.
  EXPECT_EQ(store->list_runs({}).runs.front().owner, "ada");
  stop = true;
  writer.join();
  EXPECT_EQ(writer_error, "");
  std::printf("[ sanity   ] backup taken while %d chunks were appended\n", appended_at_backup);

  EXPECT_FALSE(fs::exists(dir / "backup.db.partial"));
  EXPECT_NE(error_of([&] { store->backup_to(backup); }).find("exists"), std::string::npos);

  auto copy = open_sqlite_store(backup, migrations_dir());
  EXPECT_EQ(copy->integrity_check(), "ok");
  EXPECT_EQ(copy->schema_version(), store->schema_version());
  for (std::size_t r = 0; r + 1 < before.size(); ++r) {
    const auto d = copy->get_run(before[r]);
    ASSERT_TRUE(d) << "run " << before[r];
    EXPECT_EQ(d->summary.outcome, "completed");
    const auto chunks = copy->trace_chunks(before[r]);
    ASSERT_EQ(chunks.size(), 10u);
    for (int c = 0; c < 10; ++c)
      EXPECT_EQ(chunks[static_cast<std::size_t>(c)].data,
                make_chunk(c * 1000, 1000, 8, static_cast<double>(r)).data);
  }
  // The live run: a consistent prefix of what was appended, every chunk intact.
  const auto live_chunks = copy->trace_chunks(live);
  EXPECT_GE(live_chunks.size(), 5u);
  for (std::size_t c = 0; c < live_chunks.size(); ++c) {
    EXPECT_EQ(live_chunks[c].first_sample, static_cast<std::int64_t>(c) * 100);
    EXPECT_EQ(live_chunks[c].data, make_chunk(static_cast<std::int64_t>(c) * 100, 100, 8, 0.5).data);
  }
  EXPECT_EQ(store->integrity_check(), "ok");
}

TEST(StoreBackup, MemoryDatabase) {
  TempDir dir;
  auto store = memory_store();
  const auto ada = store->create_user("ada", Role::student, "h", 0);
  store->create_run(run_start(ada));
  store->backup_to(dir / "copy.db");
  auto copy = open_sqlite_store(dir / "copy.db", migrations_dir());
  EXPECT_EQ(copy->list_runs({}).total, 1);
  EXPECT_EQ(copy->find_user("ada")->id, ada);
}

TEST(StoreIntegrity, CheckSaysOk) {
  EXPECT_EQ(memory_store()->integrity_check(), "ok");
  TempDir dir;
  EXPECT_EQ(open_sqlite_store(dir / "lab.db", migrations_dir())->integrity_check(), "ok");
}

TEST_P(StoreConcurrency, ReadersAndWritersOnManyThreads) {
  auto store = open();
  const auto ada = store->create_user("ada", Role::student, "h", 0);
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      try {
        for (int i = 0; i < 20; ++i) {
          const auto id = store->create_run(run_start(ada, "t" + std::to_string(t)));
          store->append_trace_chunk(id, make_chunk(0, 10, 8));
          store->finish_run(id, finish_with("completed", {{"iae", i}}, 10));
          RunQuery q;
          q.preset = "t" + std::to_string(t);
          if (store->list_runs(q).total != i + 1) ++failures;
          if (store->trace_chunks(id).size() != 1) ++failures;
        }
      } catch (const std::exception& e) {
        std::printf("thread %d: %s\n", t, e.what());
        ++failures;
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(failures, 0);
  EXPECT_EQ(store->list_runs({}).total, 80);
}

// ---------------------------------------------------------------------------------------------
// Query plans and sizes

std::string query_plan(sqlite::Database& db, const std::string& sql,
                       const std::vector<sql::QueryValue>& values) {
  auto s = db.prepare("EXPLAIN QUERY PLAN " + sql);
  int i = 0;
  for (const auto& v : values) {
    ++i;
    std::visit([&](const auto& x) { s.bind(i, x); }, v);
  }
  std::string plan;
  while (s.step()) plan += s.text(3) + "\n";
  return plan;
}

TEST(StoreQueryPlan, EverySortIsAnIndexWalk) {
  TempDir dir;
  const auto file = dir / "lab.db";
  open_sqlite_store(file, migrations_dir());
  auto db = raw(file);
  const std::vector<std::string> keys = {"started_at", "id", "preset", "outcome", "controller_type",
                                         "mae_m", "rmse_m", "error_std_m", "command_rms", "iae", "ise",
                                         "itae", "overshoot_pct", "rise_time_s", "settling_time_s",
                                         "steady_state_error_m", "saturation_fraction", "contact_events",
                                         "slip_events", "current_estimate_mae_A"};
  for (const auto& key : keys) {
    for (bool owner : {false, true}) {
      for (bool descending : {false, true}) {
        RunQuery q;
        q.sort = key;
        q.descending = descending;
        if (owner) q.owner_id = 1;
        // Residual filters do not change the walk.
        q.outcome = "completed";
        q.preset = "default";
        q.controller_type = "lqr";
        q.started_after_ms = 1000;
        const auto sql = sql::list_runs_sql(q, sql::Dialect::sqlite);
        auto values = sql.parameters;
        values.emplace_back(std::int64_t{50});
        values.emplace_back(std::int64_t{0});
        const std::string plan = query_plan(db, sql.page, values);
        EXPECT_EQ(plan.find("TEMP B-TREE"), std::string::npos) << key << " owner " << owner << "\n" << plan;
        if (key != "id" || owner) {  // by id for every owner, the table itself is the walk
          EXPECT_EQ(plan.find("SCAN r\n"), std::string::npos) << key << "\n" << plan;
        }
      }
    }
  }
  // The main case of the issue, spelled out.
  RunQuery q;
  q.owner_id = 1;
  const auto sql = sql::list_runs_sql(q, sql::Dialect::sqlite);
  const std::string plan = query_plan(db, sql.page, {std::int64_t{1}, std::int64_t{50}, std::int64_t{0}});
  EXPECT_NE(plan.find("USING INDEX runs_owner_started (owner_id=?)"), std::string::npos) << plan;
  EXPECT_NE(query_plan(db, sql.count, {std::int64_t{1}}).find("COVERING INDEX"), std::string::npos);
  EXPECT_NE(query_plan(db, "SELECT id FROM runs WHERE outcome = 'running'", {}).find("runs_outcome"),
            std::string::npos);
}

TEST(StoreQueryPlan, HundredThousandRunsSanity) {
  TempDir dir;
  const auto file = dir / "lab.db";
  auto store = open_sqlite_store(file, migrations_dir());
  for (int u = 0; u < 20; ++u) store->create_user("user" + std::to_string(u), Role::student, "h", 0);
  {
    auto db = raw(file);
    db.exec("PRAGMA cache_size = -131072", "enlarging the cache");
    const auto t0 = std::chrono::steady_clock::now();
    // Indexes built after the rows (a sort each) are much quicker than 100,000 inserts into each.
    std::string indexes;
    {
      auto s = db.prepare(
          "SELECT sql FROM sqlite_schema WHERE type = 'index' AND tbl_name = 'runs' AND sql IS NOT NULL");
      while (s.step()) indexes += s.text(0) + ";\n";
    }
    db.exec("BEGIN", "begin");
    {
      auto s = db.prepare(
          "SELECT name FROM sqlite_schema WHERE type = 'index' AND tbl_name = 'runs' AND sql IS NOT NULL");
      std::vector<std::string> names;
      while (s.step()) names.push_back(s.text(0));
      for (const auto& name : names) db.exec("DROP INDEX " + name, "drop");
    }
    db.exec(
        "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < 100000) "
        "INSERT INTO runs (owner_id, document, preset, controller_type, rig, sample_time_s, "
        "samples_planned, columns, column_count, outcome, metrics, started_at_ms, ended_at_ms, "
        "software_version, metric_iae) "
        "SELECT 1 + i % 20, '{}', 'p' || (i % 7), 'lqr', 'sim', 0.001, 1000, '[\"t\"]', 1, 'completed', "
        "'{\"iae\": ' || ((i * 7919) % 1000) || '}', i * 1000, i * 1000 + 10, '0.1.0', (i * 7919) % 1000 FROM n",
        "populating");
    db.exec(indexes, "indexing");
    db.exec("COMMIT", "commit");
    std::printf("[ sanity   ] 100,000 runs inserted in %.0f ms\n", ms_since(t0));
  }
  RunQuery q;
  q.owner_id = store->find_user("user3")->id;
  auto t0 = std::chrono::steady_clock::now();
  auto page = store->list_runs(q);
  const double by_started = ms_since(t0);
  EXPECT_EQ(page.total, 5000);
  ASSERT_EQ(page.runs.size(), 50u);
  EXPECT_GT(page.runs[0].started_at_ms, page.runs[1].started_at_ms);
  q.sort = "iae";
  q.descending = false;
  q.offset = 1000;
  t0 = std::chrono::steady_clock::now();
  page = store->list_runs(q);
  const double by_iae = ms_since(t0);
  ASSERT_EQ(page.runs.size(), 50u);
  std::printf("[ sanity   ] list_runs of 100,000 runs, one owner: by started_at %.2f ms, "
              "by iae (offset 1000) %.2f ms\n",
              by_started, by_iae);
}

TEST_P(StoreTiming, TenSecondRunAtOneKilohertzSanity) {
  auto store = open();
  const auto ada = store->create_user("ada", Role::student, "h", 0);
  std::vector<TraceChunk> chunks;
  for (int c = 0; c < 10; ++c) chunks.push_back(make_chunk(c * 1000, 1000, 8));
  const auto t0 = std::chrono::steady_clock::now();
  const auto id = store->create_run(run_start(ada));
  for (const auto& c : chunks) {
    store->append_trace_chunk(id, c);
    store->update_progress(id, c.first_sample + c.sample_count, 0);
  }
  store->finish_run(id, finish_with("completed", {{"iae", 0.1}}, 10'000));
  const double ms = ms_since(t0);
  std::printf("[ sanity   ] %s: a 10 s run at 1 kHz (10 chunks of 1000 x 8) saved in %.2f ms\n",
              sqlite() ? "SQLite" : "PostgreSQL", ms);
  EXPECT_EQ(store->trace_chunks(id).size(), 10u);
}


// Migration 0003 on a database of schema 2 with data: the tokens keep working and get ids, each
// run's stored bytes are its document's and chunks' bytes, and the server's secrets are kept.
TEST(StoreMigrations, ThreeKeepsTokensAndCountsStoredBytes) {
  TempDir dir;
  const auto v2 = dir / "v2";
  fs::create_directories(v2);
  for (const char* m : {"0001_initial.sql", "0002_courses.sql"}) fs::copy_file(migrations_dir() / m, v2 / m);
  const auto file = dir / "lab.db";
  open_sqlite_store(file, v2);   // schema 2
  {
    auto db = raw(file);
    db.exec("INSERT INTO users (id, username, role, password_hash, created_at_ms) VALUES (1, 'ada', 'student', 'h', 0);"
            "INSERT INTO tokens (hash, user_id, kind, expires_at_ms) VALUES ('abc', 1, 'api', 9999999999999);"
            "INSERT INTO runs (id, owner_id, document, preset, controller_type, rig, sample_time_s, samples_planned, "
            "columns, column_count, started_at_ms, software_version) VALUES (1, 1, '{\"x\":1}', 'p', 'pd', 'sim:p', "
            "0.001, 2, '[\"t_s\"]', 1, 0, 'v');"
            "INSERT INTO trace_chunks (run_id, chunk_index, first_sample, sample_count, data) VALUES (1, 0, 0, 2, zeroblob(16));",
            "test data");
  }
  auto store = open_sqlite_store(file, migrations_dir());
  EXPECT_EQ(store->schema_version(), latest_migration(migrations_dir()));
  const auto t = store->find_token("abc", 0);
  ASSERT_TRUE(t);
  EXPECT_GT(t->id, 0);
  EXPECT_EQ(t->created_at_ms, 0);
  EXPECT_EQ(store->list_tokens(1, 0).size(), 1u);
  EXPECT_EQ(store->stored_bytes(1), 7 + 16);   // {"x":1} and the chunk
  const auto secret = store->server_secret("device_cookie", 32);
  EXPECT_EQ(secret.size(), 32u);
  EXPECT_EQ(open_sqlite_store(file, migrations_dir())->server_secret("device_cookie", 32), secret) << "kept across opens";
  // a new password ends every token of the user
  store->set_password_hash(1, "new");
  EXPECT_FALSE(store->find_token("abc", 0));
}

}  // namespace
}  // namespace maglev::server
