// Frequency-response data: magnitude, phase and stability margins of SISO systems.
#pragma once

#include "maglev/control/state_space.h"
#include "maglev/control/transfer_function.h"

#include <vector>

namespace maglev::control {

struct FrequencyResponse {
  Vector omega_rad_s;     // the frequencies asked for
  Vector magnitude;       // |G(jω)| (continuous) or |G(e^(jωdt))| (discrete), absolute
  Vector magnitude_dB;    // 20·log10(magnitude)
  Vector phase_deg;       // unwrapped along omega, starting in (−180, 180]
};

// Evaluates the SISO channel (input, output) of sys at each ω (rad/s, ≥ 0; at most the Nyquist
// frequency π/dt for a discrete system). Throws DesignError for a bad channel or a bad ω
// (negative, non-finite, above Nyquist, or on a pole of the stability boundary where the
// response is infinite, e.g. ω = 0 for an integrator).
FrequencyResponse freqresp(const StateSpace& sys, const Vector& omega_rad_s, int input = 0,
                           int output = 0);
FrequencyResponse freqresp(const TransferFunction& tf, const Vector& omega_rad_s);

// n frequencies spaced logarithmically from 10^lo to 10^hi rad/s (both ends included exactly).
// Throws DesignError for non-finite lo/hi or n < 1.
Vector logspace(double lo, double hi, int n);

// Stability margins of the open loop L (python-control's margin/stability_margins).
// gain_margin: 1/|L| at the phase crossover (phase ≡ −180° mod 360°) where it is smallest;
// phase_margin_deg: 180° + phase(L), wrapped to (−180°, 180°], at the gain crossover (|L| = 1)
// with the smallest margin.
// A margin that does not exist (no crossover) is +infinity and its frequency NaN.
// ω = 0 (static gain) is never a crossover (as in python-control); for a discrete loop the
// Nyquist frequency π/dt is a phase crossover when L(−1) < 0.
// Crossovers are searched on a dense logarithmic grid spanning the system's poles and zeros
// (10⁻³ below the smallest to 10³ above the largest; up to Nyquist for discrete systems),
// extended by decades while an integrator-like asymptote has not yet crossed |L| = 1 and
// refined around lightly damped poles/zeros, then refined by bisection to 1e-10 relative.
// margin(StateSpace) throws DesignError for a system that is not SISO.
struct Margins {
  double gain_margin = 0.0;                 // absolute
  double gain_margin_dB = 0.0;
  double phase_margin_deg = 0.0;
  double phase_crossover_rad_s = 0.0;       // where the gain margin is measured
  double gain_crossover_rad_s = 0.0;        // where the phase margin is measured
};
Margins margin(const TransferFunction& loop);
Margins margin(const StateSpace& loop);

}  // namespace maglev::control
