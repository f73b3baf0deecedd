// Storage of the lab server: users, login tokens and runs (experiment document, live changes,
// full-rate trace in chunks, metrics, outcome). One interface, so that a PostgreSQL backend can
// join the SQLite one later (ARCHITECTURE.md); SQLite through its C API with RAII wrappers.
//
// Threading: a Store may be called from any thread; it serializes writes on one connection and
// reads on another (WAL mode, so readers never wait for a writer's transaction to commit).
// Every method throws StoreError with a message naming what failed.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <exception>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace maglev::server {

class StoreError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class Role { student, instructor, admin };
const char* to_string(Role role);
std::optional<Role> parse_role(std::string_view text);

struct User {
  std::int64_t id = 0;
  std::string username;
  Role role = Role::student;
  std::string password_hash;      // argon2id string (libsodium crypto_pwhash_str)
  std::int64_t created_at_ms = 0; // Unix time, ms
};

struct Token {
  std::int64_t user_id = 0;
  std::string kind;               // "session" (browser cookie) or "api" (Bearer, scripts)
  std::int64_t expires_at_ms = 0;
  std::int64_t created_at_ms = 0;
  std::int64_t id = 0;            // set by the store (GET /api/tokens, DELETE /api/tokens/{id})
};

// Outcome of a run: "running" while its session lives, then completed | stopped | aborted | fault.
struct RunStart {
  std::int64_t owner_id = 0;
  nlohmann::json document;             // the expanded experiment document
  std::string preset;
  std::string controller_type;
  std::string rig;                     // "sim:<preset>" or a physical rig id
  double sample_time_s = 0.0;
  std::int64_t samples_planned = 0;
  std::vector<std::string> columns;    // trace column names, in row order
  std::int64_t started_at_ms = 0;
  std::string software_version;
  std::string server_id;    // the server whose session runs it (docs/scale-out.md); empty: none
  std::string session_id;   // that session's id; empty: none
};

// One live change, recorded at the sample index from which it took effect.
struct RunChange {
  std::int64_t sample = 0;
  std::int64_t at_ms = 0;
  nlohmann::json change;               // {"kind": "reference"|"controller", ...} as applied
};

// A chunk of consecutive trace rows: sample_count rows of columns.size() float64 values,
// row-major, little-endian (docs/storage.md). Chunks of a run are numbered from 0 with no gaps;
// first_sample of chunk n+1 = first_sample + sample_count of chunk n.
struct TraceChunk {
  std::int64_t first_sample = 0;
  std::int64_t sample_count = 0;
  std::vector<unsigned char> data;     // sample_count * columns * 8 bytes
};

// What a run's stored trace holds, without reading it.
struct TraceExtent {
  std::int64_t chunks = 0;
  std::int64_t rows = 0;
};

struct RunFinish {
  std::string outcome;                 // completed | stopped | aborted | fault
  std::string reason;                  // why (fault reason, "stopped by user", ...); may be empty
  nlohmann::json metrics;              // metrics_to_json(...) or null
  std::int64_t samples_done = 0;
  std::int64_t late_ticks = 0;
  std::int64_t ended_at_ms = 0;
};

struct RunSummary {
  std::int64_t id = 0;
  std::int64_t owner_id = 0;
  std::string owner;                   // username
  std::string preset, controller_type, rig, outcome, reason;
  double sample_time_s = 0.0;
  std::int64_t samples_planned = 0, samples_done = 0, late_ticks = 0;
  std::int64_t started_at_ms = 0;
  std::optional<std::int64_t> ended_at_ms;
  std::string software_version;
  nlohmann::json metrics;              // null while running
};

struct RunDetail {
  RunSummary summary;
  nlohmann::json document;
  std::vector<std::string> columns;
  std::vector<RunChange> changes;
};

