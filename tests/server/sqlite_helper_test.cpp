// The SQLite query helper (server/lib/sqlite.h): binding every parameter type, reading rows,
// spread lists and errors, on an in-memory database.
#include "sqlite.h"  // server/lib (white box)
#include <gtest/gtest.h>
#include <array>
using namespace maglev::server;
using namespace maglev::server::sqlite;

TEST(SqliteHelper, BindsAndReads) {
  Database db(":memory:", SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  db.exec("CREATE TABLE t (id INTEGER PRIMARY KEY, i INTEGER, r REAL, s TEXT, b BLOB, n, u TEXT UNIQUE)", "create");
  const std::vector<unsigned char> bytes = {1, 2, 0, 3};
  std::optional<double> none;
  const std::int64_t id = db.insert("INSERT INTO t (i, r, s, b, n, u) VALUES (?, ?, ?, ?, ?, ?)", std::int64_t{7}, 2.5,
                                    std::string("x"), Blob(bytes), none, "a");
  EXPECT_EQ(id, 1);
  EXPECT_EQ(db.insert("INSERT INTO t (i, r, s, b, n, u) VALUES (?, ?, ?, ?, ?, ?)", true, 1, std::string_view(""),
                      Blob(), std::nullopt, std::optional<std::string>("b")), 2);
  auto row = db.one<std::int64_t, double, std::string, std::vector<unsigned char>, std::optional<std::int64_t>>(
      "SELECT i, r, s, b, n FROM t WHERE id = ?", id);
  ASSERT_TRUE(row);
  EXPECT_EQ(std::get<0>(*row), 7);
  EXPECT_EQ(std::get<1>(*row), 2.5);
  EXPECT_EQ(std::get<2>(*row), "x");
  EXPECT_EQ(std::get<3>(*row), bytes);
  EXPECT_FALSE(std::get<4>(*row));
  // empty text stays text, empty blob stays a blob (not NULL), bool binds 1
  EXPECT_EQ(db.row<std::string>("SELECT typeof(s) || typeof(b) || typeof(n) || i FROM t WHERE id = 2"), "textblobnull1");
  EXPECT_FALSE(db.one<std::int64_t>("SELECT i FROM t WHERE id = ?", 99));
  EXPECT_THROW(db.row<std::int64_t>("SELECT i FROM t WHERE id = ?", 99), StoreError);
  EXPECT_TRUE(db.exists("SELECT 1 FROM t WHERE u = ?", "a"));
  EXPECT_FALSE(db.exists("SELECT 1 FROM t WHERE u = ?", "zz"));
  // first / all / each
  EXPECT_EQ(db.first("SELECT u FROM t WHERE id = ?", 2, [](const Row& r) { return r.text(0); }).value(), "b");
  EXPECT_EQ(db.all("SELECT id FROM t ORDER BY id DESC", [](const Row& r) { return r.int64(0); }),
            (std::vector<std::int64_t>{2, 1}));
  int n = 0;
  db.each("SELECT id FROM t WHERE id >= ? AND id <= ?", 1, 2, [&](const Row&) { ++n; });
  EXPECT_EQ(n, 2);
  // spread, variant
  std::vector<std::variant<std::int64_t, std::string>> params = {std::int64_t{1}, std::string("a")};
  EXPECT_EQ(db.row<std::int64_t>("SELECT count(*) FROM t WHERE id >= ? AND id = ? AND u = ? AND ? = 5", 0, spread(params), 5), 1);
  std::array<std::optional<double>, 2> arr = {1.5, std::nullopt};
  EXPECT_EQ(db.row<std::string>("SELECT quote(?) || ',' || quote(?) || ',' || quote(?)", spread(arr), "z"), "1.5,NULL,'z'");
  // run returns changes
  EXPECT_EQ(db.run("UPDATE t SET i = i + 1"), 2);
  EXPECT_EQ(db.run("UPDATE t SET i = 0 WHERE id = ?", 42), 0);
  // the constraint code travels with the error; the statement is reset after a failure
  try {
    db.insert("INSERT INTO t (u) VALUES (?)", "a");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), SQLITE_CONSTRAINT_UNIQUE);
    EXPECT_NE(std::string(e.what()).find("executing [INSERT INTO t (u) VALUES (?)]: UNIQUE constraint failed"), std::string::npos) << e.what();
  }
  EXPECT_EQ(db.insert("INSERT INTO t (u) VALUES (?)", "c"), 3);
  // the wrong number of parameters fails in binding
  EXPECT_THROW(db.run("SELECT ?", 1, 2), Error);
}

TEST(SqliteHelper, TransactionsAndSavepoints) {
  Database db(":memory:", SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  db.exec("CREATE TABLE t (x)", "create");
  {
    Transaction tx(db);
    db.run("INSERT INTO t VALUES (1)");
    {
      Transaction inner(db);   // a savepoint
      db.run("INSERT INTO t VALUES (2)");
    }  // rolled back alone
    {
      Savepoint sp(db, "job");
      db.run("INSERT INTO t VALUES (3)");
      sp.release();
    }
    {
      Savepoint sp(db, "job");
      db.run("INSERT INTO t VALUES (4)");
      sp.rollback();
      EXPECT_TRUE(db.in_transaction());
    }
    tx.commit();
  }
  EXPECT_FALSE(db.in_transaction());
  EXPECT_EQ(db.all("SELECT x FROM t ORDER BY x", [](const Row& r) { return r.int64(0); }), (std::vector<std::int64_t>{1, 3}));
  {
    Transaction tx(db);
    db.run("INSERT INTO t VALUES (5)");
  }
  EXPECT_EQ(db.row<std::int64_t>("SELECT count(*) FROM t"), 2);
}

TEST(SqliteHelper, ConnectionLocks) {
  Connection c(":memory:", SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  EXPECT_EQ(c.lock()->row<std::int64_t>("SELECT 40 + ?", 2), 42);
  auto db = c.lock();
  auto again = c.lock();  // recursive
  EXPECT_EQ(again->row<std::int64_t>("SELECT 1"), 1);
}
