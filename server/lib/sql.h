// The query layer the stores are written with (internal to maglev_server), the same on both
// engines: SQLite (sqlite.h) and PostgreSQL (postgres.h) implement a Database and its Cursors.
//   Database     one connection, with a cache of prepared statements, and the query helper:
//                db.run(sql, args...) -> changes, db.insert(sql, args...) -> the new row's id,
//                db.row<Ts...>(sql, args...), db.one<Ts...>(sql, args...) (optional),
//                db.first(sql, args..., read), db.all(sql, args..., read),
//                db.each(sql, args..., f), db.exists(sql, args...)
//   Statement    one prepared statement: bind by position, step, read columns (also the row the
//                helper's callbacks read: sql::Row)
//   Transaction  BEGIN ... COMMIT, rolled back when left by an exception; a savepoint inside a
//                transaction already open
//   Savepoint    SAVEPOINT name ... RELEASE SAVEPOINT name, rolled back to when left unreleased
//   Connection   a Database with the mutex that guards it: lock() is the way to the Database
// SQL is written once for both engines: parameters are ? or ?N (PostgreSQL's cursor renumbers
// them $N), and only what both engines accept (ON CONFLICT, NULLS LAST, no PRAGMA, no
// INSERT OR ...). Where the engines must differ the store asks db.dialect().
// Every failure throws sql::Error (a StoreError) naming what failed, with the engine's message,
// the kind of failure both engines share (a unique or foreign-key violation, ...) and the
// engine's own code. Not thread-safe by themselves: the store reaches each Database under its
// Connection's mutex.
#pragma once

#include "maglev/server/store.h"

#include <concepts>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <tuple>
#include <type_traits>
#include <unordered_map>
#include <utility>
#include <variant>
#include <vector>

namespace maglev::server::sql {

enum class Dialect { sqlite, postgresql };

// What went wrong, in terms both engines share.
enum class Failure { other, unique, foreign_key, check, not_null, busy, full, connection };

// A failed call: StoreError("<what>: <the engine's message>"), the shared kind, and the
// engine's code (SQLite's extended result code; 0 on PostgreSQL, whose SQLSTATE is sqlstate()).
class Error : public StoreError {
 public:
  Error(const std::string& message, Failure failure, int code, std::string sqlstate = {})
      : StoreError(message), failure_(failure), code_(code), sqlstate_(std::move(sqlstate)) {}
  Failure failure() const noexcept { return failure_; }
  int code() const noexcept { return code_; }
  const std::string& sqlstate() const noexcept { return sqlstate_; }

 private:
  Failure failure_;
  int code_;
  std::string sqlstate_;
};

// A blob parameter (an empty one binds a zero-length blob, not NULL).
using Blob = std::span<const unsigned char>;

// A list of parameters known at run time, bound at consecutive positions among the others:
// s.bind_all(a, spread(values), b) binds a to ?1, values to ?2.. and b after them.
template <class Range>
struct Spread {
  const Range& values;
};
template <class Range>
Spread<Range> spread(const Range& values) {
  return Spread<Range>{values};
}

// The first 80 characters of an SQL text on one line, for error messages.
std::string shorten(std::string_view sql);

// What an engine implements for one prepared statement. Parameters are numbered from 1,
// columns from 0. Errors throw sql::Error naming the statement.
class Cursor {
 public:
  virtual ~Cursor() = default;
  virtual void bind_int64(int index, std::int64_t value) = 0;
  virtual void bind_double(int index, double value) = 0;
  virtual void bind_text(int index, std::string_view text) = 0;
  virtual void bind_blob(int index, Blob data) = 0;
  virtual void bind_null(int index) = 0;
  virtual bool step() = 0;
  virtual void reset() noexcept = 0;
  virtual bool is_null(int column) const = 0;
  virtual std::int64_t int64(int column) const = 0;
  virtual double real(int column) const = 0;
  virtual std::string text(int column) const = 0;
  virtual Blob blob(int column) const = 0;  // valid until the next step/reset
  virtual std::string sql() const = 0;
};

class Statement;
using Row = Statement;  // what the helper's callbacks read: the statement on its current row

namespace detail {
template <class T>
struct is_optional : std::false_type {};
template <class T>
struct is_optional<std::optional<T>> : std::true_type {};
template <class T>
inline constexpr bool always_false = false;
// One column's type for one column, a tuple for several.
template <class... Ts>
struct columns_of {
  using type = std::tuple<Ts...>;
};
template <class T>
struct columns_of<T> {
  using type = T;
};
template <class F>
using read_result = std::decay_t<std::invoke_result_t<F&, const Row&>>;
}  // namespace detail

template <class... Ts>
using Columns = typename detail::columns_of<Ts...>::type;

class Statement {
 public:
  explicit Statement(std::unique_ptr<Cursor> cursor) : cursor_(std::move(cursor)) {}

