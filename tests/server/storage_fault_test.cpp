// Storage never drops data silently (docs/security.md, docs/storage.md): a trace chunk whose
// write fails is tried again; one that cannot be stored ends its session as a fault with the
// reason, and the stored trace has no hole; the writer's backlog has a high-water mark above
// which new sessions are refused (503) while the live ones go on being written.
//
// The store is the real SQLite one behind a decorator that makes chosen writes fail or slow.
#include "lab_client.h"

#include "maglev/server/course_store.h"
#include "maglev/server/session_manager.h"
#include "maglev/server/store.h"

#include <gtest/gtest.h>

#include <atomic>
#include <fstream>

using namespace maglev::server;
using nlohmann::json;

namespace {

// Forwards everything to a real store; append_trace_chunk fails while `failures` says so, and
// each write batch can be made to take a while.
class FaultyStore final : public Store {
 public:
  explicit FaultyStore(std::unique_ptr<Store> inner) : inner_(std::move(inner)) {}
  std::atomic<int> fail_next_chunks{0};          // this many chunk writes fail, then they succeed
  std::atomic<std::int64_t> fail_from_sample{-1};  // every chunk from this sample on fails (-1: none)
  std::atomic<int> batch_delay_ms{0};
  std::atomic<int> chunk_failures{0};

  CourseStore& courses() override { return inner_->courses(); }
  LtiStore& lti() override { return inner_->lti(); }
  StationStore& stations() override { return inner_->stations(); }
  ClusterStore& cluster() override { return inner_->cluster(); }
  std::int64_t create_user(const std::string& u, Role r, const std::string& h, std::int64_t t) override {
    return inner_->create_user(u, r, h, t);
  }
  std::optional<User> find_user(const std::string& u) override { return inner_->find_user(u); }
  std::optional<User> find_user(std::int64_t id) override { return inner_->find_user(id); }
  void set_password_hash(std::int64_t id, const std::string& h) override { inner_->set_password_hash(id, h); }
  std::vector<User> list_users() override { return inner_->list_users(); }
  std::int64_t count_users() override { return inner_->count_users(); }
  std::int64_t create_token(const std::string& h, const Token& t) override { return inner_->create_token(h, t); }
  std::optional<Token> find_token(const std::string& h, std::int64_t now) override { return inner_->find_token(h, now); }
  void delete_token(const std::string& h) override { inner_->delete_token(h); }
  std::vector<Token> list_tokens(std::int64_t u, std::int64_t now) override { return inner_->list_tokens(u, now); }
  bool delete_user_token(std::int64_t u, std::int64_t id) override { return inner_->delete_user_token(u, id); }
  int delete_user_tokens(std::int64_t u) override { return inner_->delete_user_tokens(u); }
  std::int64_t count_tokens(std::int64_t u, const std::string& k, std::int64_t now) override {
    return inner_->count_tokens(u, k, now);
  }
  int trim_tokens(std::int64_t u, const std::string& k, std::int64_t keep, std::int64_t now) override {
    return inner_->trim_tokens(u, k, keep, now);
  }
  int purge_expired_tokens(std::int64_t now) override { return inner_->purge_expired_tokens(now); }
  void write_batch(std::span<const WriteJob> jobs, const std::function<void(size_t, const std::exception&)>& on_error) override {
    if (const int d = batch_delay_ms.load(); d > 0) std::this_thread::sleep_for(std::chrono::milliseconds(d));
    // The jobs call this store (so that the faults apply), inside the real store's transaction.
    std::vector<WriteJob> wrapped;
    for (const auto& j : jobs) wrapped.push_back([this, j](Store&) { j(*this); });
    inner_->write_batch(wrapped, on_error);
  }
  std::int64_t create_run(const RunStart& s) override { return inner_->create_run(s); }
  void append_trace_chunk(std::int64_t run, const TraceChunk& c) override {
    const auto from = fail_from_sample.load();
    if (from >= 0 && c.first_sample + c.sample_count > from) {
      ++chunk_failures;
      throw StoreError("disk I/O error (injected)");
    }
    if (fail_next_chunks.load() > 0) {
      --fail_next_chunks;
      ++chunk_failures;
      throw StoreError("database is locked (injected)");
    }
    inner_->append_trace_chunk(run, c);
  }
  void add_change(std::int64_t run, const RunChange& c) override { inner_->add_change(run, c); }
  void update_progress(std::int64_t run, std::int64_t done, std::int64_t late) override {
    inner_->update_progress(run, done, late);
  }
  void finish_run(std::int64_t run, const RunFinish& f) override { inner_->finish_run(run, f); }
  int abort_running_runs(const std::string& r, std::int64_t now) override { return inner_->abort_running_runs(r, now); }
  RunPage list_runs(const RunQuery& q) override { return inner_->list_runs(q); }
  std::optional<RunDetail> get_run(std::int64_t run) override { return inner_->get_run(run); }
  std::vector<TraceChunk> trace_chunks(std::int64_t run) override { return inner_->trace_chunks(run); }
  std::optional<TraceChunk> trace_chunk(std::int64_t run, std::int64_t k) override { return inner_->trace_chunk(run, k); }
  TraceExtent trace_extent(std::int64_t run) override { return inner_->trace_extent(run); }
  std::int64_t stored_bytes(std::int64_t owner) override { return inner_->stored_bytes(owner); }
  bool delete_run(std::int64_t run) override { return inner_->delete_run(run); }
  std::string server_secret(const std::string& name, std::size_t bytes) override { return inner_->server_secret(name, bytes); }
  void backup_to(const std::filesystem::path& p) override { inner_->backup_to(p); }
  std::string integrity_check() override { return inner_->integrity_check(); }
  int schema_version() override { return inner_->schema_version(); }