struct RunQuery {
  std::optional<std::int64_t> owner_id;   // absent: every owner
  // A course's staff member: only its own runs and those of the students enrolled in the
  // courses it teaches or assists in (CourseStore::staff_courses).
  std::optional<std::int64_t> visible_to;
  std::optional<std::string> preset, controller_type, outcome;
  std::optional<std::int64_t> started_after_ms, started_before_ms;   // after ≤ started < before
  // "started_at" | "id" | "preset" | "outcome" | "controller_type" | one metric name of
  // EXPERIMENT.md ("iae", "settling_time_s", ...): anything else throws StoreError naming it.
  std::string sort = "started_at";
  bool descending = true;
  std::int64_t limit = 50;                // 1..1000
  std::int64_t offset = 0;
};

struct RunPage {
  std::vector<RunSummary> runs;
  std::int64_t total = 0;                 // matching runs, ignoring limit/offset
};

class CourseStore;   // course_store.h
class LtiStore;      // lti_store.h
class StationStore;  // station_store.h
class ClusterStore;  // cluster_store.h

class Store {
 public:
  virtual ~Store() = default;

  // courses, enrolments, assignments, submissions, grades and grading jobs (course_store.h)
  virtual CourseStore& courses() = 0;
  virtual LtiStore& lti() = 0;   // the LTI 1.3 tool's platforms, keys, launches (lti_store.h)
  virtual StationStore& stations() = 0;   // the registered rig stations (station_store.h)
  virtual ClusterStore& cluster() = 0;    // the servers on this database and their sessions (cluster_store.h)

  // users
  virtual std::int64_t create_user(const std::string& username, Role role,
                                   const std::string& password_hash, std::int64_t now_ms) = 0;
  virtual std::optional<User> find_user(const std::string& username) = 0;
  virtual std::optional<User> find_user(std::int64_t id) = 0;
  // A new password ends every sign-in of the user: their tokens are deleted with it, in one
  // transaction.
  virtual void set_password_hash(std::int64_t user_id, const std::string& password_hash) = 0;
  virtual std::vector<User> list_users() = 0;
  virtual std::int64_t count_users() = 0;

  // tokens: only a hash of a token is stored (the caller hashes; see auth.h). create_token
  // returns the token's id.
  virtual std::int64_t create_token(const std::string& token_hash, const Token& token) = 0;
  virtual std::optional<Token> find_token(const std::string& token_hash, std::int64_t now_ms) = 0;
  virtual void delete_token(const std::string& token_hash) = 0;
  // A user's live tokens, newest first.
  virtual std::vector<Token> list_tokens(std::int64_t user_id, std::int64_t now_ms) = 0;
  // Deletes one token of the user; false when the user has no such token.
  virtual bool delete_user_token(std::int64_t user_id, std::int64_t token_id) = 0;
  // Deletes every token of the user (sign out everywhere); returns how many.
  virtual int delete_user_tokens(std::int64_t user_id) = 0;
  // Live tokens of the user of one kind.
  virtual std::int64_t count_tokens(std::int64_t user_id, const std::string& kind, std::int64_t now_ms) = 0;
  // Deletes the oldest live tokens of that kind until at most `keep` remain; returns how many.
  virtual int trim_tokens(std::int64_t user_id, const std::string& kind, std::int64_t keep, std::int64_t now_ms) = 0;
  // Deletes the tokens expired at now_ms (find_token ignores them already); returns how many.
  virtual int purge_expired_tokens(std::int64_t now_ms) = 0;

  // Runs the jobs (calls of this store's write methods) in one write transaction, so that a
  // round of flushes costs one commit instead of one or two per session. Each job is its own
  // savepoint: one that throws is undone alone and reported through on_error(index, error);
  // the others stand. If the database drops the whole transaction (disk full, I/O error), the
  // jobs run again one by one in their own transactions, and only that pass is reported.
  using WriteJob = std::function<void(Store&)>;
  virtual void write_batch(std::span<const WriteJob> jobs,
                           const std::function<void(size_t, const std::exception&)>& on_error) = 0;