  // -- binding: parameters are numbered from 1 --------------------------------------------------
  Statement& bind(int index, std::int64_t value) {
    cursor_->bind_int64(index, value);
    return *this;
  }
  Statement& bind(int index, int value) { return bind(index, static_cast<std::int64_t>(value)); }
  Statement& bind(int index, double value) {
    cursor_->bind_double(index, value);
    return *this;
  }
  Statement& bind(int index, std::string_view text) {  // copied
    cursor_->bind_text(index, text);
    return *this;
  }
  Statement& bind(int index, const std::string& text) { return bind(index, std::string_view(text)); }
  Statement& bind(int index, const char* text) { return bind(index, std::string_view(text)); }
  Statement& bind(int index, Blob data) {  // copied; empty: a zero-length blob
    cursor_->bind_blob(index, data);
    return *this;
  }
  Statement& bind_null(int index) {
    cursor_->bind_null(index);
    return *this;
  }
  Statement& bind(int index, std::nullopt_t) { return bind_null(index); }
  Statement& bind(int index, std::nullptr_t) { return bind_null(index); }
  // 1 or 0 (only a bool: a pointer does not turn into one here)
  template <class B>
    requires std::same_as<B, bool>
  Statement& bind(int index, B value) {
    return bind(index, static_cast<std::int64_t>(value ? 1 : 0));
  }
  // The value, or NULL when empty.
  template <class T>
  Statement& bind(int index, const std::optional<T>& value) {
    return value ? bind(index, *value) : bind_null(index);
  }
  // The alternative it holds.
  template <class... Ts>
  Statement& bind(int index, const std::variant<Ts...>& value) {
    std::visit([&](const auto& alternative) { bind(index, alternative); }, value);
    return *this;
  }
  // Binds the arguments to ?1, ?2, ... in order (a spread(list) to as many positions as it has
  // values). Any type bind(index, value) takes: integers, double, bool, text, Blob, NULL
  // (std::nullopt), std::optional and std::variant of those.
  template <class... Args>
  Statement& bind_all(const Args&... args) {
    [[maybe_unused]] int index = 0;
    (bind_next(index, args), ...);
    return *this;
  }

  // -- stepping ----------------------------------------------------------------------------------
  // One step: true when a row is available, false when the statement is done.
  bool step() { return cursor_->step(); }
  // Steps to the end, ignoring any rows.
  void run() {
    while (step()) {
    }
  }
  // Back to the start with every binding cleared (never throws: the error, if any, was
  // reported by step()).
  void reset() noexcept { cursor_->reset(); }

  // The first row read by read(row), or nullopt when there is none (later rows are not read).
  template <class F>
  std::optional<detail::read_result<F>> first(F&& read) {
    if (!step()) return std::nullopt;
    return std::invoke(read, std::as_const(*this));
  }
  // read(row) of every row, in order.
  template <class F>
  std::vector<detail::read_result<F>> all(F&& read) {
    std::vector<detail::read_result<F>> out;
    while (step()) out.push_back(std::invoke(read, std::as_const(*this)));
    return out;
  }
  // f(row) for every row.
  template <class F>
  void each(F&& f) {
    while (step()) std::invoke(f, std::as_const(*this));
  }
  // The first row's columns 0.. as Ts (one value, or a tuple for several), or nullopt.
  template <class... Ts>
  std::optional<Columns<Ts...>> one() {
    if (!step()) return std::nullopt;
    return columns<Ts...>();
  }
  // The same for a statement that always yields a row (an aggregate, a pragma); throws
  // StoreError when it yields none.
  template <class... Ts>
  Columns<Ts...> row() {
    if (!step()) throw StoreError("no row from [" + shorten(sql()) + "]");
    return columns<Ts...>();
  }

  // -- reading the current row: columns are numbered from 0 -------------------------------------
  bool is_null(int column) const { return cursor_->is_null(column); }
  std::int64_t int64(int column) const { return cursor_->int64(column); }
  double real(int column) const { return cursor_->real(column); }
  std::string text(int column) const { return cursor_->text(column); }
  std::optional<std::int64_t> optional_int64(int column) const {
    if (is_null(column)) return std::nullopt;
    return int64(column);
  }
  Blob blob(int column) const { return cursor_->blob(column); }  // valid until the next step/reset

