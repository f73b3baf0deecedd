// GET /api/runs/{id}/trace.mat (issue 20, "Data out"): a run stored through the real server,
// its CSV and its MAT file fetched and the MAT file read back with libmatio — every column equal
// to the CSV's bit for bit, the units, the document, the metrics and the run; the same refusals
// as the CSV; JSON values and names as MATLAB values and names; a run still running and a run
// without samples; the largest run in bounded memory; no temporary file left behind, and a 503
// when the temporary directory cannot take one; and the mat_csv_compare tool the browser tests use.
#include "lab_client.h"
#include "resident_memory.h"
#include "mat_csv.h"

#include "trace_export.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <atomic>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace maglev_test {
const char* mat_csv_compare_bin();   // tests/support/test_paths.cpp.in
}

using namespace lab_test;
using maglev::server::Role;
using mat_csv::MatVar;

namespace {

json read_example(const std::string& name) {
  std::ifstream in(std::string(MAGLEV_SOURCE_DIR) + "/examples/" + name);
  return json::parse(in);
}

// The files of `dir` whose name starts with "maglev-run-" (the export's temporary files).
std::vector<std::string> temp_files(const std::string& dir) {
  std::vector<std::string> out;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.path().filename().string().rfind("maglev-run-", 0) == 0) out.push_back(e.path().string());
  return out;
}

void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

