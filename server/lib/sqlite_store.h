// What the two SQLite stores share (internal to maglev_server): the error guard of every store
// method, the course store's factory (sqlite_course_store.cpp, used by sqlite_store.cpp), and
// the SQL of SqliteStore::list_runs, exposed for the white-box tests.
#pragma once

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

namespace maglev::server::sqlite {

class Connection;  // sqlite.h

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

// The SQL of SqliteStore::list_runs, exposed for tests (EXPLAIN QUERY PLAN). Only fixed text
// chosen from the query's fields: every value is a parameter. `count` binds `parameters`;
// `page` binds `parameters`, then the limit and the offset. Throws StoreError on an unknown
// sort key.
using QueryValue = std::variant<std::int64_t, std::string>;
struct ListRunsSql {
  std::string count;
  std::string page;
  std::vector<QueryValue> parameters;
};
ListRunsSql list_runs_sql(const RunQuery& query);

// The course part of the store (sqlite_course_store.cpp) on the store's two connections (the
// same connection twice for ":memory:").
std::unique_ptr<CourseStore> make_course_store(Connection& writer, Connection& reader);
// The LTI part (sqlite_lti_store.cpp), likewise.
std::unique_ptr<LtiStore> make_lti_store(Connection& writer, Connection& reader);
std::unique_ptr<StationStore> make_station_store(Connection& writer, Connection& reader);

}  // namespace maglev::server::sqlite
