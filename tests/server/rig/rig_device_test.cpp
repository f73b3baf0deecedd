// RigDevice (hardware/rig): the rig's lifecycle against maglev-rig-emulator on a pseudo-terminal:
// configure (handshake), watch (heartbeats), activate (a run's plant), deactivate (SAFE), and a
// rig that goes away.
#include "maglev/rig/emulator.h"
#include "maglev/rig/rig_device.h"

#include <gtest/gtest.h>

#include <cmath>

namespace {

using maglev::rig::RigDevice;

maglev::rig::RigConfig config_for(const std::string& device, const std::string& preset = "cauca-lowcost") {
  maglev::rig::RigConfig c;
  c.id = "cauca-1";
  c.device = device;
  c.preset = preset;
  return c;
}

maglev::rig::EmulatorOptions emulator_options() {
  maglev::rig::EmulatorOptions eo;
  eo.preset = "cauca-lowcost";
  eo.rig_id = "cauca-1";
  return eo;
}

TEST(RigDevice, ConfigureWatchActivateDeactivate) {
  maglev::rig::Emulator emu(emulator_options());
  emu.start();
  RigDevice device(config_for(emu.pty_path()));
  EXPECT_FALSE(device.configured());
  EXPECT_EQ(device.state_reason(), "not connected yet");
  ASSERT_EQ(device.configure(std::chrono::seconds(2)), "");
  ASSERT_TRUE(device.configured());
  const auto hello = device.hello();
  ASSERT_TRUE(hello);
  EXPECT_EQ(hello->preset, "cauca-lowcost");
  EXPECT_TRUE(device.link_counters());
  // Idle: the heartbeats keep it configured.
  for (int i = 0; i < 10; ++i) EXPECT_EQ(device.watch(std::chrono::milliseconds(50)), "");
  EXPECT_TRUE(device.configured());

  // A run: the plant at the rig's sample time, then SAFE.
  maglev::rig::RigPlantOptions o;
  auto plant = device.activate(hello->sample_period_s(), o);
  ASSERT_TRUE(plant);
  ASSERT_NE(device.active_driver(), nullptr);
  const auto m0 = plant->start();
  EXPECT_TRUE(std::isfinite(m0.gap_m));
  for (int k = 0; k < 20; ++k) plant->apply(0.0);
  EXPECT_GE(device.active_driver()->samples_received(), 21);
  EXPECT_EQ(device.deactivate(), "");
  EXPECT_EQ(device.active_driver(), nullptr);
  EXPECT_THROW(plant->apply(0.0), std::exception) << "SAFE ends the run";
  plant.reset();
  EXPECT_TRUE(device.configured());
  EXPECT_EQ(device.watch(std::chrono::milliseconds(50)), "");
}

TEST(RigDevice, RefusesARigOfAnotherPreset) {
  maglev::rig::Emulator emu(emulator_options());
  emu.start();
  RigDevice wrong(config_for(emu.pty_path(), "ecp-730"));
  const std::string why = wrong.configure(std::chrono::seconds(2));
  EXPECT_NE(why.find("the rig says it is a cauca-lowcost rig; the rig file says ecp-730"), std::string::npos) << why;
  EXPECT_FALSE(wrong.configured());
  EXPECT_EQ(wrong.state_reason(), why);
}

TEST(RigDevice, ARigThatGoesAwayUnconfiguresTheDeviceWithTheReason) {
  auto emu = std::make_unique<maglev::rig::Emulator>(emulator_options());
  emu->start();
  RigDevice device(config_for(emu->pty_path()));
  ASSERT_EQ(device.configure(std::chrono::seconds(2)), "");
  EXPECT_THROW(device.activate(0.5, {}), std::exception) << "not the rig's sample time";
  emu.reset();   // unplugged
  std::string lost;
  for (int i = 0; i < 100 && lost.empty(); ++i) lost = device.watch(std::chrono::milliseconds(50));
  EXPECT_FALSE(lost.empty());
  EXPECT_FALSE(device.configured());
  EXPECT_EQ(device.state_reason(), lost);
  EXPECT_NE(device.configure(std::chrono::milliseconds(200)), "") << "nothing to open";
}

TEST(RigDevice, OpeningAMissingDeviceSaysWhy) {
  RigDevice device(config_for("/dev/maglev-no-such-device"));
  const std::string why = device.configure(std::chrono::milliseconds(200));
  EXPECT_NE(why.find("/dev/maglev-no-such-device"), std::string::npos) << why;
  EXPECT_FALSE(device.configured());
}

}  // namespace
