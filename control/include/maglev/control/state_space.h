// A linear time-invariant system in state-space form.
#pragma once

#include "maglev/control/types.h"

namespace maglev::control {

// x' = A x + B u, y = C x + D u            (continuous, dt == 0)
// x[k+1] = A x[k] + B u[k], y = C x + D u  (discrete, dt > 0 is the sample time in s)
// Sizes: A n×n, B n×m, C p×n, D p×m.
struct StateSpace {
  Matrix A, B, C, D;
  double dt = 0.0;

  int states() const { return static_cast<int>(A.rows()); }
  int inputs() const { return static_cast<int>(B.cols()); }
  int outputs() const { return static_cast<int>(C.rows()); }
  bool is_discrete() const { return dt > 0.0; }

  // Throws DesignError naming the first matrix whose size does not fit, or a non-finite entry,
  // or a negative dt.
  void validate() const;
};

// (A, B) augmented with the integral of the first output's error, x_i' = r − C₀ x, as the last
// state: the coordinates of the integral laws' designs (LQR + integral, pole placement with
// integral, `maglev-lab design` with "integral": true).
struct IntegralAugmented {
  Matrix A;   // (n+1) × (n+1)
  Matrix B;   // (n+1) × inputs
};
IntegralAugmented with_integral(const StateSpace& s);

}  // namespace maglev::control
