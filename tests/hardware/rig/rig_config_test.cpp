// The rig config file: a full entry, defaults, and every bad field refused at its JSON path.
#include "maglev/rig/rig_config.h"
#include "maglev/rig/serial_link.h"

#include <gtest/gtest.h>

#include <fstream>

namespace maglev::rig {
namespace {

using nlohmann::json;

json good_rig() {
  return {{"id", "cauca-1"},          {"device", "/dev/ttyACM0"},
          {"baud", 115200},           {"preset", "cauca-lowcost"},
          {"slot_s", 900},            {"gating", true},
          {"description", "bench 3"}, {"calibration", {{"gain", 1.2e-7}, {"offset", 0.0005}}}};
}

// The issue at `path`, or a test failure listing what was reported.
const config::ConfigIssue* issue_at(const RigConfigError& e, const std::string& path) {
  for (const auto& i : e.issues())
    if (i.path == path) return &i;
  ADD_FAILURE() << "no issue at " << path << "; got: " << e.what();
  return nullptr;
}

RigConfigError refused(const json& doc) {
  try {
    parse_rig_config(doc);
  } catch (const RigConfigError& e) {
    return e;
  }
  ADD_FAILURE() << "accepted: " << doc.dump();
  return RigConfigError({});
}

TEST(RigConfig, ParsesAFullEntryAndFillsDefaults) {
  json minimal = {{"id", "ecp.2"}, {"device", "/dev/ttyUSB1"}, {"preset", "ecp-730"}};
  const auto rigs = parse_rig_config({{"rigs", {good_rig(), minimal}}});
  ASSERT_EQ(rigs.size(), 2u);
  EXPECT_EQ(rigs[0].id, "cauca-1");
  EXPECT_EQ(rigs[0].device, "/dev/ttyACM0");
  EXPECT_EQ(rigs[0].baud, 115200u);
  EXPECT_EQ(rigs[0].preset, "cauca-lowcost");
  ASSERT_TRUE(rigs[0].calibration.has_value());
  EXPECT_DOUBLE_EQ(rigs[0].calibration->gain, 1.2e-7);
  EXPECT_DOUBLE_EQ(rigs[0].calibration->offset, 0.0005);
  EXPECT_DOUBLE_EQ(rigs[0].slot_s, 900);
  EXPECT_TRUE(rigs[0].gating);
  EXPECT_EQ(rigs[0].description, "bench 3");
  EXPECT_EQ(rigs[1].baud, 115200u);
  EXPECT_FALSE(rigs[1].calibration.has_value());
  EXPECT_DOUBLE_EQ(rigs[1].slot_s, 600);
  EXPECT_FALSE(rigs[1].gating);
  EXPECT_EQ(to_json(rigs[0])["calibration"]["gain"].get<double>(), 1.2e-7);
  EXPECT_TRUE(parse_rig_config({{"rigs", json::array()}}).empty());
}

TEST(RigConfig, RefusesEachBadFieldAtItsPath) {
  struct Case {
    const char* key;
    json value;
    const char* path;
    const char* accepted;   // a fragment of the message
  };
  const std::vector<Case> cases = {
      {"baud", 12345, "rigs[0].baud", "115200"},
      {"baud", "fast", "rigs[0].baud", "one of"},
      {"preset", "maglev-9000", "rigs[0].preset", "cauca-lowcost, ecp-730, quanser-maglev"},
      {"id", "", "rigs[0].id", "1 to 16"},
      {"id", "has space", "rigs[0].id", "A-Z"},
      {"id", "seventeen-chars-x", "rigs[0].id", "1 to 16"},
      {"device", "ttyACM0", "rigs[0].device", "absolute path"},
      {"device", 3, "rigs[0].device", "absolute path"},
      {"slot_s", 0, "rigs[0].slot_s", "[1, 86400]"},
      {"slot_s", "long", "rigs[0].slot_s", "[1, 86400]"},
      {"gating", "yes", "rigs[0].gating", "true or false"},
      {"description", 5, "rigs[0].description", "string"},
      {"calibration", 1, "rigs[0].calibration", "gain"},
      {"colour", "red", "rigs[0].colour", "accepted: id, device, baud, preset, calibration"},
  };
  for (const auto& c : cases) {
    json rig = good_rig();
    rig[c.key] = c.value;
    const RigConfigError e = refused({{"rigs", {rig}}});
    ASSERT_EQ(e.issues().size(), 1u) << c.key << ": " << e.what();
    EXPECT_EQ(e.issues()[0].path, c.path);
    EXPECT_NE(e.issues()[0].message.find(c.accepted), std::string::npos)
        << c.path << ": '" << e.issues()[0].message << "' does not say '" << c.accepted << "'";
    EXPECT_NE(std::string(e.what()).find(c.path), std::string::npos);
  }
}

TEST(RigConfig, RefusesCalibrationProblems) {
  json rig = good_rig();
  rig["calibration"] = {{"gain", 0}, {"offset", "x"}, {"scale", 2}};
  const RigConfigError e = refused({{"rigs", {rig}}});
  EXPECT_EQ(e.issues().size(), 3u) << e.what();
  if (auto* i = issue_at(e, "rigs[0].calibration.gain")) {
    EXPECT_NE(i->message.find("non-zero"), std::string::npos);
  }
  if (auto* i = issue_at(e, "rigs[0].calibration.offset")) {
    EXPECT_NE(i->message.find("finite"), std::string::npos);
  }
  if (auto* i = issue_at(e, "rigs[0].calibration.scale")) {
    EXPECT_NE(i->message.find("gain, offset"), std::string::npos);
  }
  rig["calibration"] = json::object();
  const RigConfigError m = refused({{"rigs", {rig}}});
  issue_at(m, "rigs[0].calibration.gain");
  issue_at(m, "rigs[0].calibration.offset");
}

TEST(RigConfig, RefusesMissingFieldsDuplicatesAndBadShapes) {
  const RigConfigError missing = refused({{"rigs", {json::object()}}});
  EXPECT_EQ(missing.issues().size(), 3u) << missing.what();
  for (const char* p : {"rigs[0].id", "rigs[0].device", "rigs[0].preset"})
    if (auto* i = issue_at(missing, p)) {
    EXPECT_NE(i->message.find("is required"), std::string::npos);
  }

  json second = good_rig();
  second["device"] = "/dev/ttyACM1";
  json third = good_rig();
  third["id"] = "cauca-3";
  const RigConfigError dup = refused({{"rigs", {good_rig(), second, third}}});
  EXPECT_EQ(dup.issues().size(), 2u) << dup.what();
  if (auto* i = issue_at(dup, "rigs[1].id")) {
    EXPECT_NE(i->message.find("duplicate id"), std::string::npos);
  }
  if (auto* i = issue_at(dup, "rigs[2].device")) {
    EXPECT_NE(i->message.find("duplicate device"), std::string::npos);
  }

  issue_at(refused({{"rigs", "cauca"}}), "rigs");
  issue_at(refused(json::object()), "rigs");
  issue_at(refused({{"rigs", {5}}}), "rigs[0]");
  const RigConfigError unknown = refused({{"rigs", json::array()}, {"rig", 1}});
  if (auto* i = issue_at(unknown, "rig")) {
    EXPECT_NE(i->message.find("accepted: rigs"), std::string::npos);
  }
  issue_at(refused(json::array()), "");
  // every problem of a document at once
  json bad = good_rig();
  bad["baud"] = 1;
  bad["preset"] = "x";
  EXPECT_EQ(refused({{"rigs", {bad}}}).issues().size(), 2u);
  EXPECT_EQ(refused({{"rigs", {bad}}}).to_json()["issues"].size(), 2u);
}

TEST(RigConfig, LoadsAFileAndRefusesUnreadableOrNonJsonFiles) {
  const std::string path = ::testing::TempDir() + "rig_config_test.json";
  {
    std::ofstream out(path);
    out << json{{"rigs", {good_rig()}}}.dump();
  }
  EXPECT_EQ(load_rig_config(path).size(), 1u);
  {
    std::ofstream out(path);
    out << "{\"rigs\": [";
  }
  try {
    load_rig_config(path);
    ADD_FAILURE() << "accepted truncated JSON";
  } catch (const RigConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("is not JSON"), std::string::npos) << e.what();
  }
  try {
    load_rig_config(path + ".missing");
    ADD_FAILURE() << "accepted a missing file";
  } catch (const RigConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot read"), std::string::npos) << e.what();
  }
  ::unlink(path.c_str());
}

TEST(SerialLink, OpeningAMissingDeviceIsAClearError) {
  try {
    SerialLink link("/dev/maglev-no-such-device", 115200);
    ADD_FAILURE() << "opened a missing device";
  } catch (const LinkError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("/dev/maglev-no-such-device"), std::string::npos) << what;
    EXPECT_NE(what.find("No such file"), std::string::npos) << what;
  }
  // a file that is not a terminal
  EXPECT_THROW(SerialLink("/dev/null", 115200), LinkError);
  EXPECT_THROW(SerialLink("/dev/null", 1234), LinkError);
}

}  // namespace
}  // namespace maglev::rig
