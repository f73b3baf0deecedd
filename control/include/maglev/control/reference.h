// Reference signals: pure functions of time, r(t). Values are in the unit of the quantity they
// command (m for a gap reference; the preset's input unit when used as an open-loop profile).
// Every constructor validates its parameters and throws ParameterError naming the field
// (as its JSON name), the value and the accepted range. value() never allocates.
#pragma once

#include "maglev/control/types.h"

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace maglev::control {

class Reference {
 public:
  virtual ~Reference() = default;
  // r(t) for t ≥ 0 (t < 0 gives r(0); NaN gives NaN). Pure: the same t always gives the same
  // value. At a jump of square or prbs, a t within a few ulps below the computed boundary
  // (k·period_s, as a loop computing t = k·Ts produces) counts as at the boundary: new value.
  virtual double value(double t_s) const = 0;
  // The document's name of the type ("constant", "steps", ...).
  virtual std::string type() const = 0;
  // True when r(t) is piecewise constant (constant, steps, square, prbs): step metrics apply.
  virtual bool piecewise_constant() const = 0;
  virtual std::unique_ptr<Reference> clone() const = 0;
};

// r(t) = value
struct ConstantParams { double value = 0.0; };
// r(t) = initial for t < steps[0].time_s; then the value of the last step with time_s ≤ t.
// Step times must be finite, ≥ 0 and strictly increasing.
struct Step { double time_s = 0.0; double value = 0.0; };
struct StepsParams { double initial = 0.0; std::vector<Step> steps; };
// r(t) = offset + amplitude·sin(2π·t/period_s + phase_rad); period_s > 0.
struct SineParams { double offset = 0.0, amplitude = 0.0, period_s = 1.0, phase_rad = 0.0; };
// r(t) = offset + amplitude during the first duty·period_s of each period, offset − amplitude
// during the rest; period_s > 0, 0 < duty < 1.
struct SquareParams { double offset = 0.0, amplitude = 0.0, period_s = 1.0, duty = 0.5; };
// r = offset until start_s; rises linearly to offset + amplitude over rise_s; holds for hold_s;
// falls back over fall_s; stays at offset. With period_s > 0 the pattern repeats every period_s
// from start_s (period_s ≥ rise_s + hold_s + fall_s). rise_s, fall_s > 0, hold_s ≥ 0, start_s ≥ 0.
struct TrapezoidParams {
  double offset = 0.0, amplitude = 0.0, start_s = 0.0, rise_s = 1.0, hold_s = 1.0, fall_s = 1.0,
         period_s = 0.0;
};
// r = offset until start_s, then offset + slope_per_s·(t − start_s) until end_s, then held.
// end_s > start_s ≥ 0 (end_s may be +infinity).
struct RampParams {
  double offset = 0.0, slope_per_s = 0.0, start_s = 0.0, end_s = 1e300;
};
// Linear chirp: r = offset + amplitude·sin(φ(t)), φ(t) = 2π(f0·t + (f1 − f0)·t²/(2·duration_s))
// for t ≤ duration_s, continuing at f1 after. Logarithmic: instantaneous frequency
// f0·(f1/f0)^(t/duration_s). f0_Hz, f1_Hz > 0, duration_s > 0.
struct ChirpParams {
  double offset = 0.0, amplitude = 0.0, f0_Hz = 0.1, f1_Hz = 10.0, duration_s = 10.0;
  bool logarithmic = false;
};
// Pseudo-random binary sequence: r = offset ± amplitude, one bit per bit_period_s, from a
// maximal-length Fibonacci LFSR of `order` bits (2 ≤ order ≤ 20, period 2^order − 1 bits),
// started from a non-zero state derived from `seed`. Same seed, same sequence.
struct PrbsParams {
  double offset = 0.0, amplitude = 0.0, bit_period_s = 0.01;
  int order = 9;
  std::uint64_t seed = 1;
};

std::unique_ptr<Reference> make_constant(const ConstantParams& p);
std::unique_ptr<Reference> make_steps(const StepsParams& p);
std::unique_ptr<Reference> make_sine(const SineParams& p);
std::unique_ptr<Reference> make_square(const SquareParams& p);
std::unique_ptr<Reference> make_trapezoid(const TrapezoidParams& p);
std::unique_ptr<Reference> make_ramp(const RampParams& p);
std::unique_ptr<Reference> make_chirp(const ChirpParams& p);
std::unique_ptr<Reference> make_prbs(const PrbsParams& p);

// The raw output of the LFSR behind make_prbs: `count` bits (0 or 1), bit k driving
// [k·bit_period_s, (k+1)·bit_period_s); it repeats with period 2^order − 1 and one period holds
// 2^(order−1) ones. The start state is seed mod (2^order − 1), with 0 mapped to 2^order − 1.
// Throws ParameterError for an order outside 2..20.
std::vector<std::uint8_t> prbs_bits(int order, std::uint64_t seed, std::size_t count);

}  // namespace maglev::control
