// `maglev-lab design` run as a user runs it: on the documented examples and on bad input.
#include "test_paths.h"
#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>
#include <cstdio>
#include <cstdlib>
#include <unistd.h>
#include <string>

namespace {

struct Result {
  int status = -1;
  std::string out;
};

// Runs the binary with arguments through the shell; stdout captured, stderr merged when asked.
Result run(const std::string& args, bool merge_stderr = false) {
  const std::string cmd = std::string("\"") + MAGLEV_LAB_BIN + "\" " + args + (merge_stderr ? " 2>&1" : " 2>/dev/null");
  Result r;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int st = pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

// Runs `maglev-lab design -` with `doc` on standard input (through a temporary file).
Result design_stdin(const std::string& doc) {
  char name[] = "/tmp/maglev_cli_test_XXXXXX";
  const int fd = mkstemp(name);
  if (fd < 0) return {};
  FILE* f = fdopen(fd, "w");
  fputs(doc.c_str(), f);
  fclose(f);
  Result r = run(std::string("design - < ") + name, true);
  std::remove(name);
  return r;
}

std::string example(const std::string& name) {
  return std::string("\"") + MAGLEV_SOURCE_DIR + "/examples/design/" + name + "\"";
}

}  // namespace

TEST(CliDesign, QuanserCoriAndCrem) {
  const Result r = run("design " + example("quanser_cori_crem.json"));
  ASSERT_EQ(r.status, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["preset"], "quanser-maglev");
  EXPECT_NEAR(j["operating_point"]["input"].get<double>(), 10.95, 0.01);
  // Poles ±sqrt(2g/z) and −R/Lc, sorted by real part.
  const auto& p = j["linearization"]["poles"];
  ASSERT_EQ(p.size(), 3u);
  EXPECT_NEAR(p[0][0].get<double>(), -46.64, 0.01);
  EXPECT_NEAR(p[1][0].get<double>(), -23.707, 0.001);
  EXPECT_NEAR(p[2][0].get<double>(), 46.64, 0.01);
  const auto& d = j["designs"];
  ASSERT_EQ(d.size(), 5u);
  // The paper's weights read in mm (PLANTS.md's numpy gains), then read in SI.
  const std::vector<double> cori = {-29094.8, 118.377, -1144.49, 31622.8}, crem = {-48559.3, 125.414, -1274.44};
  ASSERT_EQ(d[0]["K"][0].size(), 4u);   // CORi: augmented with the integral
  for (std::size_t k = 0; k < 4; ++k) EXPECT_NEAR(d[0]["K"][0][k].get<double>(), cori[k], 1e-5 * std::abs(cori[k]));
  for (const auto& pole : d[0]["closed_loop_poles"]) EXPECT_LT(pole[0].get<double>(), -3.3);
  ASSERT_EQ(d[1]["K"][0].size(), 3u);   // CREM
  for (std::size_t k = 0; k < 3; ++k) EXPECT_NEAR(d[1]["K"][0][k].get<double>(), crem[k], 1e-5 * std::abs(crem[k]));
  for (const auto& pole : d[2]["observer_poles"]) EXPECT_NEAR(pole[0].get<double>(), -160.0, 1e-6);
  double slowest = -1e9;
  for (const auto& pole : d[3]["closed_loop_poles"]) slowest = std::max(slowest, pole[0].get<double>());
  EXPECT_NEAR(slowest, -0.0259, 0.0005) << "the SI reading's integral pole";
  EXPECT_EQ(d[4]["K"][0].size(), 3u);
}

TEST(CliDesign, EcpFeedbackLinearizedDoubleIntegratorGivesThePaperGains) {
  const Result r = run("design " + example("ecp_fl_poles.json"));
  ASSERT_EQ(r.status, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  const auto& K = j["designs"][0]["K"][0];
  EXPECT_NEAR(K[0].get<double>(), 1344.0, 1e-6);
  EXPECT_NEAR(K[1].get<double>(), 100.0, 1e-6);
}

TEST(CliDesign, CaucaLinearizationHasTheUnstablePole) {
  const Result r = run("design " + example("cauca_linearization.json"));
  ASSERT_EQ(r.status, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  const auto& p = j["linearization"]["poles"];
  EXPECT_NEAR(p[2][0].get<double>(), 65.0, 2.0);
  EXPECT_TRUE(j["linearization"]["controllable"].get<bool>());
}

TEST(CliDesign, BadDocumentsAreRefusedWithThePath) {
  Result r = run("design /nonexistent/doc.json", true);
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.out.find("cannot open"), std::string::npos) << r.out;

  r = design_stdin("{not json");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.out.find("not valid JSON"), std::string::npos) << r.out;

  r = design_stdin(R"({"plant": {"preset": "quanser-maglev"}, "designs": [{"method": "lqr", "Q": [1, 1, -1], "R": 1}]})");
  EXPECT_EQ(r.status, 1);
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["issues"][0]["path"], "designs[0].Q[2]") << r.out;

