// The PostgreSQL engine of sql.h (postgres.h): its Cursor and Database on libpq.
#include "postgres.h"

#include <array>
#include <bit>
#include <charconv>
#include <cstdlib>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

namespace maglev::server::postgres {
namespace {

// Type OIDs (PostgreSQL's pg_type.dat): the parameters are sent with these.
constexpr unsigned int8_oid = 20, float8_oid = 701, text_oid = 25, bytea_oid = 17;

sql::Failure failure_of(std::string_view sqlstate) {
  if (sqlstate == "23505") return sql::Failure::unique;
  if (sqlstate == "23503") return sql::Failure::foreign_key;
  if (sqlstate == "23514") return sql::Failure::check;
  if (sqlstate == "23502") return sql::Failure::not_null;
  if (sqlstate == "40001" || sqlstate == "40P01" || sqlstate == "55P03" || sqlstate == "57014")
    return sql::Failure::busy;  // serialization, deadlock, lock or statement timeout
  if (sqlstate == "53100") return sql::Failure::full;  // disk full
  if (sqlstate.starts_with("08")) return sql::Failure::connection;
  return sql::Failure::other;
}

std::string trimmed(const char* message) {
  std::string s = message != nullptr ? message : "";
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s.empty() ? std::string("unknown error") : s;
}

void put_be64(char* out, std::uint64_t v) {
  for (int i = 7; i >= 0; --i) {
    out[i] = static_cast<char>(v & 0xff);
    v >>= 8;
  }
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

class PgCursor final : public sql::Cursor {
 public:
  PgCursor(Database& db, std::string_view sql, bool persistent) : db_(db), original_(sql), persistent_(persistent) {
    Numbered n = number_parameters(sql);
    sql_ = std::move(n.sql);
    params_.resize(static_cast<std::size_t>(n.parameters));
  }
  ~PgCursor() override { PQclear(result_); }
  PgCursor(const PgCursor&) = delete;
  PgCursor& operator=(const PgCursor&) = delete;

  void bind_int64(int index, std::int64_t value) override {
    Param& p = param(index);
    p.bytes.resize(8);
    put_be64(p.bytes.data(), static_cast<std::uint64_t>(value));
    p.type = int8_oid;
    p.null = false;
  }
  void bind_double(int index, double value) override {
    Param& p = param(index);
    p.bytes.resize(8);
    put_be64(p.bytes.data(), std::bit_cast<std::uint64_t>(value));
    p.type = float8_oid;
    p.null = false;
  }
  void bind_text(int index, std::string_view text) override {
    Param& p = param(index);
    p.bytes.assign(text.begin(), text.end());
    p.type = text_oid;
    p.null = false;
  }
  void bind_blob(int index, sql::Blob data) override {
    Param& p = param(index);
    p.bytes.assign(data.begin(), data.end());
    p.type = bytea_oid;
    p.null = false;
  }
  void bind_null(int index) override {
    Param& p = param(index);
    p.bytes.clear();
    p.type = 0;  // unknown: PostgreSQL infers it from the statement
    p.null = true;
  }

  bool step() override {
    if (result_ == nullptr) {
      const std::size_t n = params_.size();
      std::vector<unsigned> types(n);
      std::vector<const char*> values(n);
      std::vector<int> lengths(n);
      for (std::size_t i = 0; i < n; ++i) {
        const Param& p = params_[i];
        types[i] = p.type;
        values[i] = p.null ? nullptr : (p.bytes.empty() ? "" : p.bytes.data());
        lengths[i] = static_cast<int>(p.bytes.size());
      }
      const std::string what = "executing [" + sql::shorten(original_) + "]";
      if (persistent_) {
        db_.ensure_connected(sql_);  // a reconnection first: it forgets the prepared statements
        // A cached statement is prepared once per connection and parameter types (a NULL's
        // type is left to PostgreSQL), and executed by name after that.
        if (prepared_generation_ != db_.generation() || prepared_types_ != types) {
          // The one it replaces goes (types that change with NULLs would otherwise pile up).
          // (Outside a transaction only: a failed DEALLOCATE would abort one.)
          if (!prepared_name_.empty() && prepared_generation_ == db_.generation() && !db_.in_transaction())
            db_.exec_quietly("DEALLOCATE " + prepared_name_);
          prepared_name_ = db_.prepare_named(sql_, static_cast<int>(n), types.data(), what);
          prepared_generation_ = db_.generation();
          prepared_types_ = types;
        }
        result_ = db_.execute_prepared(prepared_name_, sql_, static_cast<int>(n), values.data(), lengths.data(), what);
      } else {
        result_ = db_.execute(sql_, static_cast<int>(n), types.data(), values.data(), lengths.data(), what);
      }
      rows_ = PQntuples(result_);
      row_ = -1;
    }
    if (row_ + 1 >= rows_) {
      row_ = rows_;
      return false;
    }
    ++row_;
    return true;
  }

  void reset() noexcept override {
    PQclear(result_);
    result_ = nullptr;
    rows_ = row_ = 0;
    for (Param& p : params_) {
      p.null = true;
      p.type = 0;
      p.bytes.clear();
    }
  }

  bool is_null(int column) const override { return PQgetisnull(current(), row_, column) == 1; }

  std::int64_t int64(int column) const override {
    if (is_null(column)) return 0;
    const std::string_view v = value(column);
    if (v == "t") return 1;
    if (v == "f") return 0;
    std::int64_t out = 0;
    const auto [end, ec] = std::from_chars(v.data(), v.data() + v.size(), out);
    if (ec == std::errc() && end == v.data() + v.size()) return out;
    // A numeric with a fraction (an average): its integer part, as SQLite's would be.
    const double d = real(column);
    if (std::isfinite(d) && std::fabs(d) < 9.2e18) return static_cast<std::int64_t>(d);
    fail_column(column, "is no integer");
  }

  double real(int column) const override {
    if (is_null(column)) return 0.0;
    const std::string_view v = value(column);
    if (v == "NaN") return std::numeric_limits<double>::quiet_NaN();
    if (v == "Infinity") return std::numeric_limits<double>::infinity();
    if (v == "-Infinity") return -std::numeric_limits<double>::infinity();
    double out = 0;
    const auto [end, ec] = std::from_chars(v.data(), v.data() + v.size(), out);
    if (ec != std::errc() || end != v.data() + v.size()) fail_column(column, "is no number");
    return out;
  }

  std::string text(int column) const override {
    if (is_null(column)) return {};
    return std::string(value(column));
  }

  sql::Blob blob(int column) const override {
    if (is_null(column)) return {};
    const std::string_view v = value(column);
    // bytea's text form: \x and two hex digits a byte (bytea_output = hex, set at connect).
    if (v.size() < 2 || v[0] != '\\' || v[1] != 'x' || v.size() % 2 != 0) {
      // Text read as bytes (a blob column of another type).
      blob_.assign(v.begin(), v.end());
      return {reinterpret_cast<const unsigned char*>(blob_.data()), blob_.size()};
    }
    blob_.resize((v.size() - 2) / 2);
    for (std::size_t i = 0; i < blob_.size(); ++i) {
      const int hi = hex_value(v[2 + 2 * i]), lo = hex_value(v[3 + 2 * i]);
      if (hi < 0 || lo < 0) fail_column(column, "is no hex bytea");
      blob_[i] = static_cast<char>(hi * 16 + lo);
    }
    return {reinterpret_cast<const unsigned char*>(blob_.data()), blob_.size()};
  }

  std::string sql() const override { return original_; }

 private:
  struct Param {
    std::vector<char> bytes;
    unsigned type = 0;
    bool null = true;
  };

  Param& param(int index) {
    if (index < 1 || static_cast<std::size_t>(index) > params_.size())
      throw sql::Error("binding parameter " + std::to_string(index) + " [" + sql::shorten(original_) +
                           "]: the statement has " + std::to_string(params_.size()),
                       sql::Failure::other, 0);
    return params_[static_cast<std::size_t>(index - 1)];
  }
  const PGresult* current() const {
    if (result_ == nullptr || row_ < 0 || row_ >= rows_)
      throw StoreError("reading [" + sql::shorten(original_) + "]: no current row");
    return result_;
  }
  std::string_view value(int column) const {
    const PGresult* r = current();
    if (column < 0 || column >= PQnfields(r))
      throw StoreError("reading [" + sql::shorten(original_) + "]: no column " + std::to_string(column));
    return {PQgetvalue(r, row_, column), static_cast<std::size_t>(PQgetlength(r, row_, column))};
  }
  [[noreturn]] void fail_column(int column, const std::string& what) const {
    throw StoreError("reading [" + sql::shorten(original_) + "]: column " + std::to_string(column) + " " + what);
  }

  Database& db_;
  std::string original_, sql_;
  bool persistent_ = false;
  std::string prepared_name_;
  std::uint64_t prepared_generation_ = 0;
  std::vector<unsigned> prepared_types_;
  std::vector<Param> params_;
  PGresult* result_ = nullptr;
  int rows_ = 0, row_ = 0;
  mutable std::vector<char> blob_;
};

}  // namespace

std::string redacted(const std::string& url) {
  std::string out = url;
  // postgresql://user:password@host/...
  const auto scheme = out.find("://");
  if (scheme != std::string::npos) {
    const auto start = scheme + 3;
    const auto at = out.find('@', start);
    const auto slash = out.find('/', start);
    if (at != std::string::npos && (slash == std::string::npos || at < slash)) {
      const auto colon = out.find(':', start);
      if (colon != std::string::npos && colon < at) out.replace(colon + 1, at - colon - 1, "***");
    }
  }
  // ...?password=secret&...
  for (std::size_t pos = out.find("password="); pos != std::string::npos; pos = out.find("password=", pos + 1)) {
    const auto value = pos + 9;
    const auto end = out.find('&', value);
    out.replace(value, (end == std::string::npos ? out.size() : end) - value, "***");
  }
  if (out.size() > 200) out = out.substr(0, 200) + "...";
  return "'" + out + "'";
}

Numbered number_parameters(std::string_view sql) {
  Numbered out;
  out.sql.reserve(sql.size() + 8);
  int largest = 0;
  for (std::size_t i = 0; i < sql.size(); ++i) {
    const char c = sql[i];
    if (c == '\'' || c == '"') {  // a literal or a quoted name, '' and "" inside it
      const std::size_t end = sql.find(c, i + 1);
      const std::size_t stop = end == std::string_view::npos ? sql.size() : end + 1;
      out.sql.append(sql.substr(i, stop - i));
      i = stop - 1;
    } else if (c == '-' && i + 1 < sql.size() && sql[i + 1] == '-') {  // a comment to the line's end
      const std::size_t end = sql.find('\n', i);
      const std::size_t stop = end == std::string_view::npos ? sql.size() : end;
      out.sql.append(sql.substr(i, stop - i));
      i = stop - 1;
    } else if (c == '?') {
      std::size_t j = i + 1;
      int number = 0;
      while (j < sql.size() && sql[j] >= '0' && sql[j] <= '9' && number < 100000) number = number * 10 + (sql[j++] - '0');
      if (j == i + 1) number = largest + 1;
      largest = std::max(largest, number);
      out.sql += '$';
      out.sql += std::to_string(number);
      i = j - 1;
    } else {
      out.sql += c;
    }
  }
  out.parameters = largest;
  return out;
}

Database::Database(const std::string& url, bool read_only) : url_(url), read_only_(read_only) {
  // The URL's own settings win over these defaults (later keywords override earlier ones).
  const std::array<const char*, 4> keywords = {"connect_timeout", "application_name", "dbname", nullptr};
  const std::array<const char*, 4> values = {"10", "maglev-lab", url.c_str(), nullptr};
  conn_ = PQconnectdbParams(keywords.data(), values.data(), 1);
  if (conn_ == nullptr) throw StoreError("cannot connect to PostgreSQL " + redacted(url) + ": out of memory");
  if (PQstatus(conn_) != CONNECTION_OK) {
    const std::string message = trimmed(PQerrorMessage(conn_));
    PQfinish(conn_);
    conn_ = nullptr;
    throw StoreError("cannot connect to PostgreSQL " + redacted(url) + ": " + message);
  }
  set_up();
}

Database::~Database() {
  clear_cache();
  PQfinish(conn_);
}

void Database::set_up() {
  PQsetNoticeProcessor(conn_, [](void*, const char*) {}, nullptr);  // NOTICEs are not errors
  exec("SET statement_timeout = 60000; SET idle_in_transaction_session_timeout = 60000; "
       "SET bytea_output = 'hex'; SET client_encoding = 'UTF8'",
       "setting up the PostgreSQL connection");
  if (read_only_) exec("SET default_transaction_read_only = on", "making the read connection read-only");
}

void Database::ensure_connected(std::string_view sql) {
  if (PQstatus(conn_) == CONNECTION_OK) return;
  if (in_transaction_ && sql != "ROLLBACK")
    throw sql::Error("the connection to PostgreSQL was lost inside a transaction (it was rolled back)",
                     sql::Failure::connection, 0);
  PQreset(conn_);
  in_transaction_ = false;
  ++generation_;  // the prepared statements went with the old connection
  if (PQstatus(conn_) != CONNECTION_OK)
    throw sql::Error("cannot reconnect to PostgreSQL " + redacted(url_) + ": " + trimmed(PQerrorMessage(conn_)),
                     sql::Failure::connection, 0);
  set_up();
}

PGresult* Database::checked(PGresult* result, const std::string& sql, std::string_view what) {
  const ExecStatusType status = result != nullptr ? PQresultStatus(result) : PGRES_FATAL_ERROR;
  if (status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK) {
    std::string sqlstate;
    std::string message;
    if (result != nullptr) {
      const char* state = PQresultErrorField(result, PG_DIAG_SQLSTATE);
      sqlstate = state != nullptr ? state : "";
      message = trimmed(PQresultErrorMessage(result));
    } else {
      message = trimmed(PQerrorMessage(conn_));
    }
    PQclear(result);
    const bool lost = PQstatus(conn_) != CONNECTION_OK;
    note_transaction(sql);
    throw sql::Error(std::string(what) + ": " + message, lost ? sql::Failure::connection : failure_of(sqlstate), 0,
                     sqlstate);
  }
  note_transaction(sql);
  const char* tuples = PQcmdTuples(result);
  changes_ = (tuples != nullptr && *tuples != '\0') ? std::atoi(tuples) : 0;
  // COMMIT of a transaction an error aborted is answered ROLLBACK, not an error.
  if (sql == "COMMIT" && std::strcmp(PQcmdStatus(result), "ROLLBACK") == 0) {
    PQclear(result);
    throw sql::Error(std::string(what) + ": the transaction was rolled back by an earlier error",
                     sql::Failure::other, 0);
  }
  return result;
}

PGresult* Database::execute(const std::string& sql, int count, const unsigned* types, const char* const* values,
                            const int* lengths, std::string_view what) {
  ensure_connected(sql);
  std::vector<int> formats(static_cast<std::size_t>(count), 1);  // every parameter in binary
  return checked(PQexecParams(conn_, sql.c_str(), count, types, values, lengths, formats.data(), 0), sql, what);
}

void Database::exec(const std::string& sql, std::string_view what) {
  ensure_connected(sql);
  PQclear(checked(PQexec(conn_, sql.c_str()), sql, what));
}

void Database::exec_quietly(const std::string& sql) noexcept {
  if (PQstatus(conn_) == CONNECTION_OK) PQclear(PQexec(conn_, sql.c_str()));
  note_transaction(sql);
}

void Database::note_transaction(std::string_view sql) {
  if (PQstatus(conn_) == CONNECTION_OK) {
    const PGTransactionStatusType t = PQtransactionStatus(conn_);
    in_transaction_ = t == PQTRANS_INTRANS || t == PQTRANS_INERROR || t == PQTRANS_ACTIVE;
  } else if (sql == "ROLLBACK") {
    in_transaction_ = false;   // the server rolled the transaction back when the link went
  }
  // Else a lost link keeps what it was: inside a transaction every later statement fails until
  // the ROLLBACK (ensure_connected), so nothing of it runs on a fresh link in autocommit.
}

void Database::begin(sql::TransactionKind kind) {
  try {
    if (kind == sql::TransactionKind::immediate) {
      exec("BEGIN; SELECT pg_advisory_xact_lock(" + std::to_string(write_lock_key) + ")", "beginning a write transaction");
    } else {
      exec("BEGIN ISOLATION LEVEL REPEATABLE READ", "beginning a read transaction");
    }
  } catch (...) {
    // BEGIN may have opened the transaction before the lock wait failed (a timeout): no
    // Transaction object owns it, so it is rolled back here.
    exec_quietly("ROLLBACK");
    throw;
  }
}

int Database::schema_version() {
  // A read of the catalog's table with the statement's snapshot (to_regclass reads a catalog
  // cache that a server which waited for another's migration has not refreshed yet).
  if (row<std::int64_t>("SELECT count(*) FROM pg_catalog.pg_tables WHERE schemaname = current_schema() "
                        "AND tablename = 'maglev_schema'") == 0)
    return 0;
  const auto version = one<std::int64_t>("SELECT version FROM maglev_schema");
  return version ? static_cast<int>(*version) : 0;
}

void Database::set_schema_version(int version) {
  exec("CREATE TABLE IF NOT EXISTS maglev_schema (version INTEGER NOT NULL); DELETE FROM maglev_schema; "
       "INSERT INTO maglev_schema (version) VALUES (" +
           std::to_string(version) + ")",
       "setting the schema version");
}

std::unique_ptr<sql::Cursor> Database::open_cursor(std::string_view sql, bool persistent) {
  return std::make_unique<PgCursor>(*this, sql, persistent);
}

std::string Database::prepare_named(const std::string& sql, int count, const unsigned* types, std::string_view what) {
  ensure_connected(sql);
  std::string name = "maglev_" + std::to_string(++prepared_);
  PQclear(checked(PQprepare(conn_, name.c_str(), sql.c_str(), count, types), sql, what));
  return name;
}

PGresult* Database::execute_prepared(const std::string& name, const std::string& sql, int count,
                                     const char* const* values, const int* lengths, std::string_view what) {
  ensure_connected(sql);
  std::vector<int> formats(static_cast<std::size_t>(count), 1);
  return checked(PQexecPrepared(conn_, name.c_str(), count, values, lengths, formats.data(), 0), sql, what);
}

std::string Database::insert_text(std::string_view sql) const { return std::string(sql) + " RETURNING id"; }

std::int64_t Database::inserted_id(sql::Statement& s) {
  if (!s.step()) throw StoreError("no id from [" + sql::shorten(s.sql()) + "]");
  return s.int64(0);
}

}  // namespace maglev::server::postgres
