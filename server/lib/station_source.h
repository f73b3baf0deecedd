// A rig station's rig as a session's sample source (sample_source.h, Pacing::remote): the loop
// runs on the station; here the session records the rows the station uploads (StationHub), on a
// stand-in plant that only names the trace's columns (a physical rig's: no true state). The
// session's start, stops and changes go to the station through the hub.
#pragma once

#include "maglev/server/sample_source.h"
#include "maglev/server/station_hub.h"

#include <stdexcept>

namespace maglev::server {

// The plant of a session whose loop runs elsewhere: it has the rig's sample time and no true
// state, and is never driven (the rows come from the station).
class StationPlant final : public control::Plant {
 public:
  explicit StationPlant(double sample_time_s) : Ts_(sample_time_s) {}
  std::span<const std::string> state_names() const override { return {}; }
  int gap_index() const override { return -1; }
  double sample_time_s() const override { return Ts_; }
  control::Measurement start() override { throw std::logic_error("the loop of a rig station's session runs on the station"); }
  control::Measurement apply(double) override { throw std::logic_error("the loop of a rig station's session runs on the station"); }
  std::span<const double> true_state() const override { return {}; }

 private:
  double Ts_;
};

class StationSource final : public SampleSource {
 public:
  StationSource(StationHub& hub, std::int64_t station_id, std::string rig_id, std::string station_rig, double sample_time_s,
                std::pair<double, double> command_range)
      : hub_(hub), station_id_(station_id), rig_id_(std::move(rig_id)), station_rig_(std::move(station_rig)),
        plant_(std::make_unique<StationPlant>(sample_time_s)), range_(command_range) {}

  Pacing pacing() const override { return Pacing::remote; }
  std::string rig_id() const override { return rig_id_; }
  std::unique_ptr<control::Plant> take_plant() override { return std::move(plant_); }
  std::optional<std::pair<double, double>> command_range() const override { return range_; }
  std::string pause_refusal() const override {
    return "a session on the physical rig " + rig_id_ +
           " cannot pause (the rig cannot hold the ball without its controller): stop it instead";
  }
  bool remote_start(std::int64_t run_id, const std::string& session_id, const nlohmann::json& document,
                    std::int64_t samples_total, std::int64_t columns, std::weak_ptr<LabSession> session) override {
    hub_.track(run_id, station_id_, std::move(session), samples_total, columns);
    return hub_.send(station_id_, station_start_text(run_id, session_id, station_rig_, document));
  }
  void remote_stop(std::int64_t run_id, const std::string& reason) override {
    hub_.send(station_id_, station_stop_text(run_id, reason));
  }
  void remote_change(std::int64_t run_id, std::int64_t change_seq, const nlohmann::json& change) override {
    hub_.send(station_id_, station_change_text(run_id, change_seq, change));
  }

 private:
  StationHub& hub_;
  std::int64_t station_id_;
  std::string rig_id_, station_rig_;
  std::unique_ptr<control::Plant> plant_;
  std::pair<double, double> range_;
};

}  // namespace maglev::server
