// RigDevice: the rig's link and its lifecycle (see rig_device.h).
#include "maglev/rig/rig_device.h"

#include <utility>

namespace maglev::rig {
namespace {

// The rig's driver, keeping the link it talks over alive for as long as the run's loop may use
// it (the device may meanwhile replace a link that went away).
class LinkedRigPlant final : public control::Plant {
 public:
  LinkedRigPlant(std::shared_ptr<SerialLink> link, const RigHello& hello, const RigConfig& config, double sample_time_s,
                 const RigPlantOptions& options)
      : link_(std::move(link)), plant_(*link_, hello, config, sample_time_s, options) {}
  std::span<const std::string> state_names() const override { return plant_.state_names(); }
  int gap_index() const override { return plant_.gap_index(); }
  double sample_time_s() const override { return plant_.sample_time_s(); }
  control::Measurement start() override { return plant_.start(); }
  double limit_command(double command, bool* limited) override { return plant_.limit_command(command, limited); }
  control::Measurement apply(double command) override { return plant_.apply(command); }
  std::span<const double> true_state() const override { return plant_.true_state(); }
  RigPlant& driver() { return plant_; }

 private:
  std::shared_ptr<SerialLink> link_;
  RigPlant plant_;
};

}  // namespace

RigDevice::RigDevice(RigConfig config) : config_(std::move(config)) {}

RigDevice::~RigDevice() = default;

std::string RigDevice::configure(Clock::duration handshake_timeout) {
  std::shared_ptr<SerialLink> fresh;
  std::optional<RigHello> hello;
  std::string why;
  try {
    fresh = std::make_shared<SerialLink>(config_.device, config_.baud);
    hello = handshake(*fresh, handshake_timeout);
    if (hello->preset != config_.preset)
      why = "the rig says it is a " + hello->preset + " rig; the rig file says " + config_.preset;
  } catch (const std::exception& e) {
    why = e.what();
  }
  std::lock_guard lock(mutex_);
  if (!why.empty()) {
    reason_ = why;
    return why;
  }
  link_ = std::move(fresh);
  hello_ = hello;
  reason_.clear();
  last_message_ = Clock::now();
  return "";
}

std::string RigDevice::watch(Clock::duration wait, Clock::duration heartbeat_timeout) {
  const auto link = [&] {
    std::lock_guard lock(mutex_);
    return link_;
  }();
  if (!link) return state_reason();
  const auto w = link->wait_message(wait);
  const auto now = Clock::now();
  std::string lost;
  if (w.status == WaitStatus::message) last_message_ = now;
  else if (w.status == WaitStatus::disconnected) lost = link->disconnect_reason();
  else if (now - last_message_ > heartbeat_timeout) lost = "no heartbeat from the rig for 1 s";
  if (!lost.empty()) unconfigure(lost);
  return lost;
}

bool RigDevice::wait_connected(Clock::duration wait) {
  const auto link = [&] {
    std::lock_guard lock(mutex_);
    return link_;
  }();
  if (!link) return false;
  return link->wait_message(wait).status != WaitStatus::disconnected;
}

std::unique_ptr<control::Plant> RigDevice::activate(double sample_time_s, const RigPlantOptions& options) {
  std::shared_ptr<SerialLink> link;
  RigHello hello;
  {
    std::lock_guard lock(mutex_);
    if (!link_ || !hello_) throw control::ParameterError("rig " + config_.id + " is not connected: " + reason_);
    link = link_;
    hello = *hello_;
  }
  auto plant = std::make_unique<LinkedRigPlant>(std::move(link), hello, config_, sample_time_s, options);
  active_ = &plant->driver();
  return plant;
}

std::string RigDevice::deactivate() {
  const auto link = [&] {
    std::lock_guard lock(mutex_);
    return link_;
  }();
  if (active_) {
    active_->safe();
  } else if (link && link->connected()) {
    rig_message m{};
    m.type = RIG_MSG_SAFE;
    m.u.safe.reason = RIG_FAULT_SAFE_REQUESTED;
    try {
      link->send(m);
    } catch (const std::exception&) {
      // the link is gone: the rig's own watchdog zeroes the output
    }
  }
  active_ = nullptr;
  if (!link) return "";
  std::string lost;
  if (!link->connected()) {
    lost = link->disconnect_reason();
    unconfigure(lost);
  }
  link->clear_queue();
  last_message_ = Clock::now();
  return lost;
}

bool RigDevice::configured() const {
  std::lock_guard lock(mutex_);
  return link_ && hello_;
}

std::optional<RigHello> RigDevice::hello() const {
  std::lock_guard lock(mutex_);
  return hello_;
}

std::string RigDevice::state_reason() const {
  std::lock_guard lock(mutex_);
  return reason_;
}

std::string RigDevice::link_lost_reason() const {
  std::lock_guard lock(mutex_);
  return link_ ? link_->disconnect_reason() : reason_;
}

std::optional<LinkCounters> RigDevice::link_counters() const {
  std::lock_guard lock(mutex_);
  if (!link_) return std::nullopt;
  return link_->counters();
}

void RigDevice::unconfigure(const std::string& reason) {
  std::lock_guard lock(mutex_);
  reason_ = reason;
  link_.reset();
  hello_.reset();
}

}  // namespace maglev::rig
