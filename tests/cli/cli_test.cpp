// `maglev-lab design` run as a user runs it: on the documented examples and on bad input.
#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include <array>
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
  ASSERT_EQ(d.size(), 3u);
  EXPECT_EQ(d[0]["K"][0].size(), 4u);   // CORi: augmented with the integral
  for (const auto& pole : d[0]["closed_loop_poles"]) EXPECT_LT(pole[0].get<double>(), 0.0);
  EXPECT_EQ(d[1]["K"][0].size(), 3u);   // CREM
  for (const auto& pole : d[2]["observer_poles"]) EXPECT_NEAR(pole[0].get<double>(), -160.0, 1e-6);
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