// Runs `command`, returning its exit status and what it printed.
std::pair<int, std::string> run_command(const std::string& command) {
  std::string out;
  FILE* p = popen((command + " 2>&1").c_str(), "r");
  if (!p) return {-1, ""};
  std::array<char, 4096> buf{};
  while (std::fgets(buf.data(), buf.size(), p)) out += buf.data();
  const int status = pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

class TraceMat : public ::testing::Test {
 protected:
  void SetUp() override {
    // The server runs in this process: its temporary files go to a directory of the test's own
    // (set before any thread of the server starts).
    char tmpl[] = "/tmp/maglev-mat-test-XXXXXX";
    tmp_ = mkdtemp(tmpl);
    setenv("TMPDIR", (missing_tmpdir_ ? tmp_ + "/missing" : tmp_).c_str(), 1);
    server = std::make_unique<RunningServer>();
    server->add_user("ana", Role::student, "ana-password");
    server->add_user("ben", Role::student, "ben-password");
    server->add_user("prof", Role::instructor, "prof-password");
    server->add_user("root", Role::admin, "root-password");
  }
  void TearDown() override {
    server.reset();
    std::error_code ec;
    std::filesystem::remove_all(tmp_, ec);
    unsetenv("TMPDIR");
  }
  HttpClient client(const std::string& user) {
    HttpClient c(server->port());
    EXPECT_EQ(c.login(user, user + "-password").status, 200);
    return c;
  }
  // A 2 s run of CORi on quanser-maglev with two setpoint steps, stored; its id.
  std::int64_t stored_run(HttpClient& c) {
    json doc = read_example("quanser_cori_steps.json");
    doc["duration_s"] = 2.0;
    doc["reference"]["steps"] = json::array({{{"time_s", 0.5}, {"value_m", 0.01}}, {{"time_s", 1.2}, {"value_m", 0.008}}});
    auto r = c.post("/api/sessions", json{{"experiment", doc}, {"start", true}});
    EXPECT_EQ(r.status, 201) << r.body;
    const auto id = r.js()["run_id"].get<std::int64_t>();
    for (int tries = 0; tries < 500; ++tries) {
      if (c.get("/api/runs/" + std::to_string(id)).js()["outcome"] != "running") break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return id;
  }
  // A run written straight into the store: `columns`, `rows` samples in chunks of `chunk`, value
  // (r, c) = (r * columns + c) / 1000, finished unless `running`.
  std::int64_t store_run(const std::vector<std::string>& columns, std::int64_t rows, std::int64_t chunk, json document,
                         bool running = false) {
    auto& store = server->server().store();
    maglev::server::RunStart rs;
    rs.owner_id = store.find_user("ana")->id;
    rs.document = std::move(document);
    rs.preset = "cauca-lowcost";
    rs.controller_type = "pd";
    rs.rig = "sim:cauca-lowcost";
    rs.sample_time_s = 0.001;
    rs.samples_planned = rows;
    rs.columns = columns;
    rs.started_at_ms = 1700000000123;
    rs.software_version = "test";
    const auto id = store.create_run(rs);
    const auto n = static_cast<std::int64_t>(columns.size());
    for (std::int64_t first = 0; first < rows; first += chunk) {
      maglev::server::TraceChunk ch;
      ch.first_sample = first;
      ch.sample_count = std::min(chunk, rows - first);
      ch.data.resize(static_cast<std::size_t>(ch.sample_count * n * 8));
      for (std::int64_t i = 0; i < ch.sample_count * n; ++i) {
        const double x = static_cast<double>(first * n + i) * 1e-3;
        std::memcpy(ch.data.data() + i * 8, &x, 8);
      }
      store.append_trace_chunk(id, ch);
    }
    if (!running) store.finish_run(id, {"completed", "", json{{"iae", 0.25}, {"overshoot_pct", nullptr}}, rows, 0, 1700000009999});
    return id;
  }
  std::string path(const std::string& name) const { return tmp_ + "/" + name; }
  std::unique_ptr<RunningServer> server;
  std::string tmp_;
  bool missing_tmpdir_ = false;   // TMPDIR names a directory that does not exist
};

class TraceMatWithoutTmpdir : public TraceMat {
 protected:
  void SetUp() override {
    missing_tmpdir_ = true;
    TraceMat::SetUp();
  }
};

MatVar field(matvar_t* s, const char* name) {
  matvar_t* f = s ? Mat_VarGetStructFieldByName(s, name, 0) : nullptr;
  return MatVar(f ? Mat_VarDuplicate(f, 1) : nullptr);
}

// A real double array's size and values (column-major).
struct Doubles {
  std::size_t rows = 0, cols = 0;
  std::vector<double> v;
};
std::optional<Doubles> doubles(const matvar_t* m) {
  if (!m || m->class_type != MAT_C_DOUBLE || m->rank != 2 || m->isComplex) return std::nullopt;
  Doubles d{m->dims[0], m->dims[1], {}};
  const auto* p = static_cast<const double*>(m->data);
  if (p) d.v.assign(p, p + d.rows * d.cols);
  return d;
}
bool same_bits(double a, double b) { return std::memcmp(&a, &b, 8) == 0; }

}  // namespace

TEST_F(TraceMat, EveryColumnIsTheCsvsBitForBitWithUnitsDocumentMetricsAndRun) {
  HttpClient ana = client("ana");
  const auto id = stored_run(ana);
  const std::string base = "/api/runs/" + std::to_string(id);
  const json run = ana.get(base).js();
  ASSERT_EQ(run["outcome"], "completed") << run.dump().substr(0, 300);
  auto csv_reply = ana.get(base + "/trace.csv");
  ASSERT_EQ(csv_reply.status, 200);
  auto mat_reply = ana.get(base + "/trace.mat");
  ASSERT_EQ(mat_reply.status, 200) << mat_reply.body.substr(0, 300);
  EXPECT_EQ(mat_reply.headers["Content-Type"], "application/x-matlab-data");
  EXPECT_EQ(mat_reply.headers["Content-Disposition"], "attachment; filename=\"run-" + std::to_string(id) + ".mat\"");
  EXPECT_EQ(mat_reply.headers["Transfer-Encoding"], "chunked");
  // MAT version 5 (0x0100, little-endian "IM" at 126), and its first variable zlib-compressed (miCOMPRESSED, 15)
  const std::string& m = mat_reply.body;
  ASSERT_GT(m.size(), 136u);
  EXPECT_EQ(m.substr(0, 19), "MATLAB 5.0 MAT-file");
  EXPECT_EQ(m.substr(124, 4), std::string("\x00\x01IM", 4));
  std::uint32_t first_type = 0;
  std::memcpy(&first_type, m.data() + 128, 4);
  EXPECT_EQ(first_type, 15u);
  const std::string mat_path = path("run.mat"), csv_path = path("run.csv");
  write_file(mat_path, m);
  write_file(csv_path, csv_reply.body);

  // The CSV prints every double so that it reads back the same: %.17g of the parsed value is the text.
  std::string error;
  const auto csv = mat_csv::parse_csv(csv_reply.body, &error, true);
  ASSERT_TRUE(csv) << error;
  ASSERT_EQ(csv->rows(), 2000u);
  ASSERT_EQ(csv->columns, run["columns"].get<std::vector<std::string>>());
  for (std::size_t c = 0; c < csv->columns.size(); ++c)
    for (std::size_t r = 0; r < csv->rows(); ++r) {
      char buf[40];
      std::snprintf(buf, sizeof buf, "%.17g", csv->values[c][r]);
      ASSERT_EQ(csv->text[c][r], buf) << csv->columns[c] << " row " << r;
    }
  // the reference steps are in it (the values are not all alike)
  EXPECT_EQ(csv->values[1][499], 0.009);
  EXPECT_EQ(csv->values[1][500], 0.01);
  EXPECT_EQ(csv->values[1][1999], 0.008);

  // Every column in the MAT file, memcmp-equal to the CSV's.
  const auto cmp = mat_csv::compare(mat_path, *csv);
  EXPECT_FALSE(cmp.difference) << *cmp.difference;
  EXPECT_EQ(cmp.nan_cells, 0u);
  mat_csv::MatFile mat(Mat_Open(mat_path.c_str(), MAT_ACC_RDONLY));
  ASSERT_TRUE(mat);
  EXPECT_EQ(Mat_GetVersion(mat.get()), MAT_FT_MAT5);
  for (std::size_t c = 0; c < csv->columns.size(); ++c) {
    MatVar v{Mat_VarRead(mat.get(), csv->columns[c].c_str())};   // the names are MATLAB names already
    ASSERT_TRUE(v) << csv->columns[c];
    EXPECT_EQ(v->compression, MAT_COMPRESSION_ZLIB);
    const auto d = doubles(v.get());
    ASSERT_TRUE(d && d->rows == 2000 && d->cols == 1) << csv->columns[c];
    EXPECT_EQ(std::memcmp(d->v.data(), csv->values[c].data(), 2000 * sizeof(double)), 0) << csv->columns[c];
  }

  // units: one char field per column, in the columns' order
  MatVar units{Mat_VarRead(mat.get(), "units")};
  ASSERT_TRUE(units && units->class_type == MAT_C_STRUCT);
  ASSERT_EQ(Mat_VarGetNumberOfFields(units.get()), csv->columns.size());
  const std::map<std::string, std::string> expected = {
      {"t_s", "s"},           {"reference_m", "m"},    {"gap_m", "m"},   {"measured_gap_m", "m"},
      {"command", "V"},       {"saturated", "1"},      {"coil_current_A", "A"},   {"velocity_m_per_s", "m/s"},
      {"current_estimate_A", "A"}, {"velocity_estimate_m_per_s", "m/s"}, {"error_integral_m_s", "m*s"}};
  for (std::size_t c = 0; c < csv->columns.size(); ++c) {
    const std::string& col = csv->columns[c];
    EXPECT_EQ(Mat_VarGetStructFieldnames(units.get())[c], col);
    ASSERT_TRUE(expected.count(col)) << "a column this test does not know: " << col;
    EXPECT_EQ(mat_csv::text_of(Mat_VarGetStructFieldByName(units.get(), col.c_str(), 0)).value_or("?"), expected.at(col)) << col;
  }

  // document: the run's experiment document as a struct
  MatVar doc{Mat_VarRead(mat.get(), "document")};
  ASSERT_TRUE(doc && doc->class_type == MAT_C_STRUCT);
  MatVar plant = field(doc.get(), "plant");
  EXPECT_EQ(mat_csv::text_of(field(plant.get(), "preset").get()).value_or("?"), "quanser-maglev");
  const auto ts = doubles(field(doc.get(), "sample_time_s").get());
  ASSERT_TRUE(ts && ts->v.size() == 1);
  EXPECT_TRUE(same_bits(ts->v[0], run["document"]["sample_time_s"].get<double>()));
  MatVar controller = field(doc.get(), "controller");
  EXPECT_EQ(mat_csv::text_of(field(controller.get(), "type").get()).value_or("?"), "lqr-integral-observer");
  MatVar params = field(controller.get(), "parameters");
  const json& jp = run["document"]["controller"]["parameters"];
  const auto q = doubles(field(params.get(), "Q").get());   // an array of numbers: a row vector
  ASSERT_TRUE(q);
  EXPECT_EQ(q->rows, 1u);
  ASSERT_EQ(q->cols, jp["Q"].size());
  for (std::size_t k = 0; k < q->cols; ++k) EXPECT_TRUE(same_bits(q->v[k], jp["Q"][k].get<double>()));
  const auto poles = doubles(field(params.get(), "observer_poles").get());   // arrays of arrays: a matrix
  ASSERT_TRUE(poles);
  ASSERT_EQ(poles->rows, jp["observer_poles"].size());
  ASSERT_EQ(poles->cols, 2u);
  for (std::size_t i = 0; i < poles->rows; ++i)
    for (std::size_t k = 0; k < 2; ++k)
      EXPECT_TRUE(same_bits(poles->v[k * poles->rows + i], jp["observer_poles"][i][k].get<double>())) << i << "," << k;
  MatVar reference = field(doc.get(), "reference");
  MatVar steps = field(reference.get(), "steps");   // an array of objects: a cell array of structs
  ASSERT_TRUE(steps && steps->class_type == MAT_C_CELL);
  EXPECT_EQ(steps->dims[1], 2u);
  const auto t1 = doubles(Mat_VarGetStructFieldByName(Mat_VarGetCell(steps.get(), 1), "time_s", 0));
  ASSERT_TRUE(t1 && t1->v.size() == 1);
  EXPECT_EQ(t1->v[0], 1.2);

  // metrics: every metric of the run, numbers bit for bit, null as []
  MatVar metrics{Mat_VarRead(mat.get(), "metrics")};
  ASSERT_TRUE(metrics && metrics->class_type == MAT_C_STRUCT);
  EXPECT_EQ(Mat_VarGetNumberOfFields(metrics.get()), run["metrics"].size());
  for (const auto& [k, val] : run["metrics"].items()) {
    const auto d = doubles(Mat_VarGetStructFieldByName(metrics.get(), k.c_str(), 0));
    ASSERT_TRUE(d) << k;
    if (val.is_null()) {
      EXPECT_EQ(d->rows * d->cols, 0u) << k;
    } else {
      ASSERT_EQ(d->v.size(), 1u) << k;
      EXPECT_TRUE(same_bits(d->v[0], val.get<double>())) << k;
    }
  }
  EXPECT_TRUE(run["metrics"]["iae"].is_number());

  // run: what identifies it
  MatVar r{Mat_VarRead(mat.get(), "run")};
  ASSERT_TRUE(r && r->class_type == MAT_C_STRUCT);
  EXPECT_EQ(doubles(field(r.get(), "id").get())->v.at(0), static_cast<double>(id));
  EXPECT_EQ(mat_csv::text_of(field(r.get(), "outcome").get()).value_or("?"), "completed");
  EXPECT_EQ(mat_csv::text_of(field(r.get(), "owner").get()).value_or("?"), "ana");
  EXPECT_EQ(mat_csv::text_of(field(r.get(), "preset").get()).value_or("?"), "quanser-maglev");
  EXPECT_EQ(doubles(field(r.get(), "started_at_ms").get())->v.at(0), run["started_at_ms"].get<double>());
  EXPECT_EQ(doubles(field(r.get(), "rows").get())->v.at(0), 2000.0);
  EXPECT_EQ(mat_csv::texts_of(field(r.get(), "columns").get()).value_or(std::vector<std::string>{}), csv->columns);
  EXPECT_EQ(mat_csv::texts_of(field(r.get(), "variables").get()).value_or(std::vector<std::string>{}), csv->columns);
  EXPECT_FALSE(field(r.get(), "metrics")) << "the metrics are a variable of their own";

  // The same file each time (no date in it), and nothing left in the temporary directory.
  EXPECT_EQ(ana.get(base + "/trace.mat").body, m);
  EXPECT_EQ(temp_files(tmp_), std::vector<std::string>{});

  // The browser tests' tool agrees, and finds a changed digit.
  const std::string tool = maglev_test::mat_csv_compare_bin();
  auto [ok_status, ok_text] = run_command(tool + " " + mat_path + " " + csv_path);
  EXPECT_EQ(ok_status, 0) << ok_text;
  EXPECT_NE(ok_text.find("equal bit for bit"), std::string::npos) << ok_text;
  std::string changed = csv_reply.body;
  const auto row7 = [&] {
    std::size_t at = 0;
    for (int i = 0; i < 8; ++i) at = changed.find('\n', at) + 1;
    return at;
  }();
  const auto cell = changed.find(',', row7) + 1;   // row 7's reference_m: 0.009
  const auto cell_end = changed.find(',', cell);
  ASSERT_EQ(std::stod(changed.substr(cell, cell_end - cell)), 0.009);
  char below[40];
  std::snprintf(below, sizeof below, "%.17g", std::nextafter(0.009, 0.0));   // one ulp down
  changed.replace(cell, cell_end - cell, below);
  write_file(csv_path, changed);
  auto [bad_status, bad_text] = run_command(tool + " " + mat_path + " " + csv_path);
  EXPECT_EQ(bad_status, 1) << bad_text;
  EXPECT_NE(bad_text.find("column 'reference_m' (variable reference_m), row 7"), std::string::npos) << bad_text;
}

// Whoever may read the CSV may read the MAT file; the others get the CSV's refusals, word for word.
TEST_F(TraceMat, RefusedExactlyAsTheCsv) {
  HttpClient ana = client("ana");
  const auto id = std::to_string(stored_run(ana));
  HttpClient ben = client("ben"), prof = client("prof"), root = client("root"), nobody(server->port());
  HttpClient script(server->port());
  auto t = script.post("/api/tokens", json{{"username", "ana"}, {"password", "ana-password"}});
  ASSERT_EQ(t.status, 201);
  script.bearer = t.js()["token"];
  struct Case {
    HttpClient* who;
    std::string id, name;
    int status;
  };
  const std::vector<Case> cases = {
      {&ana, id, "the owner", 200},
      {&script, id, "the owner's Bearer token", 200},
      {&root, id, "an admin", 200},
      {&ben, id, "another student", 404},
      {&prof, id, "an instructor who does not teach ana", 404},
      {&nobody, id, "nobody signed in", 401},
      {&ana, "999", "a missing run", 404},
      {&ana, "0", "run 0", 404},
      {&ana, "abc", "a bad id", 404},
      {&ana, "-1", "a negative id", 404},
      {&ana, "99999999999999999999", "an id past int64", 404},
      {&ana, "1.5", "a fraction", 404},
  };
  for (const auto& k : cases) {
    SCOPED_TRACE(k.name);
    const auto csv = k.who->get("/api/runs/" + k.id + "/trace.csv");
    const auto mat = k.who->get("/api/runs/" + k.id + "/trace.mat");
    EXPECT_EQ(csv.status, k.status);
    EXPECT_EQ(mat.status, k.status);
    if (k.status != 200) {
      EXPECT_EQ(mat.body, csv.body);
      EXPECT_EQ(mat.headers.at("Content-Type"), "application/json");
    }
  }
  EXPECT_EQ(ben.get("/api/runs/" + id + "/trace.mat").js()["error"], "run not found");
  EXPECT_EQ(nobody.get("/api/runs/" + id + "/trace.mat").js()["error"], "sign in first: no valid session cookie or Bearer token");
  // An instructor of a course ana is enrolled in reads her runs: both exports.
  auto course = prof.post("/api/courses", json{{"name", "control"}});
  ASSERT_EQ(course.status, 201) << course.body;
  const auto cid = std::to_string(course.js()["id"].get<std::int64_t>());
  ASSERT_EQ(prof.post("/api/courses/" + cid + "/students", json{{"usernames", {"ana"}}}).status, 200);
  EXPECT_EQ(prof.get("/api/runs/" + id + "/trace.csv").status, 200);
  EXPECT_EQ(prof.get("/api/runs/" + id + "/trace.mat").status, 200);
  // Not a GET: the route does not take it.
  EXPECT_EQ(ana.post("/api/runs/" + id + "/trace.mat").status, ana.post("/api/runs/" + id + "/trace.csv").status);
  EXPECT_EQ(temp_files(tmp_), std::vector<std::string>{});
}

TEST(MatlabNames, ValidNamesStayAndTheOthersAreMappedDeterministically) {
  using maglev::server::matlab_names;
  EXPECT_EQ(matlab_names({"t_s", "gap_m", "Kp"}), (std::vector<std::string>{"t_s", "gap_m", "Kp"}));
  EXPECT_EQ(matlab_names({"a-b", "a_b", "1st", "", "end", "_x", "ünï", "a b c"}),
            (std::vector<std::string>{"a_b_2", "a_b", "x1st", "x", "xEnd", "x_x", "x_n_", "a_b_c"}));
  EXPECT_EQ(matlab_names({"run", "units", "t_s"}, {"units", "document", "metrics", "run"}),
            (std::vector<std::string>{"run_2", "units_2", "t_s"}));
  const std::string long_name(70, 'a');
  const auto cut = matlab_names({long_name, long_name + "b"});
  EXPECT_EQ(cut[0], std::string(63, 'a'));
  EXPECT_EQ(cut[1], std::string(61, 'a') + "_2");
  // the same keys, the same names
  EXPECT_EQ(matlab_names({"x y", "x_y", "x-y"}), matlab_names({"x y", "x_y", "x-y"}));
  EXPECT_EQ(matlab_names({"x y", "x_y", "x-y"}), (std::vector<std::string>{"x_y_2", "x_y", "x_y_3"}));
}

TEST(MatColumnUnits, FromTheSuffixOfTheName) {
  using maglev::server::trace_column_unit;
  EXPECT_EQ(trace_column_unit("t_s", "V"), "s");
  EXPECT_EQ(trace_column_unit("gap_estimate_m", "V"), "m");
  EXPECT_EQ(trace_column_unit("error_derivative_m_per_s", "V"), "m/s");
  EXPECT_EQ(trace_column_unit("error_integral_m_s", "V"), "m*s");
  EXPECT_EQ(trace_column_unit("coil_current_A", "V"), "A");
  EXPECT_EQ(trace_column_unit("command", "1"), "1");
  EXPECT_EQ(trace_column_unit("saturated", "V"), "1");
  EXPECT_EQ(trace_column_unit("controller_state_0", "V"), "");
}

// Every kind of JSON value of the conversion (docs/server.md), in a document stored as it is,
// with columns whose names are not MATLAB names.
TEST_F(TraceMat, JsonBecomesMatlabValuesAndNamesAreMapped) {
  const json document = {{"name", "ñandú 🐦"},
                         {"on", true},
                         {"off", false},
                         {"nothing", nullptr},
                         {"vector", {1, 2.5, -3}},
                         {"matrix", {{1, 2}, {3, 4}, {5, 6}}},
                         {"mixed", {1, "a", nullptr}},
                         {"ragged", {{1}, {2, 3}}},
                         {"empty", json::array()},
                         {"none", json::object()},
                         {"keys", {{"1st", 1}, {"end", 2}, {"a-b", 3}, {"a_b", 4}, {"", 5}}}};
  const auto id = store_run({"t_s", "run", "gap m"}, 10, 4, document);
  HttpClient ana = client("ana");
  const auto reply = ana.get("/api/runs/" + std::to_string(id) + "/trace.mat");
  ASSERT_EQ(reply.status, 200);
  const std::string mat_path = path("mapped.mat");
  write_file(mat_path, reply.body);
  std::string error;
  const auto csv = mat_csv::parse_csv(ana.get("/api/runs/" + std::to_string(id) + "/trace.csv").body, &error);
  ASSERT_TRUE(csv) << error;
  const auto cmp = mat_csv::compare(mat_path, *csv);   // through run.variables
  EXPECT_FALSE(cmp.difference) << *cmp.difference;
  mat_csv::MatFile mat(Mat_Open(mat_path.c_str(), MAT_ACC_RDONLY));
  ASSERT_TRUE(mat);
  MatVar r{Mat_VarRead(mat.get(), "run")};
  EXPECT_EQ(mat_csv::texts_of(field(r.get(), "variables").get()).value_or(std::vector<std::string>{}),
            (std::vector<std::string>{"t_s", "run_2", "gap_m"}));
  const auto gap = doubles(MatVar(Mat_VarRead(mat.get(), "gap_m")).get());
  ASSERT_TRUE(gap && gap->rows == 10);
  EXPECT_EQ(gap->v[9], (9 * 3 + 2) * 1e-3);
  MatVar units{Mat_VarRead(mat.get(), "units")};
  EXPECT_EQ(mat_csv::text_of(field(units.get(), "run_2").get()).value_or("?"), "");
  EXPECT_EQ(mat_csv::text_of(field(units.get(), "gap_m").get()).value_or("?"), "");   // the unit is of the column's own name

  MatVar doc{Mat_VarRead(mat.get(), "document")};
  ASSERT_TRUE(doc);
  MatVar name = field(doc.get(), "name");   // UTF-16, as MATLAB keeps char: 🐦 is a surrogate pair
  ASSERT_TRUE(name && name->class_type == MAT_C_CHAR && name->data_type == MAT_T_UINT16);
  ASSERT_EQ(name->dims[1], 8u);
  const auto* u = static_cast<const std::uint16_t*>(name->data);
  EXPECT_EQ(u[0], 0x00F1);
  EXPECT_EQ(u[6], 0xD83D);
  EXPECT_EQ(u[7], 0xDC26);
  MatVar on = field(doc.get(), "on"), off = field(doc.get(), "off");
  ASSERT_TRUE(on && off);
  EXPECT_TRUE(on->isLogical);
  EXPECT_EQ(on->class_type, MAT_C_UINT8);
  EXPECT_EQ(*static_cast<const std::uint8_t*>(on->data), 1);
  EXPECT_EQ(*static_cast<const std::uint8_t*>(off->data), 0);
  const auto nothing = doubles(field(doc.get(), "nothing").get());
  ASSERT_TRUE(nothing);
  EXPECT_EQ(nothing->rows + nothing->cols, 0u);
  const auto vec = doubles(field(doc.get(), "vector").get());
  ASSERT_TRUE(vec);
  EXPECT_EQ(vec->rows, 1u);
  EXPECT_EQ(vec->v, (std::vector<double>{1, 2.5, -3}));
  const auto matrix = doubles(field(doc.get(), "matrix").get());
  ASSERT_TRUE(matrix);
  EXPECT_EQ(matrix->rows, 3u);
  EXPECT_EQ(matrix->cols, 2u);
  EXPECT_EQ(matrix->v, (std::vector<double>{1, 3, 5, 2, 4, 6}));   // column-major
  MatVar mixed = field(doc.get(), "mixed"), ragged = field(doc.get(), "ragged");
  ASSERT_TRUE(mixed && ragged);
  EXPECT_EQ(mixed->class_type, MAT_C_CELL);
  EXPECT_EQ(mixed->dims[1], 3u);
  EXPECT_EQ(mat_csv::text_of(Mat_VarGetCell(mixed.get(), 1)).value_or("?"), "a");
  EXPECT_EQ(ragged->class_type, MAT_C_CELL);
  EXPECT_EQ(doubles(Mat_VarGetCell(ragged.get(), 1))->v, (std::vector<double>{2, 3}));
  const auto empty = doubles(field(doc.get(), "empty").get());
  ASSERT_TRUE(empty);
  EXPECT_EQ(empty->rows + empty->cols, 0u);
  MatVar none = field(doc.get(), "none");
  ASSERT_TRUE(none && none->class_type == MAT_C_STRUCT);
  EXPECT_EQ(Mat_VarGetNumberOfFields(none.get()), 0u);
  MatVar keys = field(doc.get(), "keys");
  ASSERT_TRUE(keys);
  std::vector<std::string> names;
  for (unsigned i = 0; i < Mat_VarGetNumberOfFields(keys.get()); ++i) names.emplace_back(Mat_VarGetStructFieldnames(keys.get())[i]);
  // nlohmann's objects are ordered by key: "", "1st", "a-b", "a_b", "end"
  EXPECT_EQ(names, (std::vector<std::string>{"x", "x1st", "a_b_2", "a_b", "xEnd"}));
  EXPECT_EQ(doubles(field(keys.get(), "a_b_2").get())->v, std::vector<double>{3});
  EXPECT_EQ(doubles(field(keys.get(), "a_b").get())->v, std::vector<double>{4});
  MatVar metrics{Mat_VarRead(mat.get(), "metrics")};
  EXPECT_EQ(doubles(field(metrics.get(), "iae").get())->v, std::vector<double>{0.25});
  EXPECT_EQ(doubles(field(metrics.get(), "overshoot_pct").get())->v.size(), 0u);
}

// A run still running: the samples stored when the request came, every column as long; its
// metrics []. A run without samples: 0x1 columns, as the CSV has only its header.
TEST_F(TraceMat, ARunningRunAndARunWithoutSamples) {
  HttpClient ana = client("ana");
  const auto running = store_run({"t_s", "gap_m"}, 7, 3, {{"sample_time_s", 0.001}}, true);
  const auto reply = ana.get("/api/runs/" + std::to_string(running) + "/trace.mat");
  ASSERT_EQ(reply.status, 200);
  write_file(path("running.mat"), reply.body);
  std::string error;
  auto csv = mat_csv::parse_csv(ana.get("/api/runs/" + std::to_string(running) + "/trace.csv").body, &error);
  ASSERT_TRUE(csv && csv->rows() == 7) << error;
  EXPECT_FALSE(mat_csv::compare(path("running.mat"), *csv).difference);
  {
    mat_csv::MatFile mat(Mat_Open(path("running.mat").c_str(), MAT_ACC_RDONLY));
    MatVar r{Mat_VarRead(mat.get(), "run")};
    EXPECT_EQ(mat_csv::text_of(field(r.get(), "outcome").get()).value_or("?"), "running");
    const auto ended = doubles(field(r.get(), "ended_at_ms").get());
    ASSERT_TRUE(ended);
    EXPECT_EQ(ended->v.size(), 0u);
    const auto metrics = doubles(MatVar(Mat_VarRead(mat.get(), "metrics")).get());
    ASSERT_TRUE(metrics);
    EXPECT_EQ(metrics->v.size(), 0u);
  }
  const auto empty = store_run({"t_s", "gap_m"}, 0, 3, {{"sample_time_s", 0.001}});
  const auto e = ana.get("/api/runs/" + std::to_string(empty) + "/trace.mat");
  ASSERT_EQ(e.status, 200);
  write_file(path("empty.mat"), e.body);
  csv = mat_csv::parse_csv(ana.get("/api/runs/" + std::to_string(empty) + "/trace.csv").body, &error);
  ASSERT_TRUE(csv && csv->rows() == 0 && csv->columns.size() == 2) << error;
  EXPECT_FALSE(mat_csv::compare(path("empty.mat"), *csv).difference);
  mat_csv::MatFile mat(Mat_Open(path("empty.mat").c_str(), MAT_ACC_RDONLY));
  MatVar t{Mat_VarRead(mat.get(), "t_s")};
  ASSERT_TRUE(t);
  EXPECT_EQ(t->dims[0], 0u);
  EXPECT_EQ(t->dims[1], 1u);
  EXPECT_EQ(temp_files(tmp_), std::vector<std::string>{});
}

// The largest run the server allows by default (max_samples_per_run: 1,000,000 samples), 8
// columns: the export's memory stays flat (a group of columns, not the trace), every value comes
// back exactly, and a client that goes away mid-download leaves no file behind.
TEST_F(TraceMat, TheLargestRunInBoundedMemoryAndNoFileLeftBehind) {
  const std::vector<std::string> columns = {"t_s", "reference_m", "gap_m", "measured_gap_m", "command", "saturated",
                                            "velocity_m_per_s", "coil_current_A"};
  const std::int64_t rows = server->options.max_samples_per_run;
  ASSERT_EQ(rows, 1000000);
  const auto id = store_run(columns, rows, 5000, {{"sample_time_s", 0.001}});
  HttpClient ana = client("ana");
  const std::string target = "/api/runs/" + std::to_string(id) + "/trace.mat";
  const long before_kib = resident_kib();
  std::atomic<bool> done{false};
  std::atomic<long> peak_kib{0};
  std::thread sampler([&] {
    while (!done) {
      peak_kib = std::max(peak_kib.load(), resident_kib() - before_kib);
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  });
  // read the answer as it comes, into a file
  net::io_context ioc;
  beast::tcp_stream stream(ioc);
  stream.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), server->port()));
  http::request<http::empty_body> req{http::verb::get, target, 11};
  req.set(http::field::host, "127.0.0.1");
  req.set(http::field::cookie, ana.cookie);
  http::write(stream, req);
  beast::flat_buffer buf;
  http::response_parser<http::buffer_body> p;
  p.body_limit(boost::none);
  http::read_header(stream, buf, p);
  ASSERT_EQ(p.get().result_int(), 200u);
  const auto t0 = std::chrono::steady_clock::now();
  std::ofstream out(path("big.mat"), std::ios::binary);
  std::array<char, 65536> piece{};
  std::size_t bytes = 0;
  while (!p.is_done()) {
    p.get().body().data = piece.data();
    p.get().body().size = piece.size();
    beast::error_code ec;
    http::read(stream, buf, p, ec);
    if (ec == http::error::need_buffer) ec = {};
    ASSERT_FALSE(ec) << ec.message();
    const std::size_t n = piece.size() - p.get().body().size;
    out.write(piece.data(), static_cast<std::streamsize>(n));
    bytes += n;
  }
  out.close();
  done = true;
  sampler.join();
  std::printf("trace.mat of %lld samples x %zu columns: %zu bytes in %.2f s, the process grew at most %ld KiB\n",
              static_cast<long long>(rows), columns.size(), bytes,
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), peak_kib.load());
  if (kResidentSizeMeaningful) {
    EXPECT_LT(peak_kib.load(), 48 * 1024) << "the export's memory must not grow with the trace (64 MB of values)";
  }
  EXPECT_EQ(temp_files(tmp_), std::vector<std::string>{});
  {
    mat_csv::MatFile mat(Mat_Open(path("big.mat").c_str(), MAT_ACC_RDONLY));
    ASSERT_TRUE(mat);
    for (std::size_t c = 0; c < columns.size(); ++c) {
      const auto d = doubles(MatVar(Mat_VarRead(mat.get(), columns[c].c_str())).get());
      ASSERT_TRUE(d && d->rows == static_cast<std::size_t>(rows) && d->cols == 1) << columns[c];
      for (std::size_t r = 0; r < d->rows; ++r) {
        const double x = static_cast<double>(r * columns.size() + c) * 1e-3;
        ASSERT_TRUE(same_bits(d->v[r], x)) << columns[c] << " row " << r;
      }
    }
  }
  std::filesystem::remove(path("big.mat"));

  // A client that reads the head and goes away: the file goes too, and the server serves on.
  {
    net::io_context ioc2;
    beast::tcp_stream s2(ioc2);
    s2.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), server->port()));
    http::write(s2, req);
    beast::flat_buffer b2;
    http::response_parser<http::buffer_body> p2;
    http::read_header(s2, b2, p2);
    EXPECT_EQ(p2.get().result_int(), 200u);
    beast::error_code ec;
    s2.socket().shutdown(tcp::socket::shutdown_both, ec);
    s2.socket().close(ec);
  }
  std::vector<std::string> left;
  for (int i = 0; i < 300; ++i) {
    left = temp_files(tmp_);
    if (left.empty()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(left, std::vector<std::string>{});
  EXPECT_EQ(ana.get("/api/me").status, 200);
}

// A temporary directory that cannot take the file: a 503 that says so, before anything is sent;
// the CSV, which needs none, works.
TEST_F(TraceMatWithoutTmpdir, IsA503BeforeAnythingIsSent) {
  const auto id = std::to_string(store_run({"t_s", "gap_m"}, 10, 5, {{"sample_time_s", 0.001}}));
  HttpClient ana = client("ana");
  auto mat = ana.get("/api/runs/" + id + "/trace.mat");
  EXPECT_EQ(mat.status, 503);
  EXPECT_EQ(mat.headers["Content-Type"], "application/json");
  EXPECT_NE(mat.js()["error"].get<std::string>().find("cannot write the MAT file"), std::string::npos) << mat.body;
  EXPECT_EQ(mat.headers["Retry-After"], "5");
  EXPECT_EQ(ana.get("/api/runs/" + id + "/trace.csv").status, 200);
  EXPECT_EQ(temp_files(tmp_), std::vector<std::string>{});
}