 private:
  std::unique_ptr<Store> inner_;
};

json document(double duration_s, double sample_time_s = 0.001) {
  std::ifstream in(std::string(MAGLEV_SOURCE_DIR) + "/examples/cauca_pd_table4.json");
  json doc = json::parse(in);
  doc["duration_s"] = duration_s;
  doc["sample_time_s"] = sample_time_s;
  return doc;
}

struct Rig {
  Rig() : store(open_sqlite_store(":memory:", lab_test::migrations_dir())) {
    options.max_sessions_per_user = 20;
    ana = {store.create_user("ana", Role::student, "x", 0), "ana", Role::student, "x", 0};
    sessions = std::make_unique<SessionManager>(store, options, metrics);
  }
  FaultyStore store;
  ServerOptions options;
  ServerMetrics metrics;
  User ana;
  std::unique_ptr<SessionManager> sessions;

  // Waits for the session to end; returns its state.
  SessionState wait_end(LabSession& s, double timeout_s = 20.0) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(static_cast<long>(timeout_s * 1000));
    while (std::chrono::steady_clock::now() < end) {
      const auto st = s.state();
      if (st != SessionState::created && st != SessionState::running && st != SessionState::paused) return st;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ADD_FAILURE() << "the session did not end";
    return s.state();
  }
  // The stored chunks run from sample 0 without a gap; returns their samples.
  std::int64_t contiguous_samples(std::int64_t run_id) {
    std::int64_t next = 0;
    for (const auto& c : store.trace_chunks(run_id)) {
      EXPECT_EQ(c.first_sample, next) << "a hole in the stored trace";
      next = c.first_sample + c.sample_count;
    }
    return next;
  }
};

}  // namespace