  // Column `index` as T: std::int64_t, double, bool (non-zero), std::string, std::vector<unsigned
  // char> (a copy of the blob), or std::optional of one of those (nullopt for NULL).
  template <class T>
  T column(int index) const {
    if constexpr (detail::is_optional<T>::value) {
      if (is_null(index)) return std::nullopt;
      return column<typename T::value_type>(index);
    } else if constexpr (std::is_same_v<T, std::int64_t>) {
      return int64(index);
    } else if constexpr (std::is_same_v<T, double>) {
      return real(index);
    } else if constexpr (std::is_same_v<T, bool>) {
      return int64(index) != 0;
    } else if constexpr (std::is_same_v<T, std::string>) {
      return text(index);
    } else if constexpr (std::is_same_v<T, std::vector<unsigned char>>) {
      const Blob data = blob(index);
      return T(data.begin(), data.end());
    } else {
      static_assert(detail::always_false<T>, "no column reader for this type");
    }
  }
  // Columns 0.. of the current row as Ts: one value, or a tuple for several.
  template <class... Ts>
  Columns<Ts...> columns() const {
    if constexpr (sizeof...(Ts) == 1) {
      return column<Ts...>(0);
    } else {
      return columns_from<Ts...>(std::index_sequence_for<Ts...>{});
    }
  }

  std::string sql() const { return cursor_->sql(); }
  Cursor& cursor() const { return *cursor_; }

 private:
  template <class T>
  void bind_next(int& index, const T& value) {
    ++index;
    bind(index, value);
  }
  template <class Range>
  void bind_next(int& index, const Spread<Range>& list) {
    for (const auto& value : list.values) {
      ++index;
      bind(index, value);
    }
  }
  template <class... Ts, std::size_t... I>
  std::tuple<Ts...> columns_from(std::index_sequence<I...>) const {
    return std::tuple<Ts...>{column<Ts>(static_cast<int>(I))...};
  }
  std::unique_ptr<Cursor> cursor_;
};

// A cached statement lent by Database::cached: reset (bindings cleared, read locks released)
// when the lease ends, so the statement never keeps a transaction open.
class StatementLease {
 public:
  explicit StatementLease(Statement& statement) : statement_(&statement) {}
  ~StatementLease() { statement_->reset(); }
  StatementLease(const StatementLease&) = delete;
  StatementLease& operator=(const StatementLease&) = delete;
  Statement* operator->() const { return statement_; }
  Statement& operator*() const { return *statement_; }

 private:
  Statement* statement_;
};

namespace detail {
// Binds every argument but the last to the statement; returns the last (the callback).
template <class Tuple, std::size_t... I>
auto& bind_leading(Statement& s, const Tuple& args, std::index_sequence<I...>) {
  s.bind_all(std::get<I>(args)...);
  return std::get<sizeof...(I)>(args);
}
}  // namespace detail

enum class TransactionKind { deferred, immediate };

// One connection to a database: what each engine implements, and the query helper on top.
class Database {
 public:
  virtual ~Database() = default;
  Database() = default;
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  virtual Dialect dialect() const = 0;

  // Runs SQL text that may hold several statements and binds nothing: settings, BEGIN/COMMIT
  // and migration scripts only, never text built from user input.
  virtual void exec(const std::string& sql, std::string_view what) = 0;
  // exec, ignoring any error (rolling back in destructors).
  virtual void exec_quietly(const std::string& sql) noexcept = 0;
  // A fresh prepared statement, finalized with the returned object (SQL built at run time).
  Statement prepare(std::string_view sql) { return Statement(open_cursor(sql, false)); }
  // A prepared statement kept for the life of the connection, keyed by its SQL text.
  StatementLease cached(std::string_view sql);

  // Rows changed by the last INSERT, UPDATE or DELETE.
  virtual int changes() const = 0;
  // Whether a transaction is open on the connection (an aborted one too).
  virtual bool in_transaction() const = 0;
  // Opens a transaction: a deferred one reads one snapshot; an immediate one is a writer that
  // takes the database's single write lock at once (SQLite's BEGIN IMMEDIATE; on PostgreSQL
  // a transaction-scoped advisory lock that every writer of every server takes), so that a
  // read-then-write inside it sees no other writer meanwhile.
  virtual void begin(TransactionKind kind) = 0;
  // The schema version the migrations have reached (0 for an empty database), and setting it
  // (inside the migration's transaction).
  virtual int schema_version() = 0;
  virtual void set_schema_version(int version) = 0;

  // -- the query helper: each call takes the cached statement of `sql`, binds the parameters
  // to ?1, ?2, ... (Statement::bind_all), steps it and resets it before returning. -------------

