// Open loop: the command follows a profile (any reference signal, read in the input unit),
// for identification experiments. The measurement is ignored; time is k·Ts, counted from reset().
#pragma once

#include "maglev/control/controller.h"
#include "maglev/control/reference.h"

namespace maglev::control {

class OpenLoopController final : public Controller {
 public:
  OpenLoopController(std::unique_ptr<Reference> profile, double sample_time_s, double output_min,
                     double output_max);
  std::string_view type() const override { return "open-loop"; }
  void reset() override { k_ = 0; }
  Command step(const Measurement& m, double reference_m) override;
  const Reference& profile() const { return *profile_; }

 private:
  std::unique_ptr<Reference> profile_;
  long k_ = 0;
};

}  // namespace maglev::control
