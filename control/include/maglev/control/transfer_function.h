// Single-input single-output transfer functions and conversions to and from state space.
#pragma once

#include "maglev/control/state_space.h"
#include "maglev/control/types.h"

#include <complex>

namespace maglev::control {

// G = num(s)/den(s) (continuous, dt == 0) or num(z)/den(z) (discrete, dt > 0).
// Coefficients in descending powers, as in python-control and MATLAB: {1, 2, 3} is s² + 2s + 3.
struct TransferFunction {
  Vector num;
  Vector den;
  double dt = 0.0;

  // Throws DesignError (naming num or den) for empty or non-finite coefficients, a zero leading
  // denominator coefficient, a numerator of higher degree than the denominator (improper), or dt < 0.
  void validate() const;
  // Evaluates G at the complex point s (or z).
  std::complex<double> evaluate(std::complex<double> s) const;
};

// Transfer function from input `input` to output `output` of sys:
// G(s) = C (sI − A)⁻¹ B + D, computed as (det(sI − A + B C) − det(sI − A)) + D·det(sI − A)
// for the selected channel. Leading zero numerator coefficients are kept so that
// num and den have the same length (n + 1). Throws DesignError for indices out of range.
TransferFunction ss2tf(const StateSpace& sys, int input = 0, int output = 0);

// Controllable canonical realization of a proper transfer function (normalized so that den is
// monic). A tf of degree 0 gives a system with no states (only D). Throws as TransferFunction::validate.
StateSpace tf2ss(const TransferFunction& tf);

// Roots of a polynomial in descending powers (leading zeros are dropped). Empty for a constant.
// Throws DesignError for non-finite coefficients.
ComplexVector roots(const Vector& coefficients);

// Monic polynomial with the given roots (descending powers); conjugate pairs give real coefficients.
// Throws DesignError for non-finite roots or roots not closed under conjugation (the polynomial
// would have complex coefficients).
Vector poly(const ComplexVector& roots);

}  // namespace maglev::control