  // Steps to the end; returns changes().
  template <class... Args>
  int run(std::string_view sql, const Args&... args) {
    auto s = cached(sql);
    s->bind_all(args...).run();
    return changes();
  }
  // An INSERT into a table whose key is an integer column `id`: the new row's id.
  template <class... Args>
  std::int64_t insert(std::string_view sql, const Args&... args) {
    auto s = cached(insert_text(sql));
    s->bind_all(args...);
    return inserted_id(*s);
  }
  // The first row's columns 0.. as Ts (Statement::one), or nullopt.
  template <class... Ts, class... Args>
  std::optional<Columns<Ts...>> one(std::string_view sql, const Args&... args) {
    auto s = cached(sql);
    return s->bind_all(args...).template one<Ts...>();
  }
  // The first row's columns of a statement that always yields a row (Statement::row).
  template <class... Ts, class... Args>
  Columns<Ts...> row(std::string_view sql, const Args&... args) {
    auto s = cached(sql);
    return s->bind_all(args...).template row<Ts...>();
  }
  // Whether the statement yields a row.
  template <class... Args>
  bool exists(std::string_view sql, const Args&... args) {
    auto s = cached(sql);
    return s->bind_all(args...).step();
  }
  // first(sql, parameters..., read): read(row) of the first row, or nullopt (Statement::first).
  template <class... A>
  auto first(std::string_view sql, A&&... a) {
    static_assert(sizeof...(A) >= 1, "first(sql, parameters..., read)");
    auto s = cached(sql);
    auto& read = detail::bind_leading(*s, std::forward_as_tuple(a...), std::make_index_sequence<sizeof...(A) - 1>{});
    return s->first(read);
  }
  // all(sql, parameters..., read): read(row) of every row (Statement::all).
  template <class... A>
  auto all(std::string_view sql, A&&... a) {
    static_assert(sizeof...(A) >= 1, "all(sql, parameters..., read)");
    auto s = cached(sql);
    auto& read = detail::bind_leading(*s, std::forward_as_tuple(a...), std::make_index_sequence<sizeof...(A) - 1>{});
    return s->all(read);
  }
  // each(sql, parameters..., f): f(row) for every row.
  template <class... A>
  void each(std::string_view sql, A&&... a) {
    static_assert(sizeof...(A) >= 1, "each(sql, parameters..., f)");
    auto s = cached(sql);
    auto& f = detail::bind_leading(*s, std::forward_as_tuple(a...), std::make_index_sequence<sizeof...(A) - 1>{});
    s->each(f);
  }

 protected:
  virtual std::unique_ptr<Cursor> open_cursor(std::string_view sql, bool persistent) = 0;
  // The text an INSERT runs as (PostgreSQL adds RETURNING id), and running it for the id.
  virtual std::string insert_text(std::string_view sql) const { return std::string(sql); }
  virtual std::int64_t inserted_id(Statement& s) = 0;
  // Finalizes every cached statement: an engine calls it before it closes the connection.
  void clear_cache() noexcept { cache_.clear(); }

 private:
  std::unordered_map<std::string, std::unique_ptr<Statement>> cache_;
};

// SAVEPOINT <name> (a fixed name, never user input) ... RELEASE SAVEPOINT <name>. Left
// unreleased, it is rolled back to and released, unless the transaction around it is gone.
class Savepoint {
 public:
  Savepoint(Database& db, const std::string& name);
  ~Savepoint() { rollback(); }
  Savepoint(const Savepoint&) = delete;
  Savepoint& operator=(const Savepoint&) = delete;
  // RELEASE: its statements join the enclosing transaction. Throws on failure (the savepoint
  // stays open, to be rolled back).
  void release();
  // ROLLBACK TO and RELEASE, ignoring errors (an error may have rolled everything back).
  void rollback() noexcept;

 private:
  Database& db_;
  std::string release_, rollback_to_;
  bool open_ = false;
};

class Transaction {
 public:
  using Kind = TransactionKind;
  // Database::begin(kind). Inside a transaction already open on the connection
  // (Store::write_batch) it is a SAVEPOINT instead: its commit releases it into the outer
  // transaction, and its rollback undoes only its own statements.
  explicit Transaction(Database& db, Kind kind = Kind::immediate);
  // Rolls back unless committed.
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit();

 private:
  Database& db_;
  std::optional<Savepoint> nested_;
  bool open_ = false;
};

// A connection and the mutex that guards it (recursive: Store::write_batch holds the writer's
// while its jobs take it again). lock() is the way to the Database: the handle holds the mutex
// for as long as it lives, so `connection.lock()->run(...)` is one statement under it and
// `auto db = connection.lock();` covers a block.
class Connection {
 public:
  explicit Connection(std::unique_ptr<Database> db) : db_(std::move(db)) {}
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  class Locked {
   public:
    explicit Locked(Connection& connection) : lock_(connection.mutex_), db_(*connection.db_) {}
    Locked(const Locked&) = delete;
    Locked& operator=(const Locked&) = delete;
    Database* operator->() const { return &db_; }
    Database& operator*() const { return db_; }

   private:
    std::lock_guard<std::recursive_mutex> lock_;
    Database& db_;
  };
  [[nodiscard]] Locked lock() { return Locked(*this); }

 private:
  std::recursive_mutex mutex_;
  std::unique_ptr<Database> db_;
};

}  // namespace maglev::server::sql
