// The migration runner of the SQL store (sql_migrations.h) and latest_migration (store.h).
#include "sql_migrations.h"

#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <system_error>

namespace maglev::server {

namespace sql {
namespace {

std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw StoreError("cannot read migration '" + path.string() + "'");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw StoreError("cannot read migration '" + path.string() + "'");
  return text.str();
}

}  // namespace

std::vector<Migration> list_migrations(const std::filesystem::path& dir) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec))
    throw StoreError("migrations directory '" + dir.string() + "' does not exist");
  static const std::regex name_pattern(R"(^([0-9]{4})_(.+)\.sql$)");
  std::map<int, std::filesystem::path> found;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    if (!entry.is_regular_file(ec)) continue;
    const std::string name = entry.path().filename().string();
    std::smatch m;
    if (!std::regex_match(name, m, name_pattern)) continue;
    const int number = std::stoi(m[1].str());
    if (number == 0) throw StoreError("migration '" + entry.path().string() + "': numbers start at 0001");
    auto [it, inserted] = found.emplace(number, entry.path());
    if (!inserted) {
      throw StoreError("migrations '" + it->second.string() + "' and '" + entry.path().string() +
                       "' have the same number");
    }
  }
  if (ec) throw StoreError("cannot list migrations directory '" + dir.string() + "': " + ec.message());
  std::vector<Migration> out;
  int expected = 1;
  for (const auto& [number, path] : found) {
    if (number != expected) {
      throw StoreError("migrations directory '" + dir.string() + "' has no migration " +
                       std::to_string(expected) + " before '" + path.filename().string() + "'");
    }
    out.push_back({number, path});
    ++expected;
  }
  return out;
}

std::filesystem::path migrations_of(const std::filesystem::path& dir, Dialect dialect) {
  return dialect == Dialect::postgresql ? dir / "postgresql" : dir;
}

int check_version(Database& db, const std::vector<Migration>& migrations) {
  const int code_version = migrations.empty() ? 0 : migrations.back().number;
  const int version = db.schema_version();
  if (version > code_version) {
    throw StoreError("database schema version " + std::to_string(version) +
                     " is newer than this maglev-lab (" + std::to_string(code_version) +
                     "); upgrade maglev-lab");
  }
  return version;
}

void migrate(Database& db, const std::vector<Migration>& migrations) {
  const int version = check_version(db, migrations);
  for (const auto& m : migrations) {
    if (m.number <= version) continue;
    const std::string script = read_file(m.path);
    Transaction tx(db, Transaction::Kind::immediate);
    // Another process may have applied it while this one waited for the write lock.
    if (db.schema_version() >= m.number) continue;
    db.exec(script, "migration '" + m.path.string() + "' failed and was rolled back");
    db.set_schema_version(m.number);
    tx.commit();
  }
}

}  // namespace sql

int latest_migration(const std::filesystem::path& migrations_dir) {
  const auto migrations = sql::list_migrations(migrations_dir);
  return migrations.empty() ? 0 : migrations.back().number;
}

}  // namespace maglev::server
