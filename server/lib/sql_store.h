// What the parts of the SQL store share (internal to maglev_server): the error guard of every
// store method, the factories of its course, LTI and station parts (sql_course_store.cpp, ...,
// used by sql_store.cpp), and the SQL of SqlStore::list_runs, exposed for the white-box tests.
// One SqlStore serves both engines (sql.h): SQLite (open_sqlite_store) and PostgreSQL
// (open_postgresql_store).
#pragma once

#include "maglev/server/cluster_store.h"
#include "maglev/server/course_store.h"
#include "maglev/server/lti_store.h"
#include "maglev/server/station_store.h"
#include "maglev/server/store.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <variant>
#include <vector>

namespace maglev::server::sql {

class Connection;  // sql.h
enum class Dialect;  // sql.h

// Runs f; a StoreError, a JSON error or a filesystem error leaving it becomes
// StoreError("<what>: ...") ("<what>: invalid JSON: ..." for JSON).
template <class F>
auto guarded(const std::string& what, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const StoreError& e) {
    throw StoreError(what + ": " + e.what());
  } catch (const nlohmann::json::exception& e) {
    throw StoreError(what + ": invalid JSON: " + e.what());
  } catch (const std::filesystem::filesystem_error& e) {
    throw StoreError(what + ": " + e.what());
  }
}

// The SQL of SqlStore::list_runs in the dialect, exposed for tests (EXPLAIN QUERY PLAN). Only
// fixed text chosen from the query's fields: every value is a parameter. `count` binds `parameters`;
// `page` binds `parameters`, then the limit and the offset. Throws StoreError on an unknown
// sort key.
using QueryValue = std::variant<std::int64_t, std::string>;
struct ListRunsSql {
  std::string count;
  std::string page;
  std::vector<QueryValue> parameters;
};
ListRunsSql list_runs_sql(const RunQuery& query, Dialect dialect);

// The course part of the store (sql_course_store.cpp) on the store's two connections (the
// same connection twice for SQLite's ":memory:").
std::unique_ptr<CourseStore> make_course_store(Connection& writer, Connection& reader);
// The LTI part (sql_lti_store.cpp) and the stations (sql_station_store.cpp), likewise.
std::unique_ptr<LtiStore> make_lti_store(Connection& writer, Connection& reader);
std::unique_ptr<StationStore> make_station_store(Connection& writer, Connection& reader);
// The servers of the database and their live sessions (sql_cluster_store.cpp), likewise.
std::unique_ptr<ClusterStore> make_cluster_store(Connection& writer, Connection& reader);

}  // namespace maglev::server::sql