  // An uncontrollable pair is a design with no solution: reported, not a crash.
  r = design_stdin(R"({"system": {"A": [[1, 0], [0, 2]], "B": [[1], [0]], "C": [[1, 0]]}, "designs": [{"method": "place", "poles": [-1, -2]}]})");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.out.find("designs[0]"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("ncontrollable"), std::string::npos) << r.out;

  r = run("frobnicate", true);
  EXPECT_EQ(r.status, 2);
}

TEST(CliSimulate, RunsAnExampleAndWritesItsTrace) {
  char name[] = "/tmp/maglev_trace_XXXXXX";
  const int fd = mkstemp(name);
  ASSERT_GE(fd, 0);
  close(fd);
  const std::string doc = std::string("\"") + MAGLEV_SOURCE_DIR + "/examples/cauca_pd_table4.json\"";
  const Result r = run("simulate " + doc + " --trace " + name);
  ASSERT_EQ(r.status, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["samples"], 4000);
  EXPECT_EQ(j["document"]["controller"]["parameters"]["Kp"], -0.643);   // expanded from table-4
  EXPECT_EQ(j["metrics"]["contact_events"], 0);
  EXPECT_LT(std::abs(j["metrics"]["steady_state_error_m"].get<double>()), 1e-4);
  FILE* f = std::fopen(name, "r");
  ASSERT_NE(f, nullptr);
  int lines = 0;
  for (int c; (c = std::fgetc(f)) != EOF;) lines += c == '\n';
  std::fclose(f);
  std::remove(name);
  EXPECT_EQ(lines, 4001);   // a header and one row per sample
}

TEST(CliSimulate, RefusesABadDocumentWithItsPath) {
  char name[] = "/tmp/maglev_doc_XXXXXX";
  const int fd = mkstemp(name);
  ASSERT_GE(fd, 0);
  const std::string doc = R"({"plant": {"preset": "quanser-maglev", "parameters": {"mass_kg": -1}},
    "controller": {"type": "state-feedback", "from_paper": "crem"}, "reference": {"type": "constant"},
    "sample_time_s": 0.5, "duration_s": 7200})";
  ASSERT_EQ(write(fd, doc.data(), doc.size()), static_cast<ssize_t>(doc.size()));
  close(fd);
  const Result s = run(std::string("simulate ") + name, true);
  std::remove(name);
  EXPECT_EQ(s.status, 1) << s.out;
  const auto j = nlohmann::json::parse(s.out);
  std::vector<std::string> paths;
  for (const auto& i : j["issues"]) paths.push_back(i["path"]);
  EXPECT_NE(std::find(paths.begin(), paths.end(), "plant.parameters.mass_kg"), paths.end()) << s.out;
  EXPECT_NE(std::find(paths.begin(), paths.end(), "sample_time_s"), paths.end()) << s.out;
  EXPECT_NE(std::find(paths.begin(), paths.end(), "duration_s"), paths.end()) << s.out;
}

TEST(CliPresets, ListsEveryPresetWithUnitsRangesAndPaperDesigns) {
  const Result r = run("presets");
  ASSERT_EQ(r.status, 0);
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["presets"].size(), 3u);
  for (const auto& p : j["presets"]) {
    EXPECT_FALSE(p["parameters"].empty());
    for (const auto& q : p["parameters"]) {
      EXPECT_TRUE(q.contains("unit"));
      EXPECT_LE(q["min"].get<double>(), q["default"].get<double>());
      EXPECT_GE(q["max"].get<double>(), q["default"].get<double>());
    }
    EXPECT_FALSE(p["paper_designs"].empty());
  }
  EXPECT_EQ(j["presets"][1]["preset"], "ecp-730");
  bool quantization = false;
  for (const auto& q : j["presets"][1]["simulation_parameters"])
    if (q["name"] == "quantization_m") quantization = q["default"].get<double>() == 80e-6;
  EXPECT_TRUE(quantization);
}
