// PostgreSQL for the tests: the throwaway cluster of the CTest fixture "postgresql"
// (tests/support/pg-cluster, its state file named by MAGLEV_TEST_POSTGRESQL_STATE), a fresh
// database on it per test, and the engine parameter of the tests that run on both engines.
#pragma once

#include <gtest/gtest.h>
#include <libpq-fe.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <fstream>
#include <optional>
#include <stdexcept>
#include <string>

namespace lab_test {

// The URL of the cluster's maintenance database (postgresql://maglev@127.0.0.1:PORT/postgres).
inline std::string postgresql_cluster_url() {
  const char* state = std::getenv("MAGLEV_TEST_POSTGRESQL_STATE");
  if (state == nullptr)
    throw std::runtime_error("MAGLEV_TEST_POSTGRESQL_STATE is not set: run the PostgreSQL tests through ctest "
                             "(its fixture postgresql starts the cluster)");
  std::ifstream in(state);
  for (std::string line; std::getline(in, line);)
    if (line.rfind("URL=", 0) == 0) return line.substr(4);
  throw std::runtime_error(std::string("no PostgreSQL test cluster: ") + state +
                           " is missing or has no URL (did postgresql_cluster_start fail?)");
}

// Runs one statement on the cluster's maintenance database; throws with PostgreSQL's message.
inline void postgresql_admin(const std::string& sql) {
  PGconn* c = PQconnectdb(postgresql_cluster_url().c_str());
  std::string error;
  if (PQstatus(c) != CONNECTION_OK) {
    error = PQerrorMessage(c);
  } else {
    PGresult* r = PQexec(c, sql.c_str());
    if (PQresultStatus(r) != PGRES_COMMAND_OK && PQresultStatus(r) != PGRES_TUPLES_OK) error = PQresultErrorMessage(r);
    PQclear(r);
  }
  PQfinish(c);
  if (!error.empty()) throw std::runtime_error("PostgreSQL test cluster: " + sql + ": " + error);
}

// A database of its own on the cluster, dropped when the object goes.
class PostgresDatabase {
 public:
  PostgresDatabase() {
    static std::atomic<int> counter{0};
    name_ = "test_" + std::to_string(::getpid()) + "_" + std::to_string(counter++);
    postgresql_admin("CREATE DATABASE " + name_);
    const std::string cluster = postgresql_cluster_url();
    url_ = cluster.substr(0, cluster.rfind('/') + 1) + name_;
  }
  ~PostgresDatabase() {
    try {
      postgresql_admin("DROP DATABASE IF EXISTS " + name_ + " WITH (FORCE)");
    } catch (const std::exception&) {
      // the cluster is stopped at the end anyway
    }
  }
  PostgresDatabase(const PostgresDatabase&) = delete;
  PostgresDatabase& operator=(const PostgresDatabase&) = delete;
  const std::string& url() const { return url_; }
  const std::string& name() const { return name_; }

 private:
  std::string name_, url_;
};

enum class Engine { sqlite, postgresql };

// Test names: .../SQLite and .../PostgreSQL.
inline std::string engine_name(const testing::TestParamInfo<Engine>& info) {
  return info.param == Engine::sqlite ? "SQLite" : "PostgreSQL";
}

// The database a test opens on its engine: the SQLite path given, or a fresh PostgreSQL
// database (kept as long as this object).
class EngineDatabase {
 public:
  EngineDatabase(Engine engine, const std::string& sqlite_path) {
    if (engine == Engine::postgresql) {
      pg_.emplace();
      database_ = pg_->url();
    } else {
      database_ = sqlite_path;
    }
  }
  const std::string& database() const { return database_; }

 private:
  std::optional<PostgresDatabase> pg_;
  std::string database_;
};

}  // namespace lab_test
