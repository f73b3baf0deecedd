// Options of maglev-lab serve: defaults, config file, environment and command line, and refusals.
#include "maglev/server/options.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <unistd.h>

using namespace maglev::server;

TEST(ServerOptions, LaterSourcesWin) {
  char path[] = "/tmp/maglev-options-XXXXXX";
  const int fd = mkstemp(path);
  ASSERT_GE(fd, 0);
  close(fd);
  {
    std::ofstream out(path);
    out << R"({"port": 9000, "threads": 3, "database": "from-file.sqlite", "demo_accounts": false})";
  }
  bool help = true;
  auto o = parse_server_options({"--config", path, "--port=9100"}, {{"MAGLEV_THREADS", "4"}, {"MAGLEV_PORT", "9050"}}, &help);
  EXPECT_FALSE(help);
  EXPECT_EQ(o.port, 9100);                 // command line over environment over file
  EXPECT_EQ(o.threads, 4);                 // environment over file
  EXPECT_EQ(o.database, "from-file.sqlite");
  EXPECT_FALSE(o.demo_accounts);
  EXPECT_EQ(o.max_body_bytes, 1 << 20);    // default
  std::remove(path);
}

TEST(ServerOptions, RefusalsNameTheOptionAndTheRange) {
  auto refused = [](std::vector<std::string> args, std::map<std::string, std::string> env = {}) {
    try {
      parse_server_options(args, env, nullptr);
    } catch (const OptionsError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(refused({"--port", "70000"}).find("port = '70000': must be an integer in [0, 65535]"), std::string::npos);
  EXPECT_NE(refused({"--prot", "80"}).find("unknown option --prot"), std::string::npos);
  EXPECT_NE(refused({"--port"}).find("needs a value"), std::string::npos);
  EXPECT_NE(refused({}, {{"MAGLEV_MAX_SESSION_S", "abc"}}).find("max_session_s = 'abc'"), std::string::npos);
  EXPECT_NE(refused({"--password-cost", "cheap"}).find("interactive, moderate or minimal"), std::string::npos);
  EXPECT_NE(refused({"--config", "/nonexistent/x.json"}).find("cannot open the config file"), std::string::npos);
}

TEST(ServerOptions, HelpListsEveryOption) {
  bool help = false;
  parse_server_options({"--help"}, {}, &help);
  EXPECT_TRUE(help);
  const auto text = options_help();
  for (const auto& o : option_table()) {
    std::string flag = o.name;
    for (char& c : flag)
      if (c == '_') c = '-';
    EXPECT_NE(text.find("--" + flag), std::string::npos) << flag;
  }
}