TEST(StorageFaults, AChunkWriteThatFailsIsTriedAgainAndNothingIsLost) {
  Rig rig;
  rig.store.fail_next_chunks = 2;   // the first chunk fails twice, then goes in
  auto s = rig.sessions->create(rig.ana, document(1.5), true);
  EXPECT_EQ(rig.wait_end(*s), SessionState::completed) << s->end_reason();
  rig.sessions->drain_store();
  const auto run = rig.store.get_run(s->run_id());
  ASSERT_TRUE(run);
  EXPECT_EQ(run->summary.outcome, "completed");
  EXPECT_EQ(run->summary.samples_done, 1500);
  EXPECT_EQ(rig.contiguous_samples(s->run_id()), 1500);
  EXPECT_EQ(rig.store.chunk_failures.load(), 2);
  EXPECT_GE(rig.metrics.store_retries.load(), 2);
  EXPECT_EQ(rig.metrics.store_errors.load(), 0);
}

TEST(StorageFaults, AChunkThatCannotBeStoredEndsTheSessionAsAFaultWithoutAHole) {
  Rig rig;
  rig.store.fail_from_sample = 1200;   // the disk fails about a second in, for good
  auto s = rig.sessions->create(rig.ana, document(4.0), true);
  EXPECT_EQ(rig.wait_end(*s), SessionState::fault);
  const std::string reason = s->end_reason();
  EXPECT_NE(reason.find("storage"), std::string::npos) << reason;
  EXPECT_NE(reason.find("could not be stored"), std::string::npos) << reason;
  EXPECT_NE(reason.find("disk I/O error"), std::string::npos) << reason;
  rig.sessions->drain_store();
  const auto run = rig.store.get_run(s->run_id());
  ASSERT_TRUE(run);
  EXPECT_EQ(run->summary.outcome, "fault");
  EXPECT_EQ(run->summary.reason, reason);
  const auto stored = rig.contiguous_samples(s->run_id());
  EXPECT_GT(stored, 0);
  EXPECT_LE(stored, 1200);
  EXPECT_EQ(run->summary.samples_done, stored) << "the run says how much of its trace is stored";
  EXPECT_LT(s->status()["samples_done"].get<long>(), 4000) << "the session stopped rather than running on";
  EXPECT_GE(rig.metrics.store_errors.load(), 1);
  // the server goes on: a new session stores its run whole
  rig.store.fail_from_sample = -1;
  auto next = rig.sessions->create(rig.ana, document(0.5), true);
  EXPECT_EQ(rig.wait_end(*next), SessionState::completed);
  rig.sessions->drain_store();
  EXPECT_EQ(rig.contiguous_samples(next->run_id()), 500);
}

TEST(StorageFaults, ABacklogAboveTheHighWaterMarkRefusesNewSessionsNotTheLiveOnes) {
  Rig rig;
  rig.sessions.reset();
  rig.options.store_queue_high_water_bytes = 200 * 1024;
  rig.sessions = std::make_unique<SessionManager>(rig.store, rig.options, rig.metrics);
  rig.store.batch_delay_ms = 1500;   // a slow disk
  // 20 kHz: a flush every half second is 10,000 rows, far above the mark
  auto live = rig.sessions->create(rig.ana, document(2.0, 5e-5), true);
  int refused = 0;
  std::string why;
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(4);
  while (std::chrono::steady_clock::now() < end && refused == 0) {
    try {
      auto s = rig.sessions->create(rig.ana, document(0.2), false);
      s->stop();
    } catch (const DomainError& e) {
      if (e.kind() == ErrorKind::unavailable) {
        ++refused;
        why = e.what();
        EXPECT_GT(e.retry_after_s(), 0);
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(refused, 1);
  EXPECT_NE(why.find("store_queue_high_water_bytes"), std::string::npos) << why;
  rig.store.batch_delay_ms = 0;
  EXPECT_EQ(rig.wait_end(*live), SessionState::completed) << live->end_reason();
  rig.sessions->drain_store();
  EXPECT_EQ(rig.contiguous_samples(live->run_id()), 40000) << "the live session's writes were all kept";
  EXPECT_NO_THROW(rig.sessions->create(rig.ana, document(0.2), false)) << "the backlog is gone";
}