  // runs. Chunks, changes, progress and the finish are accepted only while the run is
  // "running"; chunk n+1 must start where chunk n ended (StoreError otherwise).
  virtual std::int64_t create_run(const RunStart& start) = 0;
  virtual void append_trace_chunk(std::int64_t run_id, const TraceChunk& chunk) = 0;
  virtual void add_change(std::int64_t run_id, const RunChange& change) = 0;
  // Sets samples_done and late_ticks of a running run (called with each flush).
  virtual void update_progress(std::int64_t run_id, std::int64_t samples_done,
                               std::int64_t late_ticks) = 0;
  virtual void finish_run(std::int64_t run_id, const RunFinish& finish) = 0;
  // At start-up: every run still "running" (left by a crash) becomes "aborted" with the reason
  // given and the samples it has stored. Returns how many. A rig station's run (its rig is
  // rig@station) stays running: its station uploads its end (docs/rig-station.md).
  virtual int abort_running_runs(const std::string& reason, std::int64_t now_ms) = 0;
  virtual RunPage list_runs(const RunQuery& query) = 0;
  virtual std::optional<RunDetail> get_run(std::int64_t run_id) = 0;
  virtual std::vector<TraceChunk> trace_chunks(std::int64_t run_id) = 0;
  // One chunk by its index (0..), for reading a long trace a chunk at a time.
  virtual std::optional<TraceChunk> trace_chunk(std::int64_t run_id, std::int64_t chunk_index) = 0;
  virtual TraceExtent trace_extent(std::int64_t run_id) = 0;
  // Bytes the user's runs take in the store: their documents and traces (the storage quota).
  virtual std::int64_t stored_bytes(std::int64_t owner_id) = 0;
  // Deletes the run with its changes and trace. Returns false when there was no such run.
  virtual bool delete_run(std::int64_t run_id) = 0;

  // A secret of the server (`bytes` random bytes, made and stored on its first use and the same
  // ever after): the key of the device cookies. Several servers on one database share it.
  virtual std::string server_secret(const std::string& name, std::size_t bytes) = 0;

  // Online backup of the whole database into a new file (SQLite backup API). Safe while
  // sessions write.
  virtual void backup_to(const std::filesystem::path& destination) = 0;
  // PRAGMA integrity_check: "ok" or the problems found.
  // backup_to and integrity_check are the SQLite store's: on PostgreSQL both throw StoreError
  // pointing to pg_dump (docs/scale-out.md).
  virtual std::string integrity_check() = 0;
  virtual int schema_version() = 0;
};

// Opens (creating when absent) the SQLite database at `path` (":memory:" for tests), sets WAL
// mode and busy timeouts, and applies every migrations/NNNN_title.sql newer than the file's
// PRAGMA user_version, each in its own transaction. Throws StoreError when the database is
// newer than the code ("database schema version 7 is newer than this maglev-lab (5); upgrade
// maglev-lab"), when a migration fails (naming the file), or when the file cannot be opened.
std::unique_ptr<Store> open_sqlite_store(const std::filesystem::path& path,
                                         const std::filesystem::path& migrations_dir);

// Connects to the PostgreSQL database of `url` (postgresql://user[:password]@host[:port]/db,
// libpq's URI) and applies every migrations/postgresql/NNNN_title.sql newer than its schema
// version, each in its own transaction under the cluster-wide write lock, so that several
// servers starting at once migrate once. The same errors as open_sqlite_store; a password in
// the URL never appears in them.
std::unique_ptr<Store> open_postgresql_store(const std::string& url, const std::filesystem::path& migrations_dir);

// Whether `database` names a PostgreSQL database (postgresql:// or postgres://) rather than an
// SQLite file.
bool is_postgresql_url(std::string_view database);

// How logs and messages name the database: the path, or the URL with its password as ***.
std::string describe_database(const std::string& database);

// open_postgresql_store for a PostgreSQL URL, open_sqlite_store for anything else (a path).
std::unique_ptr<Store> open_store(const std::string& database, const std::filesystem::path& migrations_dir);

// The highest migration number in migrations_dir (the code's schema version; the PostgreSQL
// migrations under it have the same numbers).
int latest_migration(const std::filesystem::path& migrations_dir);

}  // namespace maglev::server
